"""XY scan reference trajectories in scan progress ``tau`` (paper Section II and IV-B).

This module's one job is the geometry of a scan: ``r(tau)``, what a scan line is,
where a scan ends, and which internal models the XY controllers need to track it.

Notation (paper Section II): scan size ``L`` (um), nominal line period ``T_l``
(in units of ``tau``, i.e. s at ``eps = 1``), number of lines ``N``;
``A_l = L/2``, ``omega_l = 2 pi/T_l``, ``omega_fr = 2 pi/((2N - 1) T_l)``,
``omega_fs = 2 pi/(4 N T_l)``. All frequencies here are in rad per unit ``tau``;
the physical frequency is ``eps`` times that.

Lines. For every pattern a *line* is one period ``T_l`` of the fast motion in
``tau``, and line ``k`` (0-based, counted from the start of the first scan and
continuing across scans) is ``k T_l <= tau < (k + 1) T_l``. Raster: one X period
(a trace and a retrace); spiral and cycloid: one revolution; Lissajous: one X
period. A *scan* is one forward pass over the area, ending at :attr:`tau_end`;
consecutive scans alternate forward and back, each of the same length in ``tau``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, fields
from typing import Any, ClassVar, overload

import numpy as np
from numpy.typing import NDArray

from plant_models.internal_models import InternalModel

__all__ = [
    "PATTERNS",
    "Cycloid",
    "Lissajous",
    "ScanPattern",
    "SinusoidalRaster",
    "Spiral",
    "TriangularRaster",
    "pattern_from_spec",
    "tri",
]

FloatArray = NDArray[np.float64]
# tau values within this many line periods of a line boundary count as on it, so
# that tau = 3 T_l accumulated in floating point (2.9999999999999996 T_l) is line 3.
_LINE_TOL = 1e-9

_HALF_PI = 0.5 * math.pi
_TWO_PI = 2.0 * math.pi
_TWO_OVER_PI = 2.0 / math.pi


@overload
def tri(phase: float) -> float: ...
@overload
def tri(phase: FloatArray) -> FloatArray: ...
def tri(phase: float | FloatArray) -> float | FloatArray:
    """The paper's triangle wave (Section IV-B): period ``2 pi``, range ``[-1, 1]``.

    With ``phi = phase - 2 k pi`` in ``[0, 2 pi)``:
    ``2 phi/pi`` on ``[0, pi/2)``, ``2 - 2 phi/pi`` on ``[pi/2, 3 pi/2)``,
    ``-4 + 2 phi/pi`` on ``[3 pi/2, 2 pi)``. (The paper writes ``tau`` for ``phi``
    in the three branches; the reduced argument is what makes it periodic.)
    Like ``sin``: ``tri(0) = 0``, ``tri(pi/2) = 1``, ``tri(-pi/2) = -1``.
    """
    if isinstance(phase, float | int):
        phi = phase % _TWO_PI
        if phi < _HALF_PI:
            return _TWO_OVER_PI * phi
        if phi < 1.5 * math.pi:
            return 2.0 - _TWO_OVER_PI * phi
        return -4.0 + _TWO_OVER_PI * phi
    phi = np.mod(np.asarray(phase, dtype=float), _TWO_PI)
    return np.where(phi < _HALF_PI, _TWO_OVER_PI * phi,
                    np.where(phi < 1.5 * math.pi, 2.0 - _TWO_OVER_PI * phi,
                             -4.0 + _TWO_OVER_PI * phi))


def _positive(value: float, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a positive number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{what} must be a finite positive number, got {value!r}")
    return v


@dataclass(frozen=True)
class ScanPattern(ABC):
    """A scan reference ``r(tau) = (r_x, r_y)`` in um, centred on ``(0, 0)``.

    Parameters
    ----------
    size : float
        Scan size ``L`` (um): side of the square scan area.
    line_period : float
        Nominal line period ``T_l`` (units of ``tau``).
    n_lines : int
        Number of scan lines ``N`` (>= 2).
    """

    size: float = 4.0
    line_period: float = 0.01
    n_lines: int = 100

    name: ClassVar[str] = "pattern"

    def __post_init__(self) -> None:
        object.__setattr__(self, "size", _positive(self.size, f"{self.name}: size"))
        object.__setattr__(self, "line_period",
                           _positive(self.line_period, f"{self.name}: line_period"))
        n = self.n_lines
        if isinstance(n, float) and n.is_integer():
            n = int(n)
        if not isinstance(n, int) or isinstance(n, bool) or n < 2:
            raise ValueError(f"{self.name}: n_lines must be an integer >= 2, got {self.n_lines!r}")
        object.__setattr__(self, "n_lines", n)

    # -- the paper's constants --
    @property
    def amplitude(self) -> float:
        """``A_l = L/2`` (um)."""
        return 0.5 * self.size

    @property
    def omega_l(self) -> float:
        """``omega_l = 2 pi/T_l``."""
        return _TWO_PI / self.line_period

    @property
    def omega_fr(self) -> float:
        """``omega_fr = 2 pi/((2N - 1) T_l)`` (raster frame frequency)."""
        return _TWO_PI / ((2 * self.n_lines - 1) * self.line_period)

    @property
    def omega_fs(self) -> float:
        """``omega_fs = 2 pi/(4 N T_l)`` (spiral radius frequency)."""
        return _TWO_PI / (4 * self.n_lines * self.line_period)

    # -- geometry --
    @overload
    def reference(self, tau: float) -> tuple[float, float]: ...
    @overload
    def reference(self, tau: FloatArray) -> tuple[FloatArray, FloatArray]: ...
    def reference(self, tau: float | FloatArray) -> tuple[Any, Any]:
        """Reference ``(r_x, r_y)`` in um at scan progress ``tau`` (float or array)."""
        if isinstance(tau, float | int):
            return self._reference_scalar(float(tau))
        return self._reference_array(np.asarray(tau, dtype=float))

    @abstractmethod
    def _reference_scalar(self, tau: float) -> tuple[float, float]: ...

    @abstractmethod
    def _reference_array(self, tau: FloatArray) -> tuple[FloatArray, FloatArray]: ...

    @property
    @abstractmethod
    def tau_end(self) -> float:
        """``tau`` at which one forward scan ends."""

    @abstractmethod
    def internal_models(self) -> tuple[tuple[InternalModel, ...], tuple[InternalModel, ...]]:
        """Internal models ``(X, Y)`` the XY controllers need (frequencies at ``eps = 1``)."""

    # -- lines and scans --
    def tau_end_of(self, scans: int) -> float:
        """``tau`` at the end of ``scans`` consecutive scans (forward, back, forward, ...)."""
        if int(scans) != scans or scans < 0:
            raise ValueError(f"{self.name}: scans must be an integer >= 0, got {scans!r}")
        return int(scans) * self.tau_end

    def line_index(self, tau: float) -> int:
        """0-based index of the line containing ``tau`` (continues across scans)."""
        if not tau >= 0.0:
            raise ValueError(f"{self.name}: tau must be >= 0, got {tau!r}")
        return math.floor(tau / self.line_period + _LINE_TOL)

    def lines_total(self, scans: int = 1) -> int:
        """Number of lines (the last one possibly partial) in ``scans`` scans.

        Raster, triangular raster and cycloid: a scan is ``N - 1/2`` line periods, so
        one scan has ``N`` lines and ``K`` scans have ``ceil(K (N - 1/2))``; spiral
        and Lissajous: ``K N``.
        """
        return math.ceil(self.tau_end_of(scans) / self.line_period - _LINE_TOL)

    def scan_done(self, tau: float, scans: int = 1) -> bool:
        """True once ``tau`` has reached the end of ``scans`` scans."""
        return tau >= self.tau_end_of(scans)

    def parameters(self) -> dict[str, float | int]:
        """The constructor parameters as a dict (for SSP/FMU parameter lists)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class SinusoidalRaster(ScanPattern):
    """Sinusoidal raster, Example 1: ``r_x = A_l sin(omega_l tau - pi/2)``,
    ``r_y = A_l sin(omega_fr tau - pi/2)``.

    Starts at ``(-A_l, -A_l)``; a scan ends when Y reaches ``+A_l`` at
    ``tau_end = (2N - 1) T_l / 2`` (0.995 for N = 100, ``T_l`` = 0.01): ``N``
    traces and ``N - 1`` retraces of X. The next scan retraces the path backward
    exactly (``r(2 tau_end - tau) = r(tau)``). A line is one X period ``T_l``.

    Internal models (Section IV-A): X a notch at ``omega_l`` (``zeta = 1``),
    Y the double-zero model at ``omega_fr`` (``c = 500``).
    """

    name: ClassVar[str] = "raster"

    def _reference_scalar(self, tau: float) -> tuple[float, float]:
        a = self.amplitude
        return (a * math.sin(self.omega_l * tau - _HALF_PI),
                a * math.sin(self.omega_fr * tau - _HALF_PI))

    def _reference_array(self, tau: FloatArray) -> tuple[FloatArray, FloatArray]:
        a = self.amplitude
        return (a * np.sin(self.omega_l * tau - _HALF_PI),
                a * np.sin(self.omega_fr * tau - _HALF_PI))

    @property
    def tau_end(self) -> float:
        return (2 * self.n_lines - 1) * self.line_period / 2.0

    def internal_models(self) -> tuple[tuple[InternalModel, ...], tuple[InternalModel, ...]]:
        return ((InternalModel("notch", self.omega_l, zeta=1.0),),
                (InternalModel("double_zero", self.omega_fr, c=500.0),))


