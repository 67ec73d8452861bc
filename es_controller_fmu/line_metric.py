"""The line metric ``L_e``, the delayed rate ``L_s`` and the performance ``q`` per sample.

This module's one job is eq. (q)-(qs) of the paper evaluated sample by sample at
non-uniform ``tau``:

- ``L_e(tau) = (1/T_l int_{tau-T_l}^{tau} |e_z|^p dsigma)^(1/p)`` for finite ``p``, and
  ``max_{[tau-T_l, tau]} |e_z|`` for ``p = inf``, over the piecewise-linear interpolant
  of the samples (see :mod:`es_controller_fmu.windows`); before a whole line has been
  seen the missing history counts as zero error;
- ``L_s(tau) = eps(tau - tau_phi)``, the scan rate held at its initial value for
  negative arguments;
- ``q = Q(L_e, L_s)``, the configured performance function.

All three adapters compute it, so that their outputs compare.
"""

from __future__ import annotations

import math
from typing import Any

from es_controller_fmu.params import LineMetricParams
from es_controller_fmu.windows import DelayLine, MovingIntegral, MovingMax

__all__ = ["LineMetric"]

_INF = math.inf


class LineMetric:
    """Per-sample ``(L_e, L_s, q)`` of a scan-rate adapter.

    Parameters
    ----------
    params : LineMetricParams
        Line period, ``p``, set point, ``tau_phi`` and performance function.
    """

    __slots__ = ("_delay", "_inv_p", "_inv_t", "_p", "_perf", "_window", "params", "push")

    def __init__(self, params: LineMetricParams) -> None:
        self.params = params
        self._perf = params.performance_function()
        self._delay = DelayLine(params.tau_phi)
        if math.isinf(params.p):
            self._window: MovingMax | MovingIntegral = MovingMax(params.line_period)
            self.push = self._push_max
        else:
            self._window = MovingIntegral(params.line_period)
            self.push = self._push_lp
        self._p = params.p
        self._inv_p = 0.0 if math.isinf(params.p) else 1.0 / params.p
        self._inv_t = 1.0 / params.line_period

    def reset(self) -> None:
        """Forget all samples."""
        self._window.reset()
        self._delay.reset()

    def _push_max(self, tau: float, e_z: float, eps: float) -> tuple[float, float, float]:
        """Add the sample ``e_z`` at ``tau`` and the rate ``eps`` applied from ``tau`` on.

        Returns
        -------
        (L_e, L_s, q) : tuple of float
        """
        L_e = self._window.push(tau, abs(e_z))
        L_s = self._delay.push(tau, eps)
        q = self._perf(L_e, L_s)
        if not -_INF < q < _INF:  # a NaN or inf would poison the windows for good
            raise ValueError(self._bad_q(q, L_e, L_s, e_z))
        return L_e, L_s, q

    def _push_lp(self, tau: float, e_z: float, eps: float) -> tuple[float, float, float]:
        """Like :meth:`_push_max` for a finite ``p``."""
        try:
            power = abs(e_z) ** self._p
        except OverflowError:
            raise ValueError(f"|e_z|^p overflows: e_z = {e_z!r} nm with p = {self._p!r}; "
                             "the Z loop has diverged") from None
        integral = self._window.push(tau, power)
        # A tiny negative from cancellation in the running sum must not give NaN.
        L_e = (integral * self._inv_t) ** self._inv_p if integral > 0.0 else 0.0
        L_s = self._delay.push(tau, eps)
        q = self._perf(L_e, L_s)
        if not -_INF < q < _INF:
            raise ValueError(self._bad_q(q, L_e, L_s, e_z))
        return L_e, L_s, q

    def _bad_q(self, q: float, L_e: float, L_s: float, e_z: float) -> str:
        return (f"the performance function {self.params.performance!r} returned q = {q!r} "
                f"for L_e = {L_e!r} nm, L_s = {L_s!r} (e_z = {e_z!r} nm); it must be finite")

    def snapshot(self) -> tuple[Any, ...]:
        """An independent copy of the state (window buffers included)."""
        return (self._window.snapshot(), self._delay.snapshot())

    def restore(self, snap: tuple[Any, ...]) -> None:
        """Reinstate a state returned by :meth:`snapshot`."""
        window, delay = snap
        self._window.restore(window)
        self._delay.restore(delay)
