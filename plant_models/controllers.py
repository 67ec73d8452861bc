"""The paper's XY internal-model controllers and Z integral controller, discretised exactly.

This module's one job is the classical control of Example 3 and Section IV:
``G_c(s) = (k_d/s) prod_i C_i(s)`` with internal models whose frequencies scale
with the scan-rate multiplier ``eps``, realised so that the exact zero-order-hold
discretisation at the current ``eps`` costs a few sines and cosines per step
(no ``expm``), and the Z loop's integral controller.

Sign conventions (fixed, others code against them): the XY controller's input is
the tracking error ``e = r - p`` (um) and its output ``u`` (V); the Z controller's
input is ``e_z`` (nm) and its output ``u_z = -k_i * integral(e_z)`` (V). Both
controllers are strictly proper: :meth:`output` depends on the state only, so a
master may read it before it sets this step's input.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from plant_models.internal_models import InternalModel, ModelKind
from plant_models.lti import StateSpace
from plant_models.scan_patterns import ScanPattern

__all__ = [
    "IntegralController",
    "InternalModel",
    "InternalModelController",
    "ModelKind",
    "xy_controllers",
]

FloatArray = NDArray[np.float64]


def _theta_minus_sin_over_theta(theta: float) -> float:
    """``(theta - sin theta) / theta`` without cancellation for small ``theta``."""
    if theta < 0.5:
        t2 = theta * theta
        # Series theta^2/6 - theta^4/120 + ... (terms to theta^14: error < 1e-17 here).
        return t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0 * (
            1.0 - t2 / 110.0 * (1.0 - t2 / 156.0 * (1.0 - t2 / 210.0))))))
    return (theta - math.sin(theta)) / theta


class InternalModelController:
    """``G_c(s) = (gain/s) prod_i C_i(s)``, ZOH-discretised exactly at the current ``eps``.

    Realisation (why this one): partial fractions
    ``G_c(s) = alpha/s + sum_i (beta_i s + gamma_i)/(s^2 + w_i^2)`` with the
    integrator ``x0 = int e`` and, for each internal model, the states
    ``q_i = w_i^2/(s (s^2 + w_i^2)) e`` and ``z_i = w_i/(s^2 + w_i^2) e``:

    - ``x0' = e``, ``q_i' = w_i z_i``, ``z_i' = w_i (x0 - q_i)`` (the resonators
      are driven by the integrator);
    - ``u = gain x0 - sum_i beta_i q_i + sum_i (gamma_i / w_i) z_i``.

    Because every ``C_i`` depends on ``s/w_i`` only and all ``w_i`` scale with
    ``eps``, ``alpha``, ``beta_i`` and ``gamma_i / w_i`` do not depend on ``eps``:
    they are computed once, and ``eps`` enters only the rotation angles
    ``w_i h``. The plain partial-fraction states (``int e`` and ``s/(s^2+w^2) e``)
    would cancel in ``u``: for the Y raster model ``alpha = gain c^2 = 1.7e8``
    against ``beta = -gain (c^2 - 1)``, losing 5-6 digits; here the output adds
    terms of like size, and ``q_i`` is small wherever the two would nearly cancel.

    Discretisation: with ``e`` held over a step of length ``h`` and ``theta_i = w_i h``,
    the update is the exact ZOH of the continuous model at the current ``eps``
    (an integrator and, per model, a rotation by ``theta_i``), evaluated with
    ``1 - cos`` and ``theta - sin theta`` formed without cancellation.
    Calling :meth:`set_eps` between steps switches the dynamics and keeps the
    state (a frozen-``eps`` step, as in the paper's ``A_c(eps)``).

    Parameters
    ----------
    gain : float
        ``k_d`` of ``D(s) = k_d/s`` (the paper: 667).
    models : sequence of InternalModel
        Internal models with distinct ``base_frequency``.
    h : float
        Step length in s.
    eps : float, optional
        Initial scan-rate multiplier (>= 0).
    name : str, optional
        For messages (e.g. ``"X"``).

    Notes
    -----
    Per step: ``u = output()`` then ``step(e)``; call ``set_eps(eps)`` before
    ``output`` when ``eps`` changes (a repeated value is a cheap no-op).
    """

    def __init__(
        self,
        gain: float,
        models: Sequence[InternalModel],
        h: float,
        *,
        eps: float = 1.0,
        name: str = "XY controller",
    ) -> None:
        self.name = name
        if not (isinstance(gain, int | float) and math.isfinite(gain) and gain > 0.0):
            raise ValueError(f"{name}: gain must be a finite positive number, got {gain!r}")
        self.gain = float(gain)
        self.models: tuple[InternalModel, ...] = tuple(models)
        for m in self.models:
            if not isinstance(m, InternalModel):
                raise TypeError(f"{name}: models must be InternalModel, got {m!r}")
        freqs = sorted(m.base_frequency for m in self.models)
        for lo, hi in itertools.pairwise(freqs):
            # Coincident internal models would give a repeated pole pair, which
            # the partial-fraction realisation does not represent.
            if hi - lo <= 1e-9 * hi:
                raise ValueError(f"{name}: internal models must have distinct base "
                                 f"frequencies, got {freqs}")
        self._base = [m.base_frequency for m in self.models]
        self._beta, self._gamma_over_w = self._partial_fractions()
        # Output coefficients: u = gain x0 + sum cq_i q_i + cz_i z_i (eps-invariant).
        self._cq = [-b for b in self._beta]
        self._cz = list(self._gamma_over_w)
        self._m = len(self.models)
        self._x0 = 0.0
        self._q = [0.0] * self._m
        self._z = [0.0] * self._m
        self._eps = math.nan
        self.h = self._checked_step(h)
        self._bh = [b * self.h for b in self._base]  # theta_i = eps * bh_i
        self.set_eps(eps)

    def __repr__(self) -> str:
        return (f"InternalModelController({self.name!r}, gain={self.gain!r}, "
                f"models={self.models!r}, h={self.h!r}, eps={self._eps!r})")

    # -- design --
    def _partial_fractions(self) -> tuple[list[float], list[float]]:
        """``beta_i`` and ``gamma_i / w_i`` at ``eps = 1`` from the residues at ``j b_i``."""
        betas: list[float] = []
        gamma_over_w: list[float] = []
        for i, (mi, bi) in enumerate(zip(self.models, self._base, strict=True)):
            s = 1j * bi
            # Residue of gain N_i(s)/(s (s - j b_i)(s + j b_i)) prod_{k != i} C_k(s) at j b_i.
            r = self.gain * np.polyval(mi.numerator(bi), s) / (s * 2.0 * s)
            for k, (mk, bk) in enumerate(zip(self.models, self._base, strict=True)):
                if k != i:
                    r *= np.polyval(mk.numerator(bk), s) / np.polyval(mk.denominator(bk), s)
            betas.append(2.0 * r.real)
            gamma_over_w.append(-2.0 * r.imag)
        alpha = self.gain
        for mk, bk in zip(self.models, self._base, strict=True):
            alpha *= mk.numerator(bk)[-1] / bk**2
        # Each C_k is monic over monic, so G_c ~ gain/s at high frequency:
        # alpha + sum beta_i = gain. The realisation uses gain and beta_i.
        if abs(alpha + sum(betas) - self.gain) > 1e-8 * max(abs(alpha), self.gain):
            raise ArithmeticError(f"{self.name}: partial fractions inconsistent "
                                  f"(alpha={alpha}, betas={betas})")
        return betas, gamma_over_w

    def frequencies(self, eps: float) -> list[float]:
        """Internal-model frequencies ``w_i = eps * base_frequency_i`` (rad/s)."""
        return [eps * b for b in self._base]

    def transfer_function(self, eps: float) -> tuple[FloatArray, FloatArray]:
        """Continuous ``(num, den)`` of ``G_c(s)`` at ``eps``, from the factored form.

        This is the design formula, independent of the realisation used for stepping.
        """
        num = np.array([self.gain])
        den = np.array([1.0, 0.0])
        for m, w in zip(self.models, self.frequencies(eps), strict=True):
            num = np.polymul(num, m.numerator(w))
            den = np.polymul(den, m.denominator(w))
        return num, den

    def state_space(self, eps: float) -> StateSpace:
        """The continuous realisation that :meth:`step` discretises, at ``eps``.

        States ``(x0, q_1, z_1, q_2, z_2, ...)`` as in the class docstring.
        """
        n = 1 + 2 * self._m
        a = np.zeros((n, n))
        for i, w in enumerate(self.frequencies(eps)):
            iq, iz = 1 + 2 * i, 2 + 2 * i
            a[iq, iz] = w
            a[iz, 0] = w
            a[iz, iq] = -w
        b = np.zeros((n, 1))
        b[0, 0] = 1.0
        c = np.zeros((1, n))
        c[0, 0] = self.gain
        c[0, 1::2] = self._cq
        c[0, 2::2] = self._cz
        return StateSpace(a, b, c, np.zeros((1, 1)), f"{self.name} G_c(eps={eps:g})",
                          "um", "V")

    def discrete_matrices(self, eps: float | None = None) -> tuple[FloatArray, FloatArray]:
        """``(Phi, Gamma)`` of the step at ``eps`` (default: the current one), for analysis."""
        saved = self._eps, self.get_state()
        if eps is not None:
            self.set_eps(eps)
        n = 1 + 2 * self._m
        phi = np.zeros((n, n))
        gamma = np.zeros(n)
        # Column j of Phi and Gamma: responses to unit state j and to unit input.
        for j in range(n + 1):
            x = np.zeros(n)
            if j < n:
                x[j] = 1.0
            self.set_state(x)
            self.step(1.0 if j == n else 0.0)
            if j < n:
                phi[:, j] = self.get_state()
            else:
                gamma[:] = self.get_state()
        self.set_eps(saved[0])
        self.set_state(saved[1])
        return phi, gamma

    # -- stepping --
    def _checked_step(self, h: float) -> float:
        h = float(h)
        if not (math.isfinite(h) and h > 0.0):
            raise ValueError(f"{self.name}: step h must be a finite positive time in s, "
                             f"got {h!r}")
        return h

    def set_step(self, h: float) -> None:
        """Use step length ``h`` (s) from now on (cheap: a few sines and cosines)."""
        h = self._checked_step(h)
        if h != self.h:
            self.h = h
            self._bh = [b * h for b in self._base]
            eps, self._eps = self._eps, math.nan  # force the recomputation
            self.set_eps(eps)

    def set_eps(self, eps: float) -> None:
        """Switch the internal-model frequencies to ``eps * base_frequency``.

        Raises
        ------
        ValueError
            If ``eps`` is negative or not finite.
        """
        if eps == self._eps:
            return
        if not (eps >= 0.0 and eps < math.inf):
            raise ValueError(f"{self.name}: eps must be a finite scan-rate multiplier >= 0, "
                             f"got {eps!r}")
        h = self.h
        coefs = []
        for bh in self._bh:
            theta = eps * bh
            si = math.sin(theta)
            co = math.cos(theta)
            # 1 - cos theta = sin^2/(1 + cos) has no cancellation for small theta.
            omc = si * si / (1.0 + co) if co > 0.0 else 1.0 - co
            if theta > 0.0:
                hq = h * _theta_minus_sin_over_theta(theta)  # (theta - sin theta)/w
                hz = h * omc / theta  # (1 - cos theta)/w
            else:
                hq = hz = 0.0
            coefs.append((co, si, omc, hq, hz))
        self._coefs = coefs
        self._eps = float(eps)

    @property
    def eps(self) -> float:
        """The scan-rate multiplier the next step uses."""
        return self._eps

    def output(self) -> float:
        """Controller output ``u`` (V) at the current state (no feedthrough)."""
        u = self.gain * self._x0
        cq = self._cq
        cz = self._cz
        q = self._q
        z = self._z
        # Index loop: measured faster than zip() for these 1-3 element lists.
        for i in range(self._m):
            u += cq[i] * q[i] + cz[i] * z[i]
        return u

    def step(self, error: float) -> None:
        """Advance one step with the tracking error ``r - p`` (um) held at ``error``."""
        x0 = self._x0
        q = self._q
        z = self._z
        for i, (co, si, omc, hq, hz) in enumerate(self._coefs):
            qi = q[i]
            zi = z[i]
            q[i] = omc * x0 + co * qi + si * zi + hq * error
            z[i] = si * (x0 - qi) + co * zi + hz * error
        self._x0 = x0 + self.h * error

    def reset(self) -> None:
        """Zero the state (``eps`` and ``h`` are kept)."""
        self._x0 = 0.0
        self._q = [0.0] * self._m
        self._z = [0.0] * self._m

    def get_state(self) -> FloatArray:
        """State ``(x0, q_1, z_1, q_2, z_2, ...)`` as a new array."""
        out = np.empty(1 + 2 * self._m)
        out[0] = self._x0
        out[1::2] = self._q
        out[2::2] = self._z
        return out

    def set_state(self, x: ArrayLike) -> None:
        """Set the state from a vector as returned by :meth:`get_state`."""
        arr = np.asarray(x, dtype=float).reshape(-1)
        if arr.shape != (1 + 2 * self._m,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{self.name}: state must be {1 + 2 * self._m} finite numbers, "
                             f"got {x!r}")
        self._x0 = float(arr[0])
        self._q = arr[1::2].tolist()
        self._z = arr[2::2].tolist()


class IntegralController:
    """The Z controller ``u_z = -gain * integral(e_z)``, discretised exactly (ZOH).

    With ``e_z`` held over a step, ``x <- x + h e_z`` is exact. In the standard
    negative-feedback form ``u_z = -K(s) e_z`` its transfer function is
    ``K(s) = gain/s`` (:meth:`transfer_function`).

    Parameters
    ----------
    gain : float
        Integral gain ``k_i`` (the paper: 7.14e3 V/(nm s)).
    h : float
        Step length in s.
    """

    def __init__(self, gain: float = 7.14e3, h: float = 1e-4) -> None:
        if not (isinstance(gain, int | float) and math.isfinite(gain) and gain > 0.0):
            raise ValueError(f"Z controller: gain must be a finite positive number, "
                             f"got {gain!r}")
        self.gain = float(gain)
        self.h = math.nan
        self._x = 0.0
        self.set_step(h)

    def __repr__(self) -> str:
        return f"IntegralController(gain={self.gain!r}, h={self.h!r})"

    def set_step(self, h: float) -> None:
        """Use step length ``h`` (s) from now on."""
        h = float(h)
        if not (math.isfinite(h) and h > 0.0):
            raise ValueError(f"Z controller: step h must be a finite positive time in s, "
                             f"got {h!r}")
        self.h = h

    def output(self) -> float:
        """``u_z`` (V) at the current state."""
        return -self.gain * self._x

    def step(self, e_z: float) -> None:
        """Advance one step with ``e_z`` (nm) held."""
        self._x += self.h * e_z

    def reset(self) -> None:
        """Zero the integrator."""
        self._x = 0.0

    def get_state(self) -> FloatArray:
        """The integrator state ``integral(e_z)`` (nm s) as a 1-element array."""
        return np.array([self._x])

    def set_state(self, x: ArrayLike) -> None:
        """Set the integrator state."""
        arr = np.asarray(x, dtype=float).reshape(-1)
        if arr.shape != (1,) or not np.isfinite(arr[0]):
            raise ValueError(f"Z controller: state must be one finite number, got {x!r}")
        self._x = float(arr[0])

    def transfer_function(self) -> tuple[FloatArray, FloatArray]:
        """``K(s) = gain/s`` with ``u_z = -K(s) e_z``."""
        return np.array([self.gain]), np.array([1.0, 0.0])

    def state_space(self) -> StateSpace:
        """Realisation of ``K(s)`` (the sign of the loop is not included)."""
        return StateSpace([[0.0]], [[1.0]], [[self.gain]], [[0.0]], "Z controller K_z",
                          "nm", "V")


def xy_controllers(
    pattern: ScanPattern, h: float, gain: float = 667.0, *, eps: float = 1.0
) -> tuple[InternalModelController, InternalModelController]:
    """The X and Y controllers the paper uses for ``pattern``.

    The internal models come from :meth:`ScanPattern.internal_models`: raster
    (sinusoidal and triangular): X one notch at ``omega_l`` (``zeta = 1``), Y the
    double-zero model at ``omega_fr`` (``c = 500``); spiral: each axis notches at
    ``omega_l +/- omega_fs``; cycloid and Lissajous as documented there.

    Parameters
    ----------
    pattern : ScanPattern
    h : float
        Step length in s.
    gain : float
        ``k_d`` of ``D(s) = k_d/s``.
    eps : float
        Initial scan-rate multiplier.

    Returns
    -------
    (InternalModelController, InternalModelController)
        X and Y.
    """
    x_models, y_models = pattern.internal_models()
    return (
        InternalModelController(gain, x_models, h, eps=eps, name=f"{pattern.name} X"),
        InternalModelController(gain, y_models, h, eps=eps, name=f"{pattern.name} Y"),
    )