@dataclass(frozen=True)
class TriangularRaster(SinusoidalRaster):
    """Conventional (triangular) raster, Section IV-B: :func:`tri` in place of ``sin``.

    ``r_x = A_l tri(omega_l tau - pi/2)``, ``r_y = A_l tri(omega_fr tau - pi/2)``;
    same ``tau_end``, lines and XY controllers as :class:`SinusoidalRaster` (the
    paper keeps them; tracking is then not asymptotic at the turning points).
    """

    name: ClassVar[str] = "triangular_raster"

    def _reference_scalar(self, tau: float) -> tuple[float, float]:
        a = self.amplitude
        return (a * tri(self.omega_l * tau - _HALF_PI), a * tri(self.omega_fr * tau - _HALF_PI))

    def _reference_array(self, tau: FloatArray) -> tuple[FloatArray, FloatArray]:
        a = self.amplitude
        return (a * tri(self.omega_l * tau - _HALF_PI), a * tri(self.omega_fr * tau - _HALF_PI))


@dataclass(frozen=True)
class Spiral(ScanPattern):
    """Sinusoidally modulated spiral, Example 2:
    ``r_x = A_l sin(omega_fs tau) cos(omega_l tau)``,
    ``r_y = A_l sin(omega_fs tau) sin(omega_l tau)``.

    Starts at the centre; the radius ``A_l sin(omega_fs tau)`` reaches ``A_l`` at
    ``tau_end = N T_l`` (1 for N = 100), then the next scan spirals back in
    (mirrored in Y). A line is one revolution ``T_l``; one scan has ``N`` lines.

    Internal models (Section IV-C): per axis, notches at ``omega_l + omega_fs``
    and ``omega_l - omega_fs`` (``zeta = 1``), the frequencies of
    :meth:`reference_sum_of_sinusoids`.
    """

    name: ClassVar[str] = "spiral"

    def _reference_scalar(self, tau: float) -> tuple[float, float]:
        r = self.amplitude * math.sin(self.omega_fs * tau)
        ang = self.omega_l * tau
        return r * math.cos(ang), r * math.sin(ang)

    def _reference_array(self, tau: FloatArray) -> tuple[FloatArray, FloatArray]:
        r = self.amplitude * np.sin(self.omega_fs * tau)
        ang = self.omega_l * tau
        return r * np.cos(ang), r * np.sin(ang)

    def reference_sum_of_sinusoids(self, tau: float | FloatArray) -> tuple[Any, Any]:
        """The same reference as a sum of sinusoids at ``omega_l +/- omega_fs``.

        ``r_x = A_l/2 (sin((omega_l + omega_fs) tau) - sin((omega_l - omega_fs) tau))``,
        ``r_y = A_l/2 (cos((omega_l - omega_fs) tau) - cos((omega_l + omega_fs) tau))``.
        """
        t = np.asarray(tau, dtype=float)
        hi = (self.omega_l + self.omega_fs) * t
        lo = (self.omega_l - self.omega_fs) * t
        half = 0.5 * self.amplitude
        rx = half * (np.sin(hi) - np.sin(lo))
        ry = half * (np.cos(lo) - np.cos(hi))
        if np.ndim(tau) == 0:
            return float(rx), float(ry)
        return rx, ry

    def radius(self, tau: float | FloatArray) -> Any:
        """Spiral radius ``A_l |sin(omega_fs tau)|`` (um)."""
        return self.amplitude * np.abs(np.sin(self.omega_fs * np.asarray(tau, dtype=float)))

    @property
    def tau_end(self) -> float:
        return self.n_lines * self.line_period

    def internal_models(self) -> tuple[tuple[InternalModel, ...], tuple[InternalModel, ...]]:
        models = (InternalModel("notch", self.omega_l + self.omega_fs, zeta=1.0),
                  InternalModel("notch", self.omega_l - self.omega_fs, zeta=1.0))
        return models, models


