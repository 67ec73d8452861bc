"""Signals against ``tau`` for the page, in bounded memory: thinned traces and a lateness histogram.

This module's one job is to keep what the page plots of a whole run small however long
the run. :class:`TraceDecimator` keeps one point per ``tau`` interval (the first sample
in it, or the interval's maximum for a column that must not hide its peaks, such as
lateness) and, if a run outlives its point budget, halves the points and doubles the
interval. :class:`LatenessHistogram` folds lateness into logarithmic bins for its
percentiles.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["LatenessHistogram", "TraceDecimator"]


class TraceDecimator:
    """At most ``max_points`` points per column, spread evenly in ``tau``.

    Parameters
    ----------
    spacing : float
        ``tau`` interval per point at the start (s); a run that knows its end uses
        ``tau_end / max_points`` and never halves.
    names : sequence of str
        Columns sampled at the first row of each interval.
    maxima : sequence of str, optional
        Columns reduced to their maximum over each interval.
    max_points : int, optional
    """

    def __init__(self, spacing: float, names: Sequence[str], maxima: Sequence[str] = (),
                 max_points: int = 4000) -> None:
        if not (math.isfinite(spacing) and spacing > 0):
            raise ValueError(f"trace spacing must be a positive tau interval, not {spacing}")
        self.spacing = float(spacing)
        self.names = tuple(names)
        self.maxima = tuple(maxima)
        self.max_points = int(max_points)
        self._tau: list[np.ndarray] = []
        self._cols: dict[str, list[np.ndarray]] = {n: [] for n in (*self.names, *self.maxima)}
        self._last_bin = -1
        self._count = 0

    def add(self, tau: np.ndarray, columns: Mapping[str, np.ndarray]) -> None:
        """Take consecutive rows (``tau`` non-decreasing, NaN rows ignored)."""
        keep = np.isfinite(tau)
        if not keep.all():
            tau = tau[keep]
            columns = {k: v[keep] for k, v in columns.items()}
        if len(tau) == 0:
            return
        bins = np.floor(tau / self.spacing).astype(np.int64)
        # Rows still in the interval of the latest point only raise its maxima.
        open_rows = int(np.searchsorted(bins, self._last_bin, side="right"))
        if open_rows and self._count:
            for name in self.maxima:
                last = self._cols[name][-1]
                last[-1] = max(last[-1], float(np.max(columns[name][:open_rows])))
        if open_rows == len(tau):
            return
        bins = bins[open_rows:]
        starts = np.flatnonzero(np.diff(bins, prepend=self._last_bin)) + open_rows
        self._tau.append(tau[starts])
        for name in self.names:
            self._cols[name].append(np.asarray(columns[name])[starts])
        for name in self.maxima:
            self._cols[name].append(np.maximum.reduceat(np.asarray(columns[name]), starts))
        self._last_bin = int(bins[-1])
        self._count += len(starts)
        if self._count > self.max_points:
            self._halve()

    def _halve(self) -> None:
        tau = np.concatenate(self._tau)
        cols = {k: np.concatenate(v) for k, v in self._cols.items()}
        while len(tau) > self.max_points:
            for name in self.maxima:
                values = cols[name]
                pairs = np.maximum(values[:-1:2], values[1::2])
                cols[name] = np.append(pairs, values[-1]) if len(values) % 2 else pairs
            tau = tau[::2]
            for name in self.names:
                cols[name] = cols[name][::2]
            self.spacing *= 2.0
        self._tau = [tau]
        self._cols = {k: [v] for k, v in cols.items()}
        self._count = len(tau)
        self._last_bin = math.floor(tau[-1] / self.spacing)

    def arrays(self) -> dict[str, np.ndarray]:
        """``{"tau": ..., name: ...}``, one value per point."""
        out = {"tau": np.concatenate(self._tau) if self._tau else np.empty(0)}
        for name, parts in self._cols.items():
            out[name] = np.concatenate(parts) if parts else np.empty(0)
        return out


class LatenessHistogram:
    """Lateness in 20 logarithmic bins per decade from 0.1 us to 10 s (12 % wide).

    Percentiles are bin upper edges (at most 12 % high); the maximum is exact.
    """

    _EDGES = np.logspace(-7, 1, 161)

    def __init__(self) -> None:
        self._counts = np.zeros(len(self._EDGES) + 1, dtype=np.int64)
        self.count = 0
        self.maximum = math.nan

    def add(self, values: np.ndarray) -> None:
        """Fold in lateness values in s (NaN ignored)."""
        values = values[np.isfinite(values)]
        if len(values) == 0:
            return
        self._counts += np.bincount(np.searchsorted(self._EDGES, values),
                                    minlength=len(self._counts))
        self.count += len(values)
        top = float(values.max())
        self.maximum = top if math.isnan(self.maximum) else max(self.maximum, top)

    def percentile(self, q: float) -> float:
        """The ``q``-th percentile (0-100), in s; NaN before the first value."""
        if self.count == 0:
            return math.nan
        rank = max(1, math.ceil(q / 100.0 * self.count))
        index = int(np.searchsorted(np.cumsum(self._counts), rank))
        if index >= len(self._EDGES):
            return self.maximum
        return min(float(self._EDGES[index]), self.maximum)
