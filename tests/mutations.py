"""Deliberate faults for the test of the tests (``tests/test_the_tests.py``).

Loaded as a pytest plugin (``-p tests.mutations``) with ``COSIM_MUTATION=<name>``, it
breaks one thing before any test runs; the suite must then fail. Each mutation is one a
loose test let through: the step order, a controller coefficient off by 1e-10, a virtual
DAQ that ignores its noise setting (while reporting it), two sweep points that run each
other's overrides.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import replace
from typing import Any

__all__ = ["MUTATIONS"]


def _jacobi_order() -> None:
    """The master reads every output before any input (Jacobi), whatever it is asked."""
    from cosim_master import algorithm, step_plan

    real = step_plan.plan_steps

    def plan(components: Any, dependencies: Any, connections: Any,
             mode: str = "gauss-seidel") -> Any:
        return real(components, dependencies, connections, mode="jacobi")

    algorithm.plan_steps = plan


def _controller_gain() -> None:
    """The XY controllers' gain 1e-10 relative off (667 -> 667.0000000667)."""
    from plant_models.controllers import InternalModelController

    real = InternalModelController.__init__

    def init(self: Any, gain: float, *args: Any, **kwargs: Any) -> None:
        real(self, gain * (1.0 + 1e-10), *args, **kwargs)

    InternalModelController.__init__ = init  # type: ignore[method-assign]


def _daq_ignores_noise() -> None:
    """The virtual DAQ process gets no noise, while the DAQ reports the noise asked for."""
    from cosim_master.hil.virtual.process_driver import SimDaq

    def start(self: Any) -> None:
        quiet = replace(self.channel_map, inputs=tuple(
            replace(c, noise=0.0) for c in self.channel_map.inputs))
        config = {"channel_map": quiet, "plant": self._plant, "h": self.h,
                  "t0": self.t0, "bits": self.options.bits, "noise_volts": 0.0,
                  "latency": self.options.latency, "seed": self.options.seed,
                  "spin": self.spin, "watchdog": self.watchdog,
                  "kernel": self.options.kernel}
        self._conn.send(("start", config))
        self._expect("started", self.options.start_timeout)
        self._started = True

    SimDaq.start = start  # type: ignore[method-assign]


def _sweep_points_swapped() -> None:
    """Two points of a sweep run each other's overrides (their rows keep their values).

    The pair whose swept values differ least (relatively) in one parameter only: the
    swap a loose check lets through.
    """
    from cosim_master.sweep import sweep

    real = sweep.expand

    def closeness(a: Any, b: Any) -> float:
        differ = [(x, y) for (_, x), (_, y) in zip(a.values, b.values, strict=True) if x != y]
        if len(differ) != 1 or not all(isinstance(v, float) for v in differ[0]):
            return float("inf")
        x, y = differ[0]
        return abs(x - y) / max(abs(x), abs(y))

    def expand(spec: Any) -> Any:
        points = real(spec)
        pairs = [(closeness(a, b), i, j) for i, a in enumerate(points)
                 for j, b in enumerate(points) if i < j]
        _, i, j = min(pairs)
        a, b = points[i], points[j]
        points[i], points[j] = replace(a, overrides=b.overrides), replace(b, overrides=a.overrides)
        return points

    sweep.expand = expand


MUTATIONS: dict[str, Callable[[], None]] = {
    "jacobi-order": _jacobi_order,
    "controller-gain-1e-10": _controller_gain,
    "daq-ignores-noise": _daq_ignores_noise,
    "sweep-points-swapped": _sweep_points_swapped,
}


def pytest_configure(config: Any) -> None:
    name = os.environ.get("COSIM_MUTATION")
    if name:
        MUTATIONS[name]()