@dataclass(frozen=True)
class Cycloid(ScanPattern):
    """Cycloid scan (Yong et al. 2010), in the paper's sum-of-sinusoids form.

    A circle of radius ``A_l`` whose centre moves along Y like the raster's Y:
    ``r_x = -A_l cos(omega_l tau)``,
    ``r_y = A_l sin(omega_l tau) + A_l sin(omega_fr tau - pi/2)``.
    Starts at ``(-A_l, -A_l)``; a scan ends when the centre reaches ``+A_l``
    at ``tau_end = (2N - 1) T_l / 2``. A line is one revolution ``T_l``. Every
    point of the ``L x L`` square lies on some revolution, but the path overshoots
    the square along Y by up to ``A_l`` (to ``|r_y| <= 2 A_l``), as cycloid scans do.

    Internal models (our choice, following the paper's rules): X a notch at
    ``omega_l``; Y a notch at ``omega_l`` and, for the slow centre motion, the
    raster's double-zero model at ``omega_fr`` (``c = 500``). The XY loop is then
    stable only up to ``eps`` of about 0.14 (see :mod:`plant_models.stability`).
    """

    name: ClassVar[str] = "cycloid"

    def _reference_scalar(self, tau: float) -> tuple[float, float]:
        a = self.amplitude
        ang = self.omega_l * tau
        return -a * math.cos(ang), a * math.sin(ang) + a * math.sin(self.omega_fr * tau - _HALF_PI)

    def _reference_array(self, tau: FloatArray) -> tuple[FloatArray, FloatArray]:
        a = self.amplitude
        ang = self.omega_l * tau
        return -a * np.cos(ang), a * np.sin(ang) + a * np.sin(self.omega_fr * tau - _HALF_PI)

    @property
    def tau_end(self) -> float:
        return (2 * self.n_lines - 1) * self.line_period / 2.0

    def internal_models(self) -> tuple[tuple[InternalModel, ...], tuple[InternalModel, ...]]:
        return ((InternalModel("notch", self.omega_l, zeta=1.0),),
                (InternalModel("notch", self.omega_l, zeta=1.0),
                 InternalModel("double_zero", self.omega_fr, c=500.0)))


