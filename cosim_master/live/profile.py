"""The last line's profile: topography and deflection along the latest complete scan line.

This module's one job is the line profile. A line is one nominal line period ``T_l`` of
scan progress (line ``n`` is ``n T_l <= tau < (n + 1) T_l``, as the progress report counts):
on a raster, trace and retrace along x; on a spiral, one revolution. The profile is
plotted against ``x`` (um) on a raster, split into trace (the first half of the line) and
retrace; against the angle along the line (degrees) on a spiral; against the fraction of
the line otherwise. A line's samples are kept thinned to at most ``max_points``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["LineProfile"]

_RASTERS = ("raster", "sinusoidal_raster", "triangular_raster")


class LineProfile:
    """Follow the lines of a run; :meth:`latest` is the last complete one.

    Parameters
    ----------
    pattern : str
        Scan pattern (``info.pattern``).
    line_period : float
        ``T_l`` in tau (s).
    columns : tuple of int
        Positions of ``tau``, ``p_x``, ``p_z``, ``e_z`` in a row.
    factors : tuple of float
        To um (``p_x``), nm (``p_z``), nm (``e_z``).
    max_points : int, optional
    """

    def __init__(self, pattern: str, line_period: float, columns: tuple[int, int, int, int],
                 factors: tuple[float, float, float], max_points: int = 2000) -> None:
        self.pattern = pattern
        self.line_period = float(line_period)
        self._columns = list(columns)
        self._factors = np.array([1.0, *factors])
        self.max_points = int(max_points)
        self._line = -1
        self._parts: list[np.ndarray] = []
        self._kept = 0
        self._stride = 1
        self._latest: tuple[int, np.ndarray] | None = None

    def add(self, rows: np.ndarray) -> None:
        """Take consecutive recorded rows."""
        data = rows[:, self._columns] * self._factors  # tau, x (um), p_z (nm), e_z (nm)
        data = data[np.isfinite(data).all(axis=1)]
        if len(data) == 0:
            return
        lines = np.floor(data[:, 0] / self.line_period).astype(np.int64)
        last = int(lines[-1])
        if last != self._line:
            # Line `last - 1` ends here (it may have started in an earlier batch).
            done = data[lines == last - 1]
            if self._line == last - 1:
                self._keep(done)
                done = self._collected()
            if len(done):
                self._latest = (last - 1, done)
            self._line, self._parts, self._kept, self._stride = last, [], 0, 1
            data = data[lines == last]
        self._keep(data)

    def _keep(self, data: np.ndarray) -> None:
        self._parts.append(data[::self._stride])
        self._kept += len(self._parts[-1])
        if self._kept > self.max_points:
            kept = self._collected()[::2]
            self._parts, self._kept = [kept], len(kept)
            self._stride *= 2

    def _collected(self) -> np.ndarray:
        return np.concatenate(self._parts) if self._parts else np.empty((0, 4))

    def latest(self) -> dict[str, object] | None:
        """The last complete line: ``{"line", "x", "height", "deflection", "x_label",
        "split"}`` (``split``: the first retrace point on a raster, else None), or None."""
        if self._latest is None:
            return None
        line, data = self._latest
        if len(data) > self.max_points:
            data = data[::math.ceil(len(data) / self.max_points)]
        phase = data[:, 0] / self.line_period - line  # 0 .. 1 along the line
        split = None
        if self.pattern in _RASTERS:
            x, label = data[:, 1], "x (µm)"
            split = int(np.searchsorted(phase, 0.5))
        elif self.pattern == "spiral":
            x, label = 360.0 * phase, "angle along the line (°)"
        else:
            x, label = phase, "position along the line (fraction of T_l)"
        return {"line": line, "x": x, "height": -data[:, 2], "deflection": data[:, 3],
                "x_label": label, "split": split}
