"""The identified X, Y and Z piezo-tube actuator models of the paper (eqs. tf1-tf3).

This module's one job is to turn the published transfer functions into
:class:`~plant_models.lti.StateSpace` models, and to refuse or repair any
actuator model that is unstable, saying so.

The paper prints three-significant-digit coefficients (eqs. tf1-tf3) and keeps
four-digit ones in a LaTeX comment next to them; both sets are here. Input is the
high-voltage amplifier command (V), output the capacitive sensor: X and Y in um,
Z in nm.

The printed ``G_zo`` is unstable: its denominator has a right-half-plane pole
pair near ``11.2e3 +/- 27.7e3j`` rad/s with both coefficient sets, so a Z loop
built on it diverges. :func:`z_actuator` detects this, warns with
:class:`UnstableModelWarning`, and applies a selectable fix (see there).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from plant_models.lti import StateSpace, _validate_polynomial, tf_to_ss

__all__ = [
    "COEFFICIENT_SETS",
    "GXO_DEN_FOUR_DIGIT",
    "GXO_DEN_PUBLISHED",
    "GXO_NUM_FOUR_DIGIT",
    "GXO_NUM_PUBLISHED",
    "GYO_DEN_FOUR_DIGIT",
    "GYO_DEN_PUBLISHED",
    "GYO_NUM_FOUR_DIGIT",
    "GYO_NUM_PUBLISHED",
    "GZO_DEN_FOUR_DIGIT",
    "GZO_DEN_PUBLISHED",
    "GZO_NUM_FOUR_DIGIT",
    "GZO_NUM_PUBLISHED",
    "GZO_S2_CORRECTION",
    "Coefficients",
    "Fix",
    "UnstableModelError",
    "UnstableModelWarning",
    "actuator_from_tf",
    "check_stable",
    "reflect_unstable_poles",
    "x_actuator",
    "y_actuator",
    "z_actuator",
]

Coefficients = Literal["published", "four_digit"]
Fix = Literal["reflect", "coefficient", "none"]

# eq. tf1-tf3 as printed (three significant digits), descending powers of s.
GXO_NUM_PUBLISHED = (245.0, -2.73e6, 2.9e10)
GXO_DEN_PUBLISHED = (1.0, 1796.0, 3.39e7, 5.64e10)
GYO_NUM_PUBLISHED = (241.0, -3.18e6, 4.26e10, -9.41e13, 1.13e18)
GYO_DEN_PUBLISHED = (1.0, 2328.0, 6.79e7, 1.45e11, 1.14e15, 2.21e18)
GZO_NUM_PUBLISHED = (64.6, -2.77e5, 5.27e11, -3.41e16, 1.5e21)
GZO_DEN_PUBLISHED = (1.0, 4.52e4, 3.64e9, 1.14e11, 3e18, 3.16e22)

# The four-digit versions from the LaTeX comment beside eqs. tf1-tf3.
GXO_NUM_FOUR_DIGIT = (244.5, -2.725e6, 2.898e10)
GXO_DEN_FOUR_DIGIT = (1.0, 1796.0, 3.394e7, 5.643e10)
GYO_NUM_FOUR_DIGIT = (240.8, -3.177e6, 4.264e10, -9.409e13, 1.125e18)
GYO_DEN_FOUR_DIGIT = (1.0, 2328.0, 6.794e7, 1.452e11, 1.137e15, 2.211e18)
GZO_NUM_FOUR_DIGIT = (64.56, -2.768e5, 5.274e11, -3.414e16, 1.5e21)
GZO_DEN_FOUR_DIGIT = (1.0, 4.516e4, 3.637e9, 1.144e11, 3.002e18, 3.164e22)

# fix="coefficient": the s^2 coefficient of G_zo's denominator read as 1.144e14
# (1.14e14 for the three-digit set) instead of 1.144e11, i.e. multiplied by 1e3.
GZO_S2_CORRECTION = 1e3
_GZO_S2_INDEX = 3  # position of s^2 in the 6 coefficients s^5 ... s^0

COEFFICIENT_SETS: dict[str, dict[str, tuple[tuple[float, ...], tuple[float, ...]]]] = {
    "published": {
        "x": (GXO_NUM_PUBLISHED, GXO_DEN_PUBLISHED),
        "y": (GYO_NUM_PUBLISHED, GYO_DEN_PUBLISHED),
        "z": (GZO_NUM_PUBLISHED, GZO_DEN_PUBLISHED),
    },
    "four_digit": {
        "x": (GXO_NUM_FOUR_DIGIT, GXO_DEN_FOUR_DIGIT),
        "y": (GYO_NUM_FOUR_DIGIT, GYO_DEN_FOUR_DIGIT),
        "z": (GZO_NUM_FOUR_DIGIT, GZO_DEN_FOUR_DIGIT),
    },
}

_FIXES = ("reflect", "coefficient", "none")


class UnstableModelError(ValueError):
    """A model that must be stable (an actuator, a plant) has poles in the closed RHP."""


class UnstableModelWarning(UserWarning):
    """An actuator model as given is unstable and has been repaired (or allowed)."""


def _format_poles(poles: ArrayLike) -> str:
    return ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" for p in np.atleast_1d(poles))


def _unstable(poles: NDArray[np.complex128]) -> NDArray[np.complex128]:
    return poles[poles.real >= 0.0]


def check_stable(model: StateSpace, what: str) -> None:
    """Raise :class:`UnstableModelError` unless ``model`` is asymptotically stable.

    Parameters
    ----------
    model : StateSpace
    what : str
        How to name the model in the message (e.g. ``"Z actuator G_zo"``).
    """
    bad = _unstable(model.poles())
    if bad.size:
        raise UnstableModelError(
            f"{what} ({model.name}) is unstable: poles {_format_poles(bad)} rad/s "
            "are not in the open left half plane"
        )


def reflect_unstable_poles(
    num: Sequence[float], den: Sequence[float]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Mirror the right-half-plane poles of ``num/den`` into the left half plane.

    Each unstable pole ``p`` becomes ``-conj(p)``. This multiplies the transfer
    function by the all-pass factor ``prod (s - p)/(s + conj(p))``, so
    ``|G(jw)|`` is unchanged at every frequency. A complex pair keeps the constant
    coefficient of ``den`` (``|p|^2`` is preserved); each real pole flips its sign,
    so after an odd number of real ones the numerator is negated to keep ``G(0)``
    (the phase at high frequency then moves by 180 degrees instead).

    Returns
    -------
    num, den : ndarray
        The numerator (negated after an odd number of real reflections) and the new
        denominator (same leading coefficient), leading zeros stripped.

    Raises
    ------
    UnstableModelError
        A pole on the imaginary axis: mirroring leaves it where it is.
    """
    n = _validate_polynomial(num, "numerator")
    d = _validate_polynomial(den, "denominator")
    roots = np.roots(d)
    # np.roots leaves rounding noise on the real part of an undamped pole.
    on_axis = roots[np.abs(roots.real) <= 1e-9 * np.maximum(np.abs(roots), 1.0)]
    if on_axis.size:
        raise UnstableModelError(
            f"poles {_format_poles(on_axis)} rad/s lie on the imaginary axis; mirroring "
            "cannot move them (an integrator or an undamped mode is not a stable actuator "
            "model): correct the model's coefficients"
        )
    unstable = roots.real > 0.0
    mirrored = np.where(unstable, -roots.conj(), roots)
    new = d[0] * np.real(np.poly(mirrored))
    n_real = int(np.count_nonzero(unstable & (roots.imag == 0.0)))
    if n_real % 2:
        n = -n
    # The product of the roots' moduli is preserved, so the constant coefficient
    # is too up to its sign; restoring it exactly keeps the DC gain bit-for-bit.
    new[-1] = np.copysign(abs(d[-1]), new[-1])
    return n, new


