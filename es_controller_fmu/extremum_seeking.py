"""The extremum-seeking scan-rate adapter of Wang et al., Section III.

This module's one job is the adaptation law, sample by sample at uniform ``t`` (hence
non-uniform ``tau``):

- dither: ``eps = eps_hat + a sin(omega tau)``;
- performance: ``q = Q(L_e, L_s)`` (see :mod:`es_controller_fmu.line_metric`);
- MOPP gradient estimate:
  ``eta = omega/(a pi) int_{tau - 2 pi/omega}^{tau} q(s) sin(omega (s - tau_phi)) ds``;
- optimiser: ``d eps_hat / d tau = a^2 omega delta eta``, on from
  ``tau = optimiser_start`` (default ``T_l + 2 pi/omega``, the paper's choice);
- scan progress: ``tau += eps h`` per communication step ``h`` (compensated sum).

That is ``law = "paper"`` (the default). ``law = "robust"`` keeps all of it but the
optimiser: ``d eps_hat / d tau = kappa d`` with ``d`` the Gauss-Newton step of
:mod:`es_controller_fmu.robust_law` in place of ``a^2 omega delta eta``, limited to
``|d ln eps_hat / d tau| <= rho`` (``robust_gain``, ``robust_rate_max``); ``eta`` is then
that step's gradient ``dq/deps``.

Discretisation (per :meth:`ExtremumSeekingAdapter.step`, inputs sampled at ``t_k``):
the sample ``e_z(t_k)`` belongs to ``tau_k``; ``L_e``, ``L_s``, ``q`` and ``eta`` are
evaluated at ``tau_k`` with trapezoidal integration over the actual ``tau`` spacing;
``tau_{k+1} = tau_k + eps_k h``; ``eps_hat`` takes a forward-Euler step in ``tau``
(``+ a^2 omega delta eta_k (tau_{k+1} - tau_k)``, when ``tau_k >= optimiser_start``);
and ``eps_{k+1}`` is the dithered value at ``tau_{k+1}``.

Safe range (Theorem 1 assumes ``0 < eps < eps_bar``): ``eps_hat`` is projected onto
``[eps_min + a, eps_max - a]`` (anti-windup by clamping the integrator itself: it never
winds up beyond the bound and leaves it as soon as the gradient points inwards), so the
dither stays whole and ``eps`` stays in ``[eps_min, eps_max]``; the output is clipped
to that range as a last guard. ``limit_active`` reports that ``eps_hat`` sits on a
bound. Because ``eps >= eps_min > 0``, ``tau`` grows by at least ``eps_min h`` per step:
every scan ends, whatever the start, after at most ``tau_end / eps_min`` of physical
time.

The default ``eps_max = 0.2`` is a placeholder below the XY stability limit of the
paper's raster (about 0.24 for N = 100); the master and the scenarios set it from the
limit they compute for the actual XY controllers.

Where the paper's tuning converges (measured on stand-in plants, see
``tests/es_controller_fmu/test_extremum_seeking.py``): the MOPP estimate carries an
error term proportional to the drift of ``eps_hat`` within one dither period; relative
to the true gradient ``J'`` it is about ``2 a delta |J'|``. With ``a = 0.001``,
``delta = 2`` it exceeds 1 once ``|J'| > 250 nm^2``, that is for starts far from the
optimum, and the adaptation then swings between the limits instead of converging
(Scenario One shape: starts 0.01-0.04 converge, 0.005 does not). Near the optimum the
averaged loop is ``d eps_hat/d tau = -lambda (eps_hat - eps*)`` with
``lambda = 2 a^2 omega delta k^2`` for ``L_e = k eps`` (20 to 115 per unit ``tau`` over
Scenario One); treating the MOPP filter as a moving average puts its linear limit near
``lambda = pi omega / 4``, i.e. ``delta = pi / (8 a^2 k^2)`` (2.9 at k = 371), but that
estimate is conservative: ``delta = 4`` still holds a start at the optimum. The limit
that matters in practice is the large-signal one above.

``rate_max`` (not in the paper; default: no limit) bounds ``|d eps_hat/d tau|``, which
bounds that error term by ``2 rate_max / (a omega)`` of the gradient: ``rate_max =
a omega / 4`` halves it at most and made every start tried converge for ``delta``
from 0.5 to 8, at the price of a slower approach from far starts (at most
``rate_max`` per unit ``tau``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from es_controller_fmu.adapter import ParameterError
from es_controller_fmu.line_metric import LineMetric
from es_controller_fmu.param_spec import param, ref
from es_controller_fmu.params import LineMetricParams
from es_controller_fmu.robust_law import ROBUST_TARGETS, GaussNewtonLaw
from es_controller_fmu.windows import MovingIntegral

__all__ = [
    "LAWS",
    "ExtremumSeekingAdapter",
    "ExtremumSeekingParams",
    "MoppEstimator",
    "scenario_one_es_params",
    "scenario_two_es_params",
]

_INF = math.inf
_sin = math.sin

LAWS = ("paper", "robust")
"""The adaptation laws: Section III exactly, or the Gauss-Newton step of
:mod:`es_controller_fmu.robust_law`."""


@dataclass(frozen=True, kw_only=True)
class ExtremumSeekingParams(LineMetricParams):
    """Parameters of :class:`ExtremumSeekingAdapter` (defaults: Scenario One).

    Attributes
    ----------
    a : float
        Dither amplitude (> 0).
    omega : float
        Dither frequency in ``tau`` (rad/s, > 0).
    delta : float
        Optimiser gain (1/nm^2 for ``q`` in nm^2, > 0).
    eps_hat0 : float
        Initial estimate, in ``[eps_min, eps_max]``; projected onto
        ``[eps_min + a, eps_max - a]``.
    eps_min, eps_max : float
        Safe range of ``eps``: ``0 < eps_min`` and ``eps_max > eps_min + 2 a``.
    optimiser_start : float or None
        ``tau`` (s) from which the optimiser integrates; None is ``T_l + 2 pi/omega``
        (the paper's choice), ``inf`` never (a dithered fixed rate). In the FMU a
        negative value stands for None.
    rate_max : float
        Limit of ``|d eps_hat/d tau|`` (1/s, > 0), under either law; ``inf`` (default,
        the paper) is no limit; ``a omega / 4`` makes far starts of the paper's law
        converge. In the FMU 0 stands for inf.
    law : {"paper", "robust"}
        The adaptation law: ``"paper"`` (default) is Section III,
        ``d eps_hat/d tau = a^2 omega delta eta``; ``"robust"`` integrates the
        Gauss-Newton step ``d`` of :mod:`es_controller_fmu.robust_law`,
        ``d eps_hat/d tau = robust_gain d``, which converges from any start whatever the
        slope of the line error. ``delta`` is the paper law's only; the ``robust_*``
        fields are the robust law's only.
    robust_target : {"mean", "centre"}
        What the robust law holds at the optimum: ``"mean"`` (default) the dithered
        scan's mean line error at the set point, ``"centre"`` the undithered scan's (the
        ``eps*`` of Theorem 1; the dithered ``L_e`` then sits above it by the dither's
        share).
    robust_gain : float
        ``kappa`` (1/s, > 0): ``d eps_hat/d tau = kappa d``.
    robust_rate_max : float
        ``rho`` (1/s, > 0): limit of ``|d ln eps_hat/d tau|`` under the robust law;
        ``inf`` is none (in the FMU 0 stands for inf).
    robust_slope_min, robust_slope_max : float
        Clamp of the slope estimate ``zeta = dL_e/deps`` (nm per unit ``eps``,
        ``0 < min < max``).

    Also the line-metric fields of :class:`~es_controller_fmu.params.LineMetricParams`.
    """

    a: float = param(0.001, unit="1", description="dither amplitude a", low=0.0, low_open=True)
    omega: float = param(210.0, unit="rad/s", description=(
        "dither frequency omega in tau"), low=0.0, low_open=True)
    delta: float = param(2.0, unit="1/nm2", description=(
        "optimiser gain delta: d eps_hat/d tau = a^2 omega delta eta"), low=0.0, low_open=True)
    eps_hat0: float = param(0.02, unit="1", description=(
        "initial estimate eps_hat(0), in [eps_min, eps_max]"),
        low=ref("eps_min"), high=ref("eps_max"))
    eps_min: float = param(1e-3, unit="1", description=(
        "lower limit of eps (> 0: tau never stops, every scan ends)"), low=0.0, low_open=True)
    eps_max: float = param(0.2, unit="1", description=(
        "upper limit of eps (Theorem 1's eps_bar; set it below the XY stability limit)"),
        low=ref("eps_min") + 2 * ref("a"), low_open=True)
    optimiser_start: float | None = param(None, unit="s", description=(
        "tau from which the optimiser runs; negative: T_l + 2 pi/omega"),
        low=0.0, allow_inf=True, fmu="negative_is_none")
    rate_max: float = param(math.inf, unit="1/s", description=(
        "limit of |d eps_hat/d tau|, either law (not in the paper; 0 or inf: none)"),
        low=0.0, low_open=True, allow_inf=True, fmu="zero_is_inf")
    law: str = param("paper", unit="", description=(
        "adaptation law: paper (Section III, d eps_hat/d tau = a^2 omega delta eta) | "
        "robust (Gauss-Newton step on the line metric: converges from any start)"),
        choices=LAWS)
    robust_target: str = param("mean", unit="", description=(
        "robust law: mean (the dithered scan's mean L_e at the set point) | centre "
        "(the undithered scan's: eps* of Theorem 1)"), choices=ROBUST_TARGETS)
    robust_gain: float = param(200.0, unit="1/s", description=(
        "robust law: kappa > 0, d eps_hat/d tau = kappa d (d: the Newton step)"),
        low=0.0, low_open=True)
    robust_rate_max: float = param(20.0, unit="1/s", description=(
        "robust law: limit rho > 0 of |d ln eps_hat/d tau| (0 or inf: none)"),
        low=0.0, low_open=True, allow_inf=True, fmu="zero_is_inf")
    robust_slope_min: float = param(10.0, unit="nm", description=(
        "robust law: lower clamp > 0 of the slope estimate dL_e/deps"),
        low=0.0, low_open=True)
    robust_slope_max: float = param(1e4, unit="nm", description=(
        "robust law: upper clamp of the slope estimate dL_e/deps (> robust_slope_min)"),
        low=ref("robust_slope_min"), low_open=True)

    @property
    def dither_period(self) -> float:
        """``2 pi / omega``: the MOPP window in ``tau`` (s)."""
        return 2.0 * math.pi / self.omega

    @property
    def optimiser_start_tau(self) -> float:
        """The resolved ``optimiser_start`` (s)."""
        if self.optimiser_start is None:
            return self.line_period + self.dither_period
        return self.optimiser_start


def scenario_one_es_params(**overrides: Any) -> ExtremumSeekingParams:
    """The paper's Scenario One tuning (sinusoidal raster, tilted plane).

    ``a = 0.001``, ``omega = 210``, ``delta = 2``, ``tau_phi = 6e-3``, ``T_l = 0.01``,
    ``p = inf``, ``e_z* = 4 nm``, performance ``-(L_e - e_z*)^2``.

    Parameters
    ----------
    **overrides
        Fields to change (for example ``eps_hat0``, ``eps_max``).
    """
    base = ExtremumSeekingParams(a=0.001, omega=210.0, delta=2.0, tau_phi=6e-3,
                                 line_period=0.01, p=math.inf, e_z_star=4.0,
                                 performance="setpoint")
    return replace(base, **overrides)


def scenario_two_es_params(**overrides: Any) -> ExtremumSeekingParams:
    """The paper's Scenario Two tuning (spiral, grating): as One with ``omega = 200``,
    ``delta = 0.5``.

    Parameters
    ----------
    **overrides
        Fields to change.
    """
    return scenario_one_es_params(**{"omega": 200.0, "delta": 0.5, **overrides})


class MoppEstimator:
    """Mean-over-perturbation-period gradient estimate (paper eq. (eta)).

    ``eta(tau) = omega/(a pi) int_{tau - 2 pi/omega}^{tau} q(s) sin(omega (s - tau_phi)) ds``
    over the piecewise-linear interpolant of the samples of the integrand.

    Parameters
    ----------
    a : float
        Dither amplitude.
    omega : float
        Dither frequency in ``tau``.
    tau_phi : float
        Phase delay.
    """

    __slots__ = ("_gain", "_omega", "_phase", "_window", "value")

    def __init__(self, a: float, omega: float, tau_phi: float) -> None:
        if not (a > 0.0 and omega > 0.0):
            raise ParameterError(f"MoppEstimator: a and omega must be > 0, got {a!r}, "
                                 f"{omega!r}")
        self._window = MovingIntegral(2.0 * math.pi / omega)
        self._gain = omega / (a * math.pi)
        self._omega = omega
        self._phase = omega * tau_phi
        self.value = 0.0

    def reset(self) -> None:
        """Forget all samples."""
        self._window.reset()
        self.value = 0.0

    def push(self, tau: float, q: float) -> float:
        """Add ``q(tau)`` and return ``eta(tau)``."""
        eta = self._gain * self._window.push(tau, q * _sin(self._omega * tau - self._phase))
        self.value = eta
        return eta

    def snapshot(self) -> tuple[Any, ...]:
        """An independent copy of the state."""
        return (self._window.snapshot(), self.value)

    def restore(self, snap: tuple[Any, ...]) -> None:
        """Reinstate a state returned by :meth:`snapshot`."""
        window, value = snap
        self._window.restore(window)
        self.value = value


class ExtremumSeekingAdapter:
    """Extremum-seeking scan-rate adapter (implements ``ScanRateAdapter``).

    Parameters
    ----------
    params : ExtremumSeekingParams
        Tuning, safe range and performance function.

    Attributes
    ----------
    eps, tau, eps_hat, q, L_e, eta, limit_active, optimiser_on
        As in :class:`~es_controller_fmu.adapter.ScanRateAdapter`.
    L_s : float
        Delayed scan rate ``eps(tau - tau_phi)`` of the latest sample.
    params : ExtremumSeekingParams
        The parameters.
    """

    __slots__ = ("L_e", "L_s", "_a", "_gain", "_hi", "_initial", "_kappa", "_lo", "_metric",
                 "_mopp", "_omega", "_rate_max", "_rho", "_robust", "_start", "_tau_c", "eps",
                 "eps_hat", "eta", "limit_active", "optimiser_on", "params", "q", "tau")

    def __init__(self, params: ExtremumSeekingParams) -> None:
        if not isinstance(params, ExtremumSeekingParams):
            raise TypeError(f"ExtremumSeekingAdapter needs ExtremumSeekingParams, got "
                            f"{type(params).__name__}")
        self.params = params
        self._a = params.a
        self._omega = params.omega
        self._gain = params.a * params.a * params.omega * params.delta
        self._lo = params.eps_min + params.a
        self._hi = params.eps_max - params.a
        self._start = params.optimiser_start_tau
        self._rate_max = params.rate_max
        self._metric = LineMetric(params)
        self._mopp = MoppEstimator(params.a, params.omega, params.tau_phi)
        # law = "robust": the Newton step replaces the MOPP gradient (None: the paper's law).
        self._robust = GaussNewtonLaw(params) if params.law == "robust" else None
        self._kappa = params.robust_gain
        self._rho = params.robust_rate_max
        self._init_scalars()
        self._initial = self.get_state()

    def _init_scalars(self) -> None:
        p = self.params
        eps_hat = min(max(p.eps_hat0, self._lo), self._hi)
        self.eps_hat = eps_hat
        self.eps = eps_hat  # the dither a sin(omega tau) is zero at tau = 0
        self.tau = 0.0
        self._tau_c = 0.0
        self.q = 0.0
        self.L_e = 0.0
        self.L_s = eps_hat
        self.eta = 0.0
        self.limit_active = eps_hat <= self._lo or eps_hat >= self._hi
        self.optimiser_on = self._start <= 0.0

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
        tau = self.tau
        eps = self.eps
        eps_hat = self.eps_hat
        L_e, L_s, q = self._metric.push(tau, e_z, eps)
        robust = self._robust
        if robust is None:
            eta = self._mopp.push(tau, q)
        else:
            newton = robust.push(tau, e_z, eps, L_e, eps_hat)
            eta = robust.gradient
        # tau_{k+1} = tau_k + eps_k h, Kahan-compensated over 10^6 steps.
        dtau = eps * h
        y = dtau - self._tau_c
        tau_next = tau + y
        self._tau_c = (tau_next - tau) - y
        start = self._start
        if tau >= start:
            if robust is None:
                rate = self._gain * eta
                limit = self._rate_max
            else:
                rate = self._kappa * newton
                limit = self._rho * eps_hat  # |d ln eps_hat/d tau| <= rho
                if limit > self._rate_max:
                    limit = self._rate_max
            if rate > limit:
                rate = limit
            elif rate < -limit:
                rate = -limit
            eps_hat += rate * dtau
        lo = self._lo
        hi = self._hi
        # Projection onto [eps_min + a, eps_max - a]: the integrator cannot wind up.
        if eps_hat >= hi:
            eps_hat = hi
            self.limit_active = True
        elif eps_hat <= lo:
            eps_hat = lo
            self.limit_active = True
        else:
            self.limit_active = False
        eps_next = eps_hat + self._a * _sin(self._omega * tau_next)
        # Last guard; inactive while eps_hat is projected as above.
        lo -= self._a
        hi += self._a
        self.eps = lo if eps_next < lo else (hi if eps_next > hi else eps_next)
        self.eps_hat = eps_hat
        self.tau = tau_next
        self.optimiser_on = tau_next >= start
        self.q = q
        self.L_e = L_e
        self.L_s = L_s
        self.eta = eta

    def reset(self) -> None:
        """Return to the initial state."""
        self.set_state(self._initial)

    def get_state(self) -> tuple[Any, ...]:
        """A deep, independent snapshot (window buffers included)."""
        return ("ExtremumSeekingAdapter", self.params,
                (self.eps, self.tau, self._tau_c, self.eps_hat, self.q, self.L_e, self.L_s,
                 self.eta, self.limit_active, self.optimiser_on),
                self._metric.snapshot(), self._mopp.snapshot(),
                None if self._robust is None else self._robust.snapshot())

    def set_state(self, state: tuple[Any, ...]) -> None:
        """Reinstate a snapshot from :meth:`get_state` of an adapter with equal params."""
        tag, params, scalars, metric, mopp, robust = state
        if tag != "ExtremumSeekingAdapter" or params != self.params:
            raise ValueError("set_state: the state comes from another adapter or parameters")
        (self.eps, self.tau, self._tau_c, self.eps_hat, self.q, self.L_e, self.L_s,
         self.eta, self.limit_active, self.optimiser_on) = scalars
        self._metric.restore(metric)
        self._mopp.restore(mopp)
        if self._robust is not None:
            self._robust.restore(robust)
