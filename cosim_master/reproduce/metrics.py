"""The numbers the claims are judged by, as small functions of arrays.

This module's one job is measuring: each function takes plain arrays (``tau``,
``eps_hat``, per-line error maxima, durations) and returns a number, with no knowledge
of files, figures or the paper's text. The figure modules decide what to feed them;
the tests check them on inputs whose answer is known.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "PowerLaw",
    "fit_power_law",
    "mean_in",
    "rank_correlation",
    "relative_spread",
    "rms",
    "settled_after",
    "settling_tau",
    "total_variation_rate",
]


def rms(values: ArrayLike) -> float:
    """Root mean square of the finite values (NaN if there are none)."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def mean_in(x: ArrayLike, values: ArrayLike, low: float, high: float) -> float:
    """Mean of ``values`` where ``low <= x <= high`` (NaN if no sample is there)."""
    x, v = np.asarray(x, float), np.asarray(values, float)
    mask = (x >= low) & (x <= high) & np.isfinite(v)
    return float(v[mask].mean()) if mask.any() else float("nan")


def relative_spread(trajectories: Sequence[tuple[ArrayLike, ArrayLike]],
                    grid: ArrayLike) -> NDArray[np.float64]:
    """``(max - min) / mean`` across trajectories, at every point of ``grid``.

    Parameters
    ----------
    trajectories : sequence of (x, y)
        Each sampled on its own increasing ``x`` (e.g. ``tau``, ``eps_hat``).
    grid : array_like
        Where to compare them (linear interpolation).

    Returns
    -------
    numpy.ndarray
        0 where the trajectories coincide.
    """
    g = np.asarray(grid, float)
    stack = np.vstack([np.interp(g, np.asarray(x, float), np.asarray(y, float))
                       for x, y in trajectories])
    return (stack.max(axis=0) - stack.min(axis=0)) / stack.mean(axis=0)


def settling_tau(x: ArrayLike, error: ArrayLike, band: float) -> float:
    """First ``x`` after which ``|error|`` stays within ``band`` (NaN if it never does).

    The first sample returned if the error is always in the band.
    """
    x, e = np.asarray(x, float), np.abs(np.asarray(error, float))
    outside = np.flatnonzero(~(e <= band))
    if outside.size == 0:
        return float(x[0])
    last = int(outside[-1])
    return float(x[last + 1]) if last + 1 < len(x) else float("nan")


def settled_after(x: ArrayLike, values: ArrayLike, period: float, target: float, band: float,
                  hold: ArrayLike | None = None) -> float:
    """Whole periods after which every period's mean of ``values`` stays near ``target``.

    The samples are cut into periods ``[k P, (k + 1) P)`` of ``x`` (the last, partial one
    dropped); period ``k`` is good when ``|mean / target - 1| <= band`` and no sample of it
    has ``hold`` set. Returns the first ``K`` such that every period from ``K`` on is good
    (0 if all are), NaN if the last whole period is not.

    Parameters
    ----------
    x : array_like
        Increasing abscissa (``tau``).
    values : array_like
        The signal (``L_e``), sampled on ``x``.
    period : float
        ``P`` (> 0).
    target : float
        Non-zero.
    band : float
        Relative tolerance.
    hold : array_like of bool, optional
        A flag that spoils its period (``limit_active``).
    """
    x, v = np.asarray(x, float), np.asarray(values, float)
    flags = np.zeros(len(x), bool) if hold is None else np.asarray(hold, bool)
    index = np.floor((x - x[0]) / period).astype(int)
    whole = int(index[-1])  # periods 0 .. whole-1 are whole
    good = []
    for k in range(whole):
        rows = index == k
        good.append(bool(rows.any()) and abs(v[rows].mean() / target - 1.0) <= band
                    and not flags[rows].any())
    if not good or not good[-1]:
        return float("nan")
    bad = [k for k, ok in enumerate(good) if not ok]
    return float(bad[-1] + 1 if bad else 0)


def total_variation_rate(x: ArrayLike, values: ArrayLike) -> float:
    """``sum |diff(values)| / (x[-1] - x[0])``: how much a signal moves per unit of ``x``.

    A sinusoid ``a sin(w x)`` gives ``2 a w / pi``.
    """
    x, v = np.asarray(x, float), np.asarray(values, float)
    if len(x) < 2 or x[-1] <= x[0]:
        return float("nan")
    return float(np.abs(np.diff(v)).sum() / (x[-1] - x[0]))


def rank_correlation(x: ArrayLike, y: ArrayLike) -> float:
    """Spearman's rank correlation of ``x`` and ``y`` (-1: ``y`` falls as ``x`` grows)."""
    from scipy.stats import spearmanr

    x, y = np.asarray(x, float), np.asarray(y, float)
    keep = np.isfinite(x) & np.isfinite(y)
    if keep.sum() < 3:
        return float("nan")
    return float(spearmanr(x[keep], y[keep]).statistic)


class PowerLaw:
    """``y = c x^b``, fitted by least squares in log-log coordinates.

    Attributes
    ----------
    c, b : float
    """

    def __init__(self, c: float, b: float) -> None:
        self.c = c
        self.b = b

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        return self.c * np.asarray(x, float) ** self.b

    def __repr__(self) -> str:
        return f"PowerLaw(c={self.c:.6g}, b={self.b:.4g})"


def fit_power_law(x: ArrayLike, y: ArrayLike) -> PowerLaw:
    """Fit ``y = c x^b`` to positive, finite pairs.

    Raises
    ------
    ValueError
        Fewer than two usable pairs.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    keep = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    if keep.sum() < 2:
        raise ValueError("a power-law fit needs at least two positive (x, y) pairs")
    b, log_c = np.polyfit(np.log(x[keep]), np.log(y[keep]), 1)
    return PowerLaw(float(np.exp(log_c)), float(b))
