"""The Ren 2016 rule-based scan-rate baseline, as a documented reconstruction.

This module's one job is the comparison law of Wang et al., Section IV-B: a traversing
speed that reacts to the instantaneous sample gradient and regulation error.

**This is a reconstruction.** Wang et al. cite the law as [Ren2016] (J. Ren and
Q. Zou, 2016) but do not print it; the stored references we could search did not hold
that paper. What the formula rests on, all from Wang et al.:

- its parameters: ``kappa = 1``, ``grad h* = 50`` (nm/um), ``d* = 3`` (nm) and the
  desired traversing speed ``xdot* = 10 um/s``, chosen "to achieve a similar scan
  duration" as the adaptive scan;
- its inputs: the true sample gradient (fed directly, as Wang et al. did for Scenario
  One) and the regulation error;
- its character: rule-based, it "reacts to the instantaneous regulation error" and
  "reacts immediately to regulation error changes, resulting in large fluctuations in
  the scan rate", and it "does not maintain the moving maximum of regulation error at
  the specified value" while "taking slightly longer to finish the scan".

The law implemented (memoryless, per communication step)::

    v   = xdot* * min(1, (grad_h* / |grad_x|)^kappa) * min(1, (d* / |e_z|)^kappa)
    eps = clip(v / v_nominal, eps_min, eps_max)

with ``v_nominal`` the tip speed along x at ``eps = 1`` (um/s): ``2 L / T_l = 800 um/s``
for the paper's triangular raster (``L = 4 um``, ``T_l = 0.01 s``), computed from the
``scan_size`` and ``line_period`` parameters (named as the scan generator's, so one
``-p scan_size=...`` changes both). Assumptions and why:

- the speed is ``xdot*`` where the sample is no steeper than ``grad_h*`` and the error
  within ``d*``, and only ever reduced (thresholds act as limits, not set points);
- for ``kappa = 1`` the reductions are exact for a Z loop whose error grows in
  proportion to the topography rate ``|grad_x| v`` (an integral Z controller's ramp
  error): ``v ~ grad_h*/|grad_x|`` holds that rate at ``xdot* grad_h*``, and
  ``v ~ d*/|e_z|`` is the one-step proportional correction that brings such an error
  back to ``d*``;
- ``kappa`` is read as an exponent (the aggressiveness of the reduction). At the only
  value the paper uses, ``kappa = 1``, this coincides with the gain reading
  ``v = xdot* / (1 + kappa (|grad_x|/grad_h* - 1))`` above the threshold;
- ``grad_x`` is the gradient along the fast (x) axis at the tip, in nm/um; its sign is
  irrelevant.

``eps_hat`` reports ``eps``, ``eta = 0``; ``limit_active`` reports that ``eps_min`` or
``eps_max`` clipped the law's value; the line metric ``L_e``, ``L_s``, ``q`` is computed
as for the extremum-seeking adapter so that runs compare.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from es_controller_fmu.line_metric import LineMetric
from es_controller_fmu.param_spec import param, ref
from es_controller_fmu.params import LineMetricParams

__all__ = ["RenAdapter", "RenParams", "ren_traversing_speed"]

_INF = math.inf


@dataclass(frozen=True, kw_only=True)
class RenParams(LineMetricParams):
    """Parameters of :class:`RenAdapter` (defaults: Wang et al., Section IV-B).

    Attributes
    ----------
    kappa : float
        Exponent of the speed reductions (> 0).
    grad_h_star : float
        Gradient threshold ``grad h*`` (nm/um, > 0).
    d_star : float
        Error threshold ``d*`` (nm, > 0).
    xdot_star : float
        Desired traversing speed ``xdot*`` (um/s, > 0).
    scan_size : float
        Scan size ``L`` (um, > 0); with ``line_period`` it gives :attr:`nominal_speed`.
    eps_min, eps_max : float
        Safe range of ``eps`` (``0 < eps_min < eps_max``).

    Also the line-metric fields of :class:`~es_controller_fmu.params.LineMetricParams`.
    """

    kappa: float = param(1.0, unit="1", description="exponent kappa of the speed reductions",
                         low=0.0, low_open=True)
    grad_h_star: float = param(50.0, unit="nm/um", description=(
        "gradient threshold grad h*: slower where |grad_x| exceeds it"), low=0.0, low_open=True)
    d_star: float = param(3.0, unit="nm", description=(
        "error threshold d*: slower where |e_z| exceeds it"), low=0.0, low_open=True)
    xdot_star: float = param(10.0, unit="um/s", description=(
        "desired traversing speed xdot*"), low=0.0, low_open=True)
    scan_size: float = param(4.0, unit="um", description=(
        "scan size L: the tip speed along x at eps = 1 is 2 L / T_l (triangular raster)"),
        low=0.0, low_open=True)
    eps_min: float = param(1e-3, unit="1", description="lower limit of eps (> 0)",
                           low=0.0, low_open=True)
    eps_max: float = param(0.2, unit="1", description="upper limit of eps",
                           low=ref("eps_min"), low_open=True)

    @property
    def nominal_speed(self) -> float:
        """Tip speed along x at ``eps = 1`` (um/s): ``2 L / T_l`` of a triangular raster."""
        return 2.0 * self.scan_size / self.line_period


def ren_traversing_speed(e_z: float, grad_x: float, params: RenParams) -> float:
    """The reconstructed Ren 2016 traversing speed (um/s), before clipping.

    Parameters
    ----------
    e_z : float
        Regulation error (nm).
    grad_x : float
        Sample gradient along x at the tip (nm/um).
    params : RenParams
        Thresholds, exponent and desired speed.

    Returns
    -------
    float
        ``xdot* min(1, (grad_h*/|grad_x|)^kappa) min(1, (d*/|e_z|)^kappa)``.
    """
    speed = params.xdot_star
    g = abs(grad_x)
    if g > params.grad_h_star:
        speed *= (params.grad_h_star / g) ** params.kappa
    d = abs(e_z)
    if d > params.d_star:
        speed *= (params.d_star / d) ** params.kappa
    return speed


class RenAdapter:
    """Rule-based scan rate after Ren 2016 (implements ``ScanRateAdapter``).

    Parameters
    ----------
    params : RenParams
        Law parameters, safe range and line-metric settings.

    Attributes
    ----------
    eps, tau, eps_hat, q, L_e, eta, limit_active, optimiser_on
        As in :class:`~es_controller_fmu.adapter.ScanRateAdapter`.
    L_s : float
        Delayed scan rate of the latest sample.
    speed : float
        Commanded traversing speed before clipping (um/s).
    """

    __slots__ = ("L_e", "L_s", "_d_star", "_g_star", "_initial", "_kappa", "_metric",
                 "_tau_c", "_v_to_eps", "_xdot", "eps", "eps_hat", "eta", "limit_active",
                 "optimiser_on", "params", "q", "speed", "tau")

    def __init__(self, params: RenParams) -> None:
        if not isinstance(params, RenParams):
            raise TypeError(f"RenAdapter needs RenParams, got {type(params).__name__}")
        self.params = params
        self._metric = LineMetric(params)
        self._xdot = params.xdot_star
        self._g_star = params.grad_h_star
        self._d_star = params.d_star
        self._kappa = params.kappa
        self._v_to_eps = 1.0 / params.nominal_speed
        self.speed = params.xdot_star
        self._set_eps(params.xdot_star * self._v_to_eps)
        self.tau = 0.0
        self._tau_c = 0.0
        self.eta = 0.0
        self.optimiser_on = False
        self.q = 0.0
        self.L_e = 0.0
        self.L_s = self.eps
        self._initial = self.get_state()

    def _set_eps(self, eps: float) -> None:
        p = self.params
        if eps < p.eps_min:
            eps, self.limit_active = p.eps_min, True
        elif eps > p.eps_max:
            eps, self.limit_active = p.eps_max, True
        else:
            self.limit_active = False
        self.eps = eps
        self.eps_hat = eps

    def step(self, h: float, e_z: float, grad_x: float = 0.0) -> None:
        """Consume ``e_z`` and ``grad_x`` sampled at ``t_k`` and advance to ``t_k + h``.

        Parameters
        ----------
        h : float
            Communication step (s, >= 0).
        e_z : float
            Z regulation error at ``t_k`` (nm), finite.
        grad_x : float, optional
            Sample gradient along x at the tip at ``t_k`` (nm/um), finite.

        Raises
        ------
        ValueError
            If ``h < 0`` or an input is not finite.
        """
        if not (h >= 0.0 and -_INF < e_z < _INF and -_INF < grad_x < _INF):
            raise ValueError(f"step needs h >= 0 and finite inputs, got h={h!r}, "
                             f"e_z={e_z!r}, grad_x={grad_x!r}")
        tau = self.tau
        self.L_e, self.L_s, self.q = self._metric.push(tau, e_z, self.eps)
        y = self.eps * h - self._tau_c
        tau_next = tau + y
        self._tau_c = (tau_next - tau) - y
        self.tau = tau_next
        # Same law as ren_traversing_speed, inlined: it runs once per step.
        speed = self._xdot
        g = grad_x if grad_x >= 0.0 else -grad_x
        if g > self._g_star:
            speed *= (self._g_star / g) ** self._kappa
        d = e_z if e_z >= 0.0 else -e_z
        if d > self._d_star:
            speed *= (self._d_star / d) ** self._kappa
        self.speed = speed
        self._set_eps(speed * self._v_to_eps)

    def reset(self) -> None:
        """Return to the initial state."""
        self.set_state(self._initial)

    def get_state(self) -> tuple[Any, ...]:
        """A deep, independent snapshot (window buffers included)."""
        return ("RenAdapter", self.params,
                (self.eps, self.eps_hat, self.limit_active, self.speed, self.tau,
                 self._tau_c, self.q, self.L_e, self.L_s),
                self._metric.snapshot())

    def set_state(self, state: tuple[Any, ...]) -> None:
        """Reinstate a snapshot from :meth:`get_state` of an adapter with equal params."""
        tag, params, scalars, metric = state
        if tag != "RenAdapter" or params != self.params:
            raise ValueError("set_state: the state comes from another adapter or parameters")
        (self.eps, self.eps_hat, self.limit_active, self.speed, self.tau, self._tau_c,
         self.q, self.L_e, self.L_s) = scalars
        self._metric.restore(metric)