@dataclass(frozen=True)
class Lissajous(ScanPattern):
    """Lissajous scan (Bazaei et al. 2012) with frequency ratio ``2N : 2N - 1``.

    ``r_x = A_l sin(omega_l tau - pi/2)``, ``r_y = A_l sin(omega_ly tau - pi/2)``
    with ``omega_ly = omega_l (2N - 1)/(2N)``. With both phases ``-pi/2`` the
    figure is the degenerate (open) Lissajous curve: from ``(-A_l, -A_l)`` it
    covers the square in ``tau_end = N T_l`` (``N`` X periods, ``2N`` passes
    across X, ending at ``(-A_l, +A_l)``), and the next scan retraces it
    backward exactly. A line is one X period ``T_l``.

    Internal models (our choice): one notch per axis, at ``omega_l`` and at
    ``omega_ly`` (both fast, so no double-zero model is needed; ``zeta = 1``).
    """

    name: ClassVar[str] = "lissajous"

    @property
    def omega_ly(self) -> float:
        """Y frequency ``omega_l (2N - 1)/(2N)``."""
        return self.omega_l * (2 * self.n_lines - 1) / (2 * self.n_lines)

    def _reference_scalar(self, tau: float) -> tuple[float, float]:
        a = self.amplitude
        return (a * math.sin(self.omega_l * tau - _HALF_PI),
                a * math.sin(self.omega_ly * tau - _HALF_PI))

    def _reference_array(self, tau: FloatArray) -> tuple[FloatArray, FloatArray]:
        a = self.amplitude
        return (a * np.sin(self.omega_l * tau - _HALF_PI),
                a * np.sin(self.omega_ly * tau - _HALF_PI))

    @property
    def tau_end(self) -> float:
        return self.n_lines * self.line_period

    def internal_models(self) -> tuple[tuple[InternalModel, ...], tuple[InternalModel, ...]]:
        return ((InternalModel("notch", self.omega_l, zeta=1.0),),
                (InternalModel("notch", self.omega_ly, zeta=1.0),))


PATTERNS: dict[str, type[ScanPattern]] = {
    "raster": SinusoidalRaster,
    "sinusoidal_raster": SinusoidalRaster,
    "triangular_raster": TriangularRaster,
    "spiral": Spiral,
    "cycloid": Cycloid,
    "lissajous": Lissajous,
}


def pattern_from_spec(name: str, **params: Any) -> ScanPattern:
    """Build a pattern from its name and parameters (numbers may be given as strings).

    Parameters
    ----------
    name : str
        One of :data:`PATTERNS` (``"raster"``, ``"triangular_raster"``,
        ``"spiral"``, ``"cycloid"``, ``"lissajous"``).
    **params
        ``size``, ``line_period``, ``n_lines``.

    Raises
    ------
    ValueError
        Unknown name or parameter, or a value that is not a number.
    """
    try:
        cls = PATTERNS[name]
    except KeyError:
        raise ValueError(f"unknown scan pattern {name!r}; expected one of "
                         f"{sorted(PATTERNS)}") from None
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(params) - known)
    if unknown:
        raise ValueError(f"unknown parameter(s) {unknown} for scan pattern {name!r}; "
                         f"expected some of {sorted(known)}")
    values: dict[str, Any] = {}
    for key, value in params.items():
        if isinstance(value, str):
            try:
                value = float(value)  # n_lines: an integral float becomes an int
            except ValueError:
                raise ValueError(f"scan pattern {name!r}: {key} must be a number, "
                                 f"got {value!r}") from None
        values[key] = value
    return cls(**values)
