"""The fixed-rate scan-rate adapter: the paper's conventional baseline.

This module's one job is a constant scan-rate multiplier, ``eps = eps_fixed``, with
``tau = eps_fixed t`` (``t`` summed with compensation, so ``tau`` is ``eps_fixed t`` to
rounding). It computes the same line metric ``L_e``, ``L_s`` and ``q`` as the
extremum-seeking adapter so that runs compare; ``eps_hat = eps``, ``eta = 0`` and the
limit and optimiser flags are always false. The paper chooses ``eps_fixed`` so that the
fixed-rate scan takes as long as the adaptive one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from es_controller_fmu.line_metric import LineMetric
from es_controller_fmu.param_spec import param
from es_controller_fmu.params import LineMetricParams

__all__ = ["FixedRateAdapter", "FixedRateParams"]

_INF = math.inf


@dataclass(frozen=True, kw_only=True)
class FixedRateParams(LineMetricParams):
    """Parameters of :class:`FixedRateAdapter`.

    Attributes
    ----------
    eps_fixed : float
        The constant scan-rate multiplier (> 0).

    Also the line-metric fields of :class:`~es_controller_fmu.params.LineMetricParams`.
    """

    # No default rate; the FMU starts at 0.016, about the mean adaptive rate of Scenario
    # One (scenarios set it).
    eps_fixed: float = param(unit="1", description="constant scan-rate multiplier eps",
                             low=0.0, low_open=True, fmu_start=0.016)


class FixedRateAdapter:
    """Constant scan rate (implements ``ScanRateAdapter``).

    Parameters
    ----------
    params : FixedRateParams
        The rate and the line-metric settings.

    Attributes
    ----------
    eps, tau, eps_hat, q, L_e, eta, limit_active, optimiser_on
        As in :class:`~es_controller_fmu.adapter.ScanRateAdapter`.
    L_s : float
        Delayed scan rate of the latest sample (``eps_fixed``).
    t : float
        Physical time since the start (s).
    """

    __slots__ = ("L_e", "L_s", "_initial", "_metric", "_t_c", "eps", "eps_hat", "eta",
                 "limit_active", "optimiser_on", "params", "q", "t", "tau")

    def __init__(self, params: FixedRateParams) -> None:
        if not isinstance(params, FixedRateParams):
            raise TypeError(f"FixedRateAdapter needs FixedRateParams, got "
                            f"{type(params).__name__}")
        self.params = params
        self._metric = LineMetric(params)
        self.eps = params.eps_fixed
        self.eps_hat = params.eps_fixed
        self.eta = 0.0
        self.limit_active = False
        self.optimiser_on = False
        self.tau = 0.0
        self.t = 0.0
        self._t_c = 0.0
        self.q = 0.0
        self.L_e = 0.0
        self.L_s = params.eps_fixed
        self._initial = self.get_state()

    def step(self, h: float, e_z: float, grad_x: float = 0.0) -> None:
        """Consume ``e_z`` sampled at ``t_k`` and advance to ``t_k + h``.

        Parameters
        ----------
        h : float
            Communication step (s, >= 0).
        e_z : float
            Z regulation error at ``t_k`` (nm), finite.
        grad_x : float, optional
            Ignored (present so that the adapters are drop-in replacements).

        Raises
        ------
        ValueError
            If ``h < 0`` or ``e_z`` is not finite.
        """
        if not (h >= 0.0 and -_INF < e_z < _INF):
            raise ValueError(f"step needs h >= 0 and a finite e_z, got h={h!r}, e_z={e_z!r}")
        self.L_e, self.L_s, self.q = self._metric.push(self.tau, e_z, self.eps)
        # t summed with Kahan compensation; tau = eps t exactly, not a sum of eps h.
        t = self.t
        y = h - self._t_c
        t_next = t + y
        self._t_c = (t_next - t) - y
        self.t = t_next
        self.tau = self.eps * t_next

    def reset(self) -> None:
        """Return to the initial state."""
        self.set_state(self._initial)

    def get_state(self) -> tuple[Any, ...]:
        """A deep, independent snapshot (window buffers included)."""
        return ("FixedRateAdapter", self.params,
                (self.tau, self.t, self._t_c, self.q, self.L_e, self.L_s),
                self._metric.snapshot())

    def set_state(self, state: tuple[Any, ...]) -> None:
        """Reinstate a snapshot from :meth:`get_state` of an adapter with equal params."""
        tag, params, scalars, metric = state
        if tag != "FixedRateAdapter" or params != self.params:
            raise ValueError("set_state: the state comes from another adapter or parameters")
        self.tau, self.t, self._t_c, self.q, self.L_e, self.L_s = scalars
        self._metric.restore(metric)
