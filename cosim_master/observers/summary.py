"""Write ``summary.json``: how the run ended, how long the scan took, and streaming statistics.

Contents
--------
- ``scenario``, ``ok``, ``reason``, ``error`` (the master's error dict on failure, else null),
  ``outputs_lost`` (observers that failed and were detached, see
  :class:`~cosim_master.observers.base.GuardedObservers`; a run with any is not ok),
  ``warnings`` (per component that returned fmi2Warning: how often and the first; the run
  went on),
  ``steps``, ``rows`` (recorded), ``t_end``, ``tau_end`` (reached), ``wall_time_s``.
- ``scan_complete``: tau reached ``info.tau_end`` in a recorded row, or the master said
  ``"scan complete"``.
- ``scan_duration_s``: physical time from the start of the run to the moment tau reached
  ``info.tau_end`` (linear interpolation between the two recorded rows around the
  crossing), or to ``t_end`` if it was not reached. The run starts at ``t_start``, the time
  of the first recorded row (the master records the initial state at ``t0``).
- ``real_time_factor``: ``scan_duration_s / wall_time_s`` (> 1: faster than real time).
- ``statistics``: count, mean, std (population, ``ddof = 0``), min, max of ``L_e`` and ``eps``
  over three windows in tau, all closed and ending at ``info.tau_end`` (the overshoot of a
  last step past it is left out):

  ``scan``
      ``0 <= tau <= tau_end``, the whole run.
  ``second_half``
      ``tau_end / 2 <= tau``.
  ``steady_state``
      ``T_l + 2 pi / omega <= tau``: after the first line (the moving metric ``L_e`` covers a
      whole line only from then) and one dither period, which is when the paper switches the
      optimiser on. ``omega`` (dither frequency, rad per unit tau) comes from the
      ``steady_state_tau`` argument if given, else from ``info.extra["omega"]`` or a single
      ``info.extra["<component>.omega"]``; without it (fixed rate, Ren) the window starts
      at ``2 T_l``, when the moving metric no longer looks back into the first line (the
      tip's travel from the centre to the scan's start).

  Non-finite values are left out of the statistics and counted in ``nonfinite``; a window
  with no value has null statistics.
- ``scans``: per scan ``k`` (from 1; ``k`` covers ``(k-1) S <= tau < k S``, ``S = tau_end /
  scans``): ``t_start``, ``t_end``, ``scan_duration_s``, ``complete`` and the statistics;
  one entry per scan the run reached, and the next one (not started) if it ended before
  all of them. Nothing is kept per scan before a scan is reached, so memory follows the
  scans run, not the scans asked for.

When ``info.tau_end`` is unknown (NaN: a scenario run to its stop time), ``scan`` is every
row, ``second_half`` is empty (null statistics), ``steady_state`` has no upper bound, and
``scans`` has one entry for the whole run.
- ``windows`` (the bounds actually used), ``run`` (the RunInfo fields) and ``extra``.

Statistics are merged block by block (Chan et al.'s parallel form of Welford's algorithm),
so no row is stored; the file is replaced atomically, so a reader never sees half of it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cosim_master.jsonable import jsonable

from .base import Observer, RunInfo, RunStatus, write_atomically

__all__ = ["RunningStats", "SummaryObserver"]

FILE_NAME = "summary.json"

# Relative tolerance on "tau reached the end": the master's own comparison may round.
_TAU_TOLERANCE = 1e-9


class RunningStats:
    """Count, mean, variance, min and max of a stream of values, merged block by block.

    Attributes
    ----------
    count : int
        Finite values seen.
    nonfinite : int
        NaN or infinite values seen (and left out).
    """

    def __init__(self) -> None:
        self.count = 0
        self.nonfinite = 0
        self._mean = 0.0
        self._m2 = 0.0
        self._min = math.inf
        self._max = -math.inf

    def add(self, values: np.ndarray) -> None:
        """Merge a block of values.

        Parameters
        ----------
        values : numpy.ndarray
            1-D values; non-finite ones are counted and skipped.
        """
        finite = np.isfinite(values)
        n_finite = int(np.count_nonzero(finite))
        if n_finite < len(values):
            self.nonfinite += len(values) - n_finite
            values = values[finite]
        if n_finite == 0:
            return
        mean = float(values.mean())
        m2 = float(np.square(values - mean).sum())
        total = self.count + n_finite
        delta = mean - self._mean
        self._mean += delta * n_finite / total
        self._m2 += m2 + delta * delta * self.count * n_finite / total
        self.count = total
        self._min = min(self._min, float(values.min()))
        self._max = max(self._max, float(values.max()))

    def as_dict(self) -> dict[str, Any]:
        """Statistics as plain numbers; ``None`` where no finite value was seen."""
        if self.count == 0:
            return {"count": 0, "nonfinite": self.nonfinite,
                    "mean": None, "std": None, "min": None, "max": None}
        return {
            "count": self.count,
            "nonfinite": self.nonfinite,
            "mean": self._mean,
            "std": math.sqrt(self._m2 / self.count),
            "min": self._min,
            "max": self._max,
        }


class SummaryObserver(Observer):
    """Aggregate a run online and write ``summary.json`` when it finishes.

    Parameters
    ----------
    path : str or Path, optional
        Output file; by default ``info.output_dir / "summary.json"``.
    columns : sequence of str, optional
        Columns to summarise (those the run does not record are skipped).
    steady_state_tau : float, optional
        Start of the steady-state window in tau; by default ``T_l + 2 pi / omega`` (see the
        module docstring).

    Attributes
    ----------
    summary : dict or None
        What was written, after :meth:`finished`.
    path : Path or None
        The file written.
    """

    def __init__(
        self,
        path: str | Path | None = None,
        columns: Sequence[str] = ("L_e", "eps"),
        steady_state_tau: float | None = None,
    ) -> None:
        self._requested_path = None if path is None else Path(path)
        self._requested_columns = tuple(columns)
        self._steady_state_tau = steady_state_tau
        self._info: RunInfo | None = None
        self.summary: dict[str, Any] | None = None
        self.path: Path | None = None

    def simulation_initialized(self, info: RunInfo) -> None:
        """Fix the windows and reset the accumulators."""
        self._info = info
        self._columns = [c for c in self._requested_columns if c in info.names]
        self._indices = [info.names.index(c) for c in self._columns]
        start, basis = self._steady_state_start(info)
        end = info.tau_end
        # (name, tau_from, tau_to, definition), all closed; NaN bounds match no row.
        if info.tau_end_known:
            self._windows = [
                ("scan", 0.0, end, "0 <= tau <= tau_end"),
                ("second_half", end / 2.0, end, "tau_end / 2 <= tau <= tau_end"),
                ("steady_state", start, end, basis + ", tau <= tau_end"),
            ]
            self._n_scans = info.scans
        else:
            self._windows = [
                ("scan", -math.inf, math.inf, "every row (tau_end unknown)"),
                ("second_half", math.nan, math.nan, "none (tau_end unknown)"),
                ("steady_state", start, math.inf, basis),
            ]
            self._n_scans = 1
        self._stats = {
            c: {w[0]: RunningStats() for w in self._windows} for c in self._columns
        }
        # Per scan reached, made when its first row arrives.
        self._scan_stats: dict[int, dict[str, RunningStats]] = {}
        self._crossings: list[float] = []
        self._previous: tuple[float, float] | None = None
        self._rows = 0
        self._t_start: float | None = None
        self.summary = None

    def block_complete(self, block: np.ndarray) -> None:
        """Fold the block into the statistics and look for scan-end crossings."""
        info = self._info
        if info is None or len(block) == 0:
            return
        if self._rows == 0:
            self._t_start = float(block[0, 0])
        self._rows += len(block)
        time, tau = block[:, 0], block[:, 1]
        if info.tau_end_known:
            self._find_crossings(time, tau)
        for name, low, high, _ in self._windows:
            self._add(block, _select(tau, low, high, True),
                      [self._stats[c][name] for c in self._columns])
        for k in self._scans_in(tau):
            low, high, closed = self._scan_window(k)
            rows = _select(tau, low, high, closed)
            if rows is None:
                continue
            if k not in self._scan_stats:
                self._scan_stats[k] = {c: RunningStats() for c in self._columns}
            stats = self._scan_stats[k]
            self._add(block, rows, [stats[c] for c in self._columns])

    def _scan_window(self, k: int) -> tuple[float, float, bool]:
        """Scan k is [k S, (k + 1) S); the last one is closed at tau_end."""
        info = self._info
        assert info is not None
        if not info.tau_end_known:
            return -math.inf, math.inf, True
        width = info.tau_per_scan
        return k * width, (k + 1) * width, k == self._n_scans - 1

    def _scans_in(self, tau: np.ndarray) -> range:
        """The scans a block's tau values can fall in (tau does not fall: a few)."""
        info = self._info
        assert info is not None
        if not info.tau_end_known:
            return range(1)
        finite = tau[np.isfinite(tau)]
        if finite.size == 0:
            return range(0)
        width = info.tau_per_scan
        # One more on each side: tau / width rounds, the windows themselves decide.
        first = max(int(np.floor(float(finite.min()) / width)) - 1, 0)
        last = min(int(np.floor(float(finite.max()) / width)) + 1, self._n_scans - 1)
        return range(first, last + 1) if first <= last else range(0)

    def _add(self, block: np.ndarray, rows: np.ndarray | slice | None,
             stats: list[RunningStats]) -> None:
        """Merge the selected rows of every summarised column into `stats`."""
        if rows is None:
            return
        for index, column_stats in zip(self._indices, stats, strict=True):
            column_stats.add(block[rows, index])

    def finished(self, status: RunStatus) -> None:
        """Write ``summary.json`` (also after a failure)."""
        info = self._info
        if info is None:
            return
        complete = len(self._crossings) == info.scans or status.reason == "scan complete"
        t_start = self._t_start if self._t_start is not None else 0.0
        end = self._crossings[-1] if len(self._crossings) == info.scans else status.t_end
        duration = end - t_start
        summary: dict[str, Any] = {
            "scenario": info.scenario,
            "ok": status.ok,
            "reason": status.reason,
            "error": status.error,
            "outputs_lost": list(status.outputs_lost),
            "warnings": list(status.warnings),
            "scan_complete": complete,
            "scan_duration_s": duration,
            "steps": status.steps,
            "rows": self._rows,
            "t_start": self._t_start,
            "t_end": status.t_end,
            "tau_end": status.tau_end,
            "wall_time_s": status.wall_time_s,
            "real_time_factor": duration / status.wall_time_s if status.wall_time_s > 0 else None,
            "windows": {
                name: {"tau_from": low, "tau_to": high, "definition": text}
                for name, low, high, text in self._windows
            },
            "statistics": {
                c: {w: s.as_dict() for w, s in per_window.items()}
                for c, per_window in self._stats.items()
            },
            "scans": self._per_scan(status),
            "run": {
                "names": list(info.names),
                "units": list(info.units),
                "step_size": info.step_size,
                "record_every": info.record_every,
                "tau_end": info.tau_end,
                "line_period": info.line_period,
                "n_lines": info.n_lines,
                "scans": info.scans,
                "scan_size": info.scan_size,
                "pattern": info.pattern,
                "e_z_star": info.e_z_star,
                "output_dir": str(info.output_dir),
            },
            "extra": info.extra,
        }
        self.summary = jsonable(summary)
        self.path = self._requested_path or Path(info.output_dir) / FILE_NAME
        # allow_nan=False: jsonable turned NaN into null, keep the file strict JSON.
        write_atomically(self.path, json.dumps(self.summary, indent=2, allow_nan=False)
                         + "\n")

    def _find_crossings(self, time: np.ndarray, tau: np.ndarray) -> None:
        """Record the time at which tau passes each scan end, interpolating between rows."""
        info = self._info
        assert info is not None
        tolerance = _TAU_TOLERANCE * info.tau_per_scan * self._n_scans
        while len(self._crossings) < self._n_scans:
            target = info.tau_per_scan * (len(self._crossings) + 1)
            hits = np.flatnonzero(tau >= target - tolerance)
            if hits.size == 0:
                break
            i = int(hits[0])
            t1, tau1 = float(time[i]), float(tau[i])
            if i > 0:
                t0, tau0 = float(time[i - 1]), float(tau[i - 1])
            else:
                t0, tau0 = self._previous or (t1, tau1)
            if tau1 > tau0:
                t_cross = t0 + (target - tau0) * (t1 - t0) / (tau1 - tau0)
                t_cross = min(max(t_cross, t0), t1)  # the tolerance may push it past t1
            else:
                t_cross = t1
            self._crossings.append(t_cross)
        self._previous = (float(time[-1]), float(tau[-1]))

    def _per_scan(self, status: RunStatus) -> list[dict[str, Any]]:
        scans = []
        reached = max([*self._scan_stats, len(self._crossings) - 1], default=-1)
        for k in range(min(reached + 2, self._n_scans)):
            low, high, _ = self._scan_window(k)
            # Scan k starts when scan k - 1 ends; the first one with the first row.
            started = self._rows > 0 if k == 0 else len(self._crossings) >= k
            t_start = None if not started else (
                self._t_start if k == 0 else self._crossings[k - 1])
            # The master may know better (scan_done, or an unrecorded last row).
            complete = k < len(self._crossings) or (
                started and status.reason == "scan complete")
            if k < len(self._crossings):
                t_stop: float | None = self._crossings[k]
            else:
                t_stop = status.t_end if started else None
            scans.append({
                "scan": k + 1,
                "tau_from": low,
                "tau_to": high,
                "complete": complete,
                "t_start": t_start,
                "t_end": t_stop,
                "scan_duration_s": None if t_stop is None or t_start is None
                else t_stop - t_start,
                "statistics": {c: st.as_dict() for c, st in self._scan_stats.get(
                    k, {c: RunningStats() for c in self._columns}).items()},
            })
        return scans

    def _steady_state_start(self, info: RunInfo) -> tuple[float, str]:
        if self._steady_state_tau is not None:
            return self._steady_state_tau, "tau >= steady_state_tau (given)"
        candidates = {
            key: value for key, value in info.extra.items()
            if (key == "omega" or str(key).endswith(".omega"))
            and isinstance(value, int | float | np.number) and value > 0
        }
        if len(candidates) == 1:
            ((key, omega),) = candidates.items()
            start = info.line_period + 2.0 * math.pi / float(omega)
            return start, f"tau >= T_l + 2 pi / omega (omega = {omega} from extra[{key!r}])"
        return 2.0 * info.line_period, "tau >= 2 T_l (no unique dither omega in extra)"


def _select(tau: np.ndarray, low: float, high: float,
            closed: bool) -> np.ndarray | slice | None:
    """Rows with ``low <= tau <= high`` (``< high`` if not `closed`): all, a mask, or None."""
    if low == -math.inf and high == math.inf:
        return slice(None)  # every row, NaN tau included
    mask = (tau >= low) & ((tau <= high) if closed else (tau < high))
    if not mask.any():
        return None
    return slice(None) if mask.all() else mask