def actuator_from_tf(
    num: Sequence[float],
    den: Sequence[float],
    *,
    name: str,
    input_unit: str = "V",
    output_unit: str,
    fix: Fix = "reflect",
    allow_unstable: bool = False,
    _stacklevel: int = 2,
) -> StateSpace:
    """Build an actuator model from a transfer function, refusing or repairing instability.

    An actuator is an open-loop physical system: it must be stable. If the model
    is not, a :class:`UnstableModelWarning` names it and its unstable poles, and

    - ``fix="reflect"`` mirrors the unstable poles into the left half plane
      (:func:`reflect_unstable_poles`; ``|G(jw)|`` and the DC gain unchanged;
      refused for poles on the imaginary axis, which it cannot move);
    - ``fix="coefficient"`` multiplies the ``s^2`` coefficient of a 5th-order
      denominator by 1e3 (the G_zo misprint reading, see :func:`z_actuator`) and
      raises :class:`UnstableModelError` if that does not stabilise it;
    - ``fix="none"`` raises :class:`UnstableModelError`, unless
      ``allow_unstable=True``, which returns the unstable model (with the warning).

    Parameters
    ----------
    num, den : sequence of float
        Descending powers of ``s``.
    name, input_unit, output_unit : str
        For the model and the messages.
    fix : {"reflect", "coefficient", "none"}
    allow_unstable : bool
        Only with ``fix="none"``.
    _stacklevel : int
        Internal: where the warning points (the caller of the public factory).

    Returns
    -------
    StateSpace
    """
    if fix not in _FIXES:
        raise ValueError(f"{name}: fix must be one of {_FIXES}, got {fix!r}")
    num = _validate_polynomial(num, f"{name}: numerator")
    den = _validate_polynomial(den, f"{name}: denominator")
    model = tf_to_ss(num, den, name=name, input_unit=input_unit, output_unit=output_unit)
    bad = _unstable(model.poles())
    if not bad.size:
        return model
    what = (f"{name} is unstable (poles {_format_poles(bad)} rad/s not in the open left "
            "half plane)")
    if fix == "none":
        if not allow_unstable:
            raise UnstableModelError(
                f"{what}; choose fix='reflect' or fix='coefficient', or pass "
                "allow_unstable=True to simulate it as it is"
            )
        warnings.warn(f"{what}; used unchanged (allow_unstable=True)",
                      UnstableModelWarning, stacklevel=_stacklevel)
        return model
    if fix == "reflect":
        try:
            new_num, new_den = reflect_unstable_poles(num, den)
        except UnstableModelError as exc:
            raise UnstableModelError(f"{what}; fix='reflect' does not apply: {exc}") from None
        how = "unstable poles mirrored into the left half plane (|G(jw)| and DC gain kept)"
    else:
        new_den = np.array(den, dtype=float)
        if new_den.size != 6:
            raise UnstableModelError(
                f"{what}; fix='coefficient' reads the s^2 coefficient of the 5th-order "
                f"G_zo denominator x1e3 and does not apply to a degree-{new_den.size - 1} "
                "denominator; use fix='reflect'"
            )
        new_den[_GZO_S2_INDEX] *= GZO_S2_CORRECTION
        new_num = np.asarray(num, dtype=float)
        how = (f"s^2 coefficient of the denominator read as {new_den[_GZO_S2_INDEX]:.4g} "
               f"instead of {den[_GZO_S2_INDEX]:.4g}")
    fixed = tf_to_ss(new_num, new_den, name=name, input_unit=input_unit,
                     output_unit=output_unit)
    still = _unstable(fixed.poles())
    if still.size:
        raise UnstableModelError(
            f"{what}; fix={fix!r} ({how}) leaves poles {_format_poles(still)} rad/s "
            "unstable" + ("; use fix='reflect'" if fix == "coefficient" else "")
        )
    warnings.warn(f"{what}; fix={fix!r} applied: {how}", UnstableModelWarning,
                  stacklevel=_stacklevel)
    return fixed


