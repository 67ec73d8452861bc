"""The monolithic reference simulator: the closed loop of Fig. 1 + Fig. 3 in one loop.

Scan generator, XY loop, Z loop, sample and a scan-rate adapter, stepped in ``t`` at
a fixed step with the exact (zero-order-hold) discretisation of the fixed LTI
parts. It is the truth the co-simulation is compared with and the speed
reference of the benchmark. It holds no extremum-seeking code of its own: the
adapter is passed in (``es_controller_fmu`` provides them), anything with the
``ScanRateAdapter`` interface (``eps``, ``tau``, ``step(h, e_z, grad_x)``).

Order within a step is that of a sampled-data controller (and of the
co-simulation master): at ``t_k`` every output is computed from the states at
``t_k``, the reference from ``tau_k``, then all states advance to ``t_{k+1}``
with the inputs held.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .lti import DiscreteStateSpace
from .scenes import Scene
from .stability import EpsRangeError

__all__ = ["COLUMNS", "UNITS", "AdapterLike", "ReferenceSimulator", "SimulationDivergedError",
           "SimulationResult"]


class SimulationDivergedError(ArithmeticError):
    """A loop signal became non-finite during a reference simulation."""

# Recorded columns, in order (units: s, s, 1, 1, nm, nm, um, um, nm, um, um, nm, V, V, V, nm/um)
COLUMNS = ("time", "tau", "eps", "eps_hat", "e_z", "L_e", "p_x", "p_y", "p_z", "r_x", "r_y",
           "height", "u_x", "u_y", "u_z", "grad_x")
UNITS = ("s", "s", "1", "1", "nm", "nm", "um", "um", "nm", "um", "um", "nm", "V", "V", "V",
         "nm/um")


class AdapterLike(Protocol):
    """What the simulator needs of a scan-rate adapter."""

    eps: float
    tau: float

    def step(self, h: float, e_z: float, grad_x: float = 0.0) -> None: ...


@dataclass
class SimulationResult:
    """Recorded rows (one per ``record_every`` steps) and run figures."""

    data: np.ndarray  # (rows, len(COLUMNS))
    steps: int
    t_end: float
    tau_end: float
    wall_time_s: float
    complete: bool
    meta: dict[str, Any] = field(default_factory=dict)

    def column(self, name: str) -> np.ndarray:
        """One recorded column by name."""
        return self.data[:, COLUMNS.index(name)]

    @property
    def us_per_step(self) -> float:
        """Wall time per communication step, in microseconds."""
        return 1e6 * self.wall_time_s / max(self.steps, 1)


class ReferenceSimulator:
    """Steps the whole closed loop of one scenario with one adapter.

    Parameters
    ----------
    scenario : Scene
        Pattern, sample, actuators, gains and step ``h``.
    adapter : AdapterLike
        The scan-rate law (fresh: the simulator does not reset it).
    scans : int
        Consecutive scans (forward, back, ...) before the run ends.
    eps_max : float, optional
        The largest ``eps`` the adapter can command (default: the adapter's own
        ``params.eps_max`` where it has one); if known, the scenario is refused before
        anything runs when a loop is unstable there. In any case the run stops with
        :class:`EpsRangeError` the moment the adapter commands ``eps >= eps_bar``, and
        with :class:`SimulationDivergedError` if a signal becomes non-finite.
    """

    def __init__(self, scenario: Scene, adapter: AdapterLike, *, scans: int = 1,
                 eps_max: float | None = None) -> None:
        if scans < 1:
            raise ValueError(f"scans must be >= 1, not {scans}")
        self.scenario = scenario
        self.adapter = adapter
        self.scans = scans
        if eps_max is None:
            eps_max = getattr(getattr(adapter, "params", None), "eps_max", None)
        if eps_max is not None:
            self.eps_bar = scenario.check(eps_max).eps_bar
        else:
            self.eps_bar = scenario.stability_limit(sampled=True).eps_bar
        h = scenario.h
        self.gx = DiscreteStateSpace(scenario.x_actuator(), h)
        self.gy = DiscreteStateSpace(scenario.y_actuator(), h)
        self.gz = DiscreteStateSpace(scenario.z_actuator(), h)
        self.cx, self.cy = scenario.xy_controllers()
        self.cz = scenario.z_controller()

    def run(self, t_end: float | None = None, record_every: int = 1,
            block_rows: int = 65536,
            on_block: Callable[[np.ndarray], None] | None = None) -> SimulationResult:
        """Run until ``tau`` reaches the end of the scans (or ``t_end``).

        Rows are kept in blocks of ``block_rows``; with ``on_block`` each full block is
        handed over instead of kept (the receiver owns it), so memory stays flat however
        long the run.
        """
        if not (isinstance(record_every, int) and record_every >= 1):
            raise ValueError(f"record_every must be an integer >= 1, not {record_every!r}")
        if not (isinstance(block_rows, int) and block_rows >= 1):
            raise ValueError(f"block_rows must be an integer >= 1, not {block_rows!r}")
        if t_end is not None and not (math.isfinite(t_end) and t_end >= 0.0):
            raise ValueError(f"t_end must be a finite time >= 0 s, not {t_end!r}")
        sc = self.scenario
        eps_bar = self.eps_bar
        h = sc.h
        adapter = self.adapter
        gx, gy, gz, cx, cy, cz = self.gx, self.gy, self.gz, self.cx, self.cy, self.cz
        reference = sc.pattern.reference
        height_and_gradient = sc.sample.height_and_gradient
        tau_stop = sc.pattern.tau_end_of(self.scans)
        k_stop = math.inf if t_end is None else round(t_end / h)
        blocks: list[np.ndarray] = []
        block = np.empty((block_rows, len(COLUMNS)))
        row = 0
        k = 0
        t = 0.0
        complete = False
        wall0 = time.perf_counter()
        while True:
            # Outputs at t_k from the states at t_k.
            p_x = gx.output()
            p_y = gy.output()
            p_z = gz.output()
            f, grad_x, _ = height_and_gradient(p_x, p_y)
            e_z = p_z + f
            eps = adapter.eps
            tau = adapter.tau
            r_x, r_y = reference(tau)
            cx.set_eps(eps)
            cy.set_eps(eps)
            u_x = cx.output()
            u_y = cy.output()
            u_z = cz.output()
            if eps >= eps_bar:
                raise EpsRangeError(
                    f"the adapter commands eps = {eps:.6g} >= eps_bar = {eps_bar:.6g}, the XY "
                    f"stability limit, at t = {t:.6g} s, tau = {tau:.6g} s")
            if not math.isfinite(e_z + u_x + u_y + u_z):
                raise SimulationDivergedError(
                    f"non-finite loop signal at t = {t:.6g} s, tau = {tau:.6g} s: e_z = {e_z}, "
                    f"u_x = {u_x}, u_y = {u_y}, u_z = {u_z}")
            if k % record_every == 0:
                block[row] = (t, tau, eps, getattr(adapter, "eps_hat", eps), e_z,
                              getattr(adapter, "L_e", math.nan), p_x, p_y, p_z, r_x, r_y, f,
                              u_x, u_y, u_z, grad_x)
                row += 1
                if row == block_rows:
                    if on_block is not None:
                        on_block(block)
                    else:
                        blocks.append(block)
                    block = np.empty((block_rows, len(COLUMNS)))
                    row = 0
            if tau >= tau_stop:
                complete = True
                break
            if k >= k_stop:
                break
            # Advance every state to t_{k+1} with the inputs held.
            gx.step(u_x)
            gy.step(u_y)
            gz.step(u_z)
            cx.step(r_x - p_x)
            cy.step(r_y - p_y)
            cz.step(e_z)
            adapter.step(h, e_z, grad_x)
            k += 1
            t = k * h
        wall = time.perf_counter() - wall0
        if on_block is not None and row:
            on_block(block[:row])
            blocks = []
        else:
            blocks.append(block[:row])
        data = np.concatenate(blocks) if blocks else np.empty((0, len(COLUMNS)))
        return SimulationResult(data=data, steps=k, t_end=t, tau_end=adapter.tau,
                                wall_time_s=wall, complete=complete,
                                meta={"tau_stop": tau_stop, "h": h})
