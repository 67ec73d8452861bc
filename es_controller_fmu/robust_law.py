"""The robust adaptation law of the extremum-seeking adapter: a Gauss-Newton step.

This module's one job is the Newton step ``d`` (in units of ``eps``) that the adapter's
``law = "robust"`` integrates, sample by sample at non-uniform ``tau``; the dither, the
line metric ``L_e``, the switch-on time and the projection onto the safe range stay the
paper's (:mod:`es_controller_fmu.extremum_seeking`). Symbols as in the paper, plus:

- the rate behind the line metric, ``eps_e``: for ``p = inf`` the scan rate at the
  sample that holds the maximum of ``|e_z|`` over the last line (``sigma_e``, its
  ``tau``), for finite ``p`` the ``|e_z|^p``-weighted mean rate over the line; and the
  dither phase there, ``s_e = sin(omega sigma_e)`` (its weighted mean for finite ``p``);
- the slope ``zeta = dL_e/deps``: the least-squares line through the pairs
  ``(eps_e, L_e)`` over the MOPP window ``[tau - 2 pi/omega, tau]``,
  ``zeta = Cov(L_e, eps_e) / Var(eps_e)``, clamped to ``[slope_min, slope_max]``
  (``slope_max`` when the window holds no spread of rates). With ``eps_hat`` held it is
  the dither's demodulation of ``L_e``; while ``eps_hat`` moves, the drift is one more
  known excursion of the rate, not an error of the estimate (the error that makes the
  paper's law lose far starts);
- the model of the line metric at the centre ``eps`` of the dither:
  ``L(eps) = L_e + zeta (eps - eps_e + a s_bar)`` with ``s_bar`` the mean of ``s_e`` over
  the MOPP window: the dithered scan's mean line error (``target = "mean"``), or without
  the ``a s_bar`` term the undithered scan's (``target = "centre"``); and ``L_s(eps) = eps``;
- the Gauss-Newton step on ``q(L(eps), L_s(eps))`` from ``eps_hat``:
  ``d = -G / H`` with ``G = q_L zeta + q_s`` (published as ``eta``) and
  ``H = q_LL zeta^2 + q_ss`` (the curvature of the model; the cross term, which only
  changes the step's length, is left out), the derivatives of ``q`` by central
  differences at ``(L(eps_hat), eps_hat)``. A model without negative curvature gives a
  step of infinite length in the direction of ``G`` (the adapter's rate limit bounds it).
  For the paper's ``q = -(L_e - e_z*)^2`` this is
  ``d = eps_e - a s_bar - eps_hat + (e_z* - L_e)/zeta``.

For a line error proportional to the rate, ``L_e = c eps_e``, the target
``eps_hat + d`` is the optimum itself, whatever ``eps_hat`` and ``c``: nothing of the
plant's curvature is left in the loop gain, and with ``zeta`` anywhere above ``c/2`` the
loop is stable for any delay.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from es_controller_fmu.windows import MovingArgMax, MovingIntegral

if TYPE_CHECKING:
    from es_controller_fmu.extremum_seeking import ExtremumSeekingParams

__all__ = ["ROBUST_TARGETS", "GaussNewtonLaw"]

ROBUST_TARGETS = ("mean", "centre")
"""What the robust law holds at the optimum: the dithered scan's mean line error, or the
undithered scan's (the rate of the paper's Theorem 1)."""

_sin = math.sin
_INF = math.inf
_FD_L = 1e-3  # central-difference step of L_e, relative to 1 + |L| (nm)
_FD_S = 1e-2  # central-difference step of L_s, relative to eps_hat


class GaussNewtonLaw:
    """The Newton step of ``law = "robust"`` (see the module docstring).

    Parameters
    ----------
    params : ExtremumSeekingParams
        Dither, line period, ``p``, performance function, ``robust_target`` and
        ``robust_slope_min``/``robust_slope_max``.

    Attributes
    ----------
    slope : float
        ``zeta`` of the latest sample (nm per unit ``eps``), clamped.
    gradient : float
        ``G = dq/deps`` of the model at ``eps_hat`` (nm^2 per unit ``eps``).
    eps_e : float
        The rate behind the latest ``L_e``.
    newton : float
        The latest Newton step ``d``.
    """

    __slots__ = ("_a", "_behind", "_mean_share", "_omega", "_p", "_perf", "_period",
                 "_push_behind", "_slope_max", "_slope_min", "_w_e", "_w_ee", "_w_l", "_w_le",
                 "_w_s", "_weighted", "eps_e", "gradient", "newton", "slope")

    def __init__(self, params: ExtremumSeekingParams) -> None:
        self._a = params.a
        self._omega = params.omega
        self._p = params.p
        self._perf = params.performance_function()
        self._slope_min = params.robust_slope_min
        self._slope_max = params.robust_slope_max
        self._mean_share = params.robust_target == "mean"
        line = params.line_period
        if math.isinf(params.p):
            self._behind: MovingArgMax | None = MovingArgMax(line)
            self._weighted: tuple[MovingIntegral, ...] = ()
            self._push_behind = self._behind_max
        else:
            self._behind = None
            # |e_z|^p, |e_z|^p eps, |e_z|^p sin(omega tau) over the line.
            self._weighted = (MovingIntegral(line), MovingIntegral(line), MovingIntegral(line))
            self._push_behind = self._behind_lp
        self._period = params.dither_period
        period = self._period
        # The MOPP window's moments of (eps_e, L_e) and of s_e.
        self._w_l = MovingIntegral(period)
        self._w_e = MovingIntegral(period)
        self._w_le = MovingIntegral(period)
        self._w_ee = MovingIntegral(period)
        self._w_s = MovingIntegral(period)
        self.slope = self._slope_max
        self.gradient = 0.0
        self.eps_e = 0.0
        self.newton = 0.0

    def _behind_max(self, tau: float, e_z: float, eps: float) -> tuple[float, float]:
        """``(eps_e, s_e)`` for ``p = inf``: at the sample holding the line maximum."""
        window = self._behind
        window.push(tau, abs(e_z), eps)  # type: ignore[union-attr]
        return window.payload_at, _sin(self._omega * window.tau_at)  # type: ignore[union-attr]

    def _behind_lp(self, tau: float, e_z: float, eps: float) -> tuple[float, float]:
        """``(eps_e, s_e)`` for finite ``p``: weighted by ``|e_z|^p`` over the line."""
        weight = abs(e_z) ** self._p  # finite: the line metric has checked it
        s = _sin(self._omega * tau)
        w_1, w_eps, w_sin = self._weighted
        total = w_1.push(tau, weight)
        with_eps = w_eps.push(tau, weight * eps)
        with_sin = w_sin.push(tau, weight * s)
        if total > 0.0:
            return with_eps / total, with_sin / total
        return eps, s  # no error over the line: the newest sample stands for it

    def push(self, tau: float, e_z: float, eps: float, L_e: float, eps_hat: float) -> float:
        """Add the sample at ``tau`` and return the Newton step ``d`` from ``eps_hat``.

        Parameters
        ----------
        tau : float
            Scan progress of the sample (s).
        e_z : float
            Its Z regulation error (nm).
        eps : float
            The scan rate at the sample (the adapter's ``eps`` at ``tau``).
        L_e : float
            The line metric of the sample (from the adapter's line metric).
        eps_hat : float
            The current estimate.

        Returns
        -------
        float
            ``d`` (may be ``+-inf`` where the model has no negative curvature).

        Raises
        ------
        ValueError
            The performance function is not finite next to the model's point.
        """
        eps_e, s_e = self._push_behind(tau, e_z, eps)
        i_l = self._w_l.push(tau, L_e)
        i_e = self._w_e.push(tau, eps_e)
        i_le = self._w_le.push(tau, L_e * eps_e)
        i_ee = self._w_ee.push(tau, eps_e * eps_e)
        i_s = self._w_s.push(tau, s_e)
        span = tau if tau < self._period else self._period  # history since tau = 0
        # zeta = Cov/Var over the window, both scaled by span^2.
        spread = span * i_ee - i_e * i_e
        slope = (span * i_le - i_l * i_e) / spread if spread > 0.0 else self._slope_max
        if slope < self._slope_min:
            slope = self._slope_min
        elif slope > self._slope_max:
            slope = self._slope_max
        offset = eps_hat - eps_e
        if self._mean_share and span > 0.0:
            offset += self._a * (i_s / span)
        L_model = L_e + slope * offset
        step, gradient = self.newton_step(L_model, eps_hat, slope)
        self.slope = slope
        self.gradient = gradient
        self.eps_e = eps_e
        self.newton = step
        return step

    def newton_step(self, L: float, L_s: float, slope: float) -> tuple[float, float]:
        """The Gauss-Newton step of the model at ``(L, L_s)`` with slope ``zeta``.

        Parameters
        ----------
        L : float
            The model's line metric at ``eps_hat`` (nm).
        L_s : float
            The model's delayed rate, ``eps_hat``.
        slope : float
            ``zeta`` (nm per unit ``eps``).

        Returns
        -------
        (d, G) : tuple of float
            The step and the gradient ``dq/deps``, the derivatives of ``q`` by central
            differences (steps ``1e-3 (1 + |L|)`` nm and ``1e-2 L_s``).
        """
        q = self._perf
        h_l = _FD_L * (1.0 + abs(L))
        h_s = _FD_S * L_s
        q_0 = q(L, L_s)
        q_lp = q(L + h_l, L_s)
        q_lm = q(L - h_l, L_s)
        q_sp = q(L, L_s + h_s)
        q_sm = q(L, L_s - h_s)
        gradient = (q_lp - q_lm) / (2.0 * h_l) * slope + (q_sp - q_sm) / (2.0 * h_s)
        curvature = ((q_lp - 2.0 * q_0 + q_lm) / (h_l * h_l) * slope * slope
                     + (q_sp - 2.0 * q_0 + q_sm) / (h_s * h_s))
        if not (-_INF < gradient < _INF and -_INF < curvature < _INF):
            raise ValueError(f"the robust law's Newton step needs a finite performance next "
                             f"to L_e = {L!r} nm, L_s = {L_s!r}; the performance function "
                             f"gave q = {q_0!r}, {q_lp!r}, {q_lm!r}, {q_sp!r}, {q_sm!r}")
        if curvature < 0.0:
            return -gradient / curvature, gradient
        if gradient > 0.0:
            return _INF, gradient
        return (-_INF if gradient < 0.0 else 0.0), gradient

    def snapshot(self) -> tuple[Any, ...]:
        """An independent copy of the state (window buffers included)."""
        behind = (self._behind.snapshot() if self._behind is not None
                  else tuple(w.snapshot() for w in self._weighted))
        return (behind, self._w_l.snapshot(), self._w_e.snapshot(), self._w_le.snapshot(),
                self._w_ee.snapshot(), self._w_s.snapshot(), self.slope, self.gradient,
                self.eps_e, self.newton)

    def restore(self, snap: tuple[Any, ...]) -> None:
        """Reinstate a state returned by :meth:`snapshot`."""
        (behind, w_l, w_e, w_le, w_ee, w_s, self.slope, self.gradient, self.eps_e,
         self.newton) = snap
        if self._behind is not None:
            self._behind.restore(behind)
        else:
            for window, part in zip(self._weighted, behind, strict=True):
                window.restore(part)
        self._w_l.restore(w_l)
        self._w_e.restore(w_e)
        self._w_le.restore(w_le)
        self._w_ee.restore(w_ee)
        self._w_s.restore(w_s)