def _coefficients(axis: str, coefficients: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    try:
        return COEFFICIENT_SETS[coefficients][axis]
    except KeyError:
        raise ValueError(
            f"coefficients must be one of {tuple(COEFFICIENT_SETS)}, got {coefficients!r}"
        ) from None


def x_actuator(
    coefficients: Coefficients = "published", *, fix: Fix = "reflect",
    allow_unstable: bool = False,
) -> StateSpace:
    """X actuator ``G_xo`` (eq. tf1), V -> um; DC gain 0.514 (stable as printed).

    Parameters
    ----------
    coefficients : {"published", "four_digit"}
        The printed three-digit coefficients or the four-digit ones of the comment.
    fix, allow_unstable
        As in :func:`actuator_from_tf` (inactive: the model is stable).
    """
    num, den = _coefficients("x", coefficients)
    return actuator_from_tf(num, den, name="G_xo", output_unit="um", fix=fix,
                            allow_unstable=allow_unstable, _stacklevel=3)


def y_actuator(
    coefficients: Coefficients = "published", *, fix: Fix = "reflect",
    allow_unstable: bool = False,
) -> StateSpace:
    """Y actuator ``G_yo`` (eq. tf2), V -> um; DC gain 0.511 (stable as printed).

    Parameters are as in :func:`x_actuator`.
    """
    num, den = _coefficients("y", coefficients)
    return actuator_from_tf(num, den, name="G_yo", output_unit="um", fix=fix,
                            allow_unstable=allow_unstable, _stacklevel=3)


def z_actuator(
    fix: Fix = "reflect", coefficients: Coefficients = "published", *,
    allow_unstable: bool = False,
) -> StateSpace:
    """Z actuator ``G_zo`` (eq. tf3), V -> nm; DC gain 0.0475.

    As printed (either coefficient set) the denominator has a right-half-plane
    pole pair near ``11.2e3 +/- 27.7e3j`` rad/s; this always warns with
    :class:`UnstableModelWarning` and then:

    ``fix="reflect"`` (default)
        Mirror the unstable pair to ``-11.2e3 +/- 27.7e3j``. Why this default:
        it is the minimal change that makes the model physical. The identified
        model was fitted to a *magnitude and phase* FRF, and a piezo tube with
        sensor is a stable system, so the RHP pair is a fitting or printing
        artefact; reflecting keeps ``|G(jw)|`` exactly at every frequency and
        the DC gain exactly, and it needs no guess about which digit is wrong.
        The phase changes by an all-pass factor whose lag is below 3 degrees
        at 1e3 rad/s, far above where the Z loop (crossover ~340 rad/s) matters.
    ``fix="coefficient"``
        Read the ``s^2`` coefficient ``1.144e11`` as ``1.144e14`` (``1.14e14``
        for the three-digit set): a plausible misprint of one exponent. The
        result is stable (checked on construction; poles near
        ``-0.8e3 +/- 47.4e3j``, ``-13.9e3 +/- 26.3e3j``, ``-15.9e3``) with the
        same DC gain and ``|G(jw)|`` within 0.4 % below 1e3 rad/s, but it rests on
        a guess and adds a lightly damped 7.5 kHz mode.
    ``fix="none"``
        Raise :class:`UnstableModelError`, unless ``allow_unstable=True``.

    Parameters
    ----------
    fix : {"reflect", "coefficient", "none"}
    coefficients : {"published", "four_digit"}
    allow_unstable : bool
    """
    num, den = _coefficients("z", coefficients)
    return actuator_from_tf(num, den, name="G_zo", output_unit="nm", fix=fix,
                            allow_unstable=allow_unstable, _stacklevel=3)
