"""What the page shows, kept up to date from the run's rows: the live view's model.

This module's one job is to turn the stream of recorded rows (and the counters sampled
with them) into one self-contained *frame* for the page: progress and time left, the
images of the forward and backward scan being formed, the last line's profile, ``eps``,
``eps_hat``, ``L_e`` and ``e_z*`` against ``tau``, and in HIL the timing and the DAQ
state. It runs in the live view's process, never in the run's, and knows nothing of HTTP.

Every frame carries the whole state (a page that missed frames loses nothing); arrays go
as base64 float32 (little-endian), NaN for pixels not reached yet.
"""

from __future__ import annotations

import base64
import math
import time
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cosim_master.observers.base import RunInfo, scan_index

from .grid import LiveGrid
from .profile import LineProfile
from .traces import LatenessHistogram, TraceDecimator

__all__ = ["LiveState", "encode_array", "run_info_from_json", "run_info_to_json"]

_TRACE_POINTS = 4000
_TRACED = ("eps", "eps_hat", "L_e")
_RATE_WINDOW_S = 1.0


def encode_array(values: np.ndarray) -> str:
    """Base64 of ``values`` as little-endian float32 (row-major)."""
    return base64.b64encode(np.ascontiguousarray(values, dtype="<f4").tobytes()).decode()


def run_info_to_json(info: RunInfo) -> dict[str, Any]:
    """The fields of ``info`` the page needs (not ``extra``: every parameter of the run)."""
    return {"scenario": info.scenario, "output_dir": str(info.output_dir),
            "names": list(info.names), "units": list(info.units),
            "step_size": info.step_size, "record_every": info.record_every,
            "tau_end": _finite(info.tau_end), "line_period": _finite(info.line_period),
            "n_lines": info.n_lines, "scans": info.scans,
            "scan_size": _finite(info.scan_size), "pattern": info.pattern,
            "e_z_star": info.e_z_star}


def run_info_from_json(data: Mapping[str, Any]) -> RunInfo:
    """The :class:`RunInfo` of :func:`run_info_to_json` (``extra`` empty)."""
    def num(key: str) -> float:
        return math.nan if data[key] is None else float(data[key])

    return RunInfo(scenario=data["scenario"], output_dir=Path(data["output_dir"]),
                   names=tuple(data["names"]), units=tuple(data["units"]),
                   step_size=float(data["step_size"]), record_every=int(data["record_every"]),
                   tau_end=num("tau_end"), line_period=num("line_period"),
                   n_lines=int(data["n_lines"]), scans=int(data["scans"]),
                   scan_size=num("scan_size"), pattern=str(data["pattern"]),
                   e_z_star=data["e_z_star"])


class LiveState:
    """The live view's model of one run.

    Parameters
    ----------
    start : Mapping
        The run's start message: ``info`` (:func:`run_info_to_json`), ``probes`` (names
        of the values sampled with each block), ``hil`` (None, or the static description
        of the real-time run: ``target_rate_hz``, ``deadline_s``, ``lateness_column``,
        ``daq``), ``wall0`` (``time.monotonic()`` at the start).
    """

    def __init__(self, start: Mapping[str, Any]) -> None:
        self.info = info = run_info_from_json(start["info"])
        self.probe_names = tuple(start["probes"])
        self.hil = start.get("hil")
        self.wall0 = float(start["wall0"])
        self.rows = 0
        self.dropped = 0
        self.last_row: np.ndarray | None = None
        self.probes = np.full(len(self.probe_names), math.nan)
        self.end: dict[str, Any] | None = None
        self.closed: dict[str, Any] | None = None
        self.stop_requested = False
        self.grid = LiveGrid()
        self.grid.simulation_initialized(info)
        self.profile: LineProfile | None = None
        if self.grid.unavailable is None and math.isfinite(info.line_period):
            names = info.names
            self.profile = LineProfile(
                info.pattern, info.line_period,
                (1, names.index("p_x"), names.index("p_z"), names.index("e_z")),
                self.grid.factors)
        traced = [n for n in _TRACED if n in info.names]
        self._lateness = self.hil.get("lateness_column") if self.hil else None
        if self._lateness not in info.names:
            self._lateness = None
        spacing = (info.tau_end / _TRACE_POINTS if info.tau_end_known else
                   info.line_period / 50 if math.isfinite(info.line_period) else 1e-4)
        self.traces = TraceDecimator(spacing, traced,
                                     maxima=(self._lateness,) if self._lateness else (),
                                     max_points=_TRACE_POINTS)
        self._columns = {n: info.names.index(n) for n in (*traced, self._lateness) if n}
        self.lateness = LatenessHistogram()
        self._rate: deque[tuple[float, float]] = deque()
        self.version = 0  # bumped by every change a frame shows

    def ingest(self, rows: np.ndarray, probes: np.ndarray, dropped: int = 0) -> None:
        """Take the rows read since the last call and the latest sampled values."""
        self.probes = np.array(probes[:len(self.probe_names)])
        if len(rows) or dropped != self.dropped:
            self.version += 1
        self.dropped = dropped
        if "paced_steps" in self.probe_names:
            wall = self.probes[self.probe_names.index("wall")]
            steps = self.probes[self.probe_names.index("paced_steps")]
            if not self._rate or self._rate[-1][0] != wall:
                self._rate.append((wall, steps))
            while len(self._rate) > 2 and wall - self._rate[1][0] >= _RATE_WINDOW_S:
                self._rate.popleft()
        if len(rows) == 0:
            return
        self.rows += len(rows)
        self.last_row = rows[-1].copy()
        self.grid.block_complete(rows)
        if self.profile is not None:
            self.profile.add(rows)
        self.traces.add(rows[:, 1], {n: rows[:, i] for n, i in self._columns.items()})
        if self._lateness:
            self.lateness.add(rows[:, self._columns[self._lateness]])

    def finish(self, message: Mapping[str, Any]) -> None:
        """The run ended (``status``; ``hil``: the DAQ's final state)."""
        self.end = dict(message)
        self.version += 1

    def close(self, message: Mapping[str, Any]) -> None:
        """The results are written (``results``: their folder); the view is closing."""
        self.closed = dict(message)
        self.version += 1

    # -- the frame -----------------------------------------------------------------------------
    def frame(self, now: float | None = None) -> dict[str, Any]:
        """Everything the page shows, as plain JSON values."""
        now = time.monotonic() if now is None else now
        state = "closed" if self.closed else "ended" if self.end else "running"
        return {"state": state, "scenario": self.info.scenario, "pattern": self.info.pattern,
                "stop_requested": self.stop_requested, "rows": self.rows,
                "dropped_rows": self.dropped, "progress": self._progress(now),
                "images": self._images(), "profile": self._profile(),
                "traces": self._traces(), "hil": self._hil(),
                "end": self.end, "closed": self.closed}

    def _progress(self, now: float) -> dict[str, Any]:
        info = self.info
        t = tau = math.nan
        if self.last_row is not None:
            t, tau = float(self.last_row[0]), float(self.last_row[1])
        elapsed = now - self.wall0
        if self.end is not None:
            elapsed = float(self.end.get("wall_time_s") or elapsed)
        fraction = tau / info.tau_end if info.tau_end_known else math.nan
        left = elapsed * (1.0 - fraction) / fraction if 0 < fraction < 1 else \
            0.0 if fraction >= 1 else math.nan
        if self.end is not None:
            left = 0.0
        lines = info.tau_end / info.line_period
        scan = int(scan_index(np.array([tau]), info)[0]) if math.isfinite(tau) else 0
        return {"t": _finite(t), "tau": _finite(tau), "fraction": _finite(fraction),
                "line": _finite(math.floor(tau / info.line_period))
                if math.isfinite(tau / info.line_period) else None,
                "lines": _finite(lines), "scan": scan + 1, "scans": info.scans,
                "elapsed_s": _finite(elapsed), "left_s": _finite(left),
                "tau_end": _finite(info.tau_end)}

    def _images(self) -> dict[str, Any]:
        grid, info = self.grid, self.info
        if grid.unavailable is not None:
            return {"unavailable": grid.unavailable}
        tau = float(self.last_row[1]) if self.last_row is not None else 0.0
        current = int(scan_index(np.array([tau]), info)[0]) if math.isfinite(tau) else 0
        forward = current - current % 2  # scans alternate forward and backward
        shown = [s for s in (forward, forward + 1) if s < info.scans]
        images = []
        side = 0
        for scan in shown:
            topography, deflection, filled = grid.pixel_means(scan)
            side = len(topography)
            images.append({"scan": scan + 1,
                           "direction": "forward" if scan % 2 == 0 else "backward",
                           "topography": encode_array(topography),
                           "deflection": encode_array(deflection),
                           "filled": filled, "limits": _limits(topography, deflection)})
        half = info.scan_size / 2
        return {"unavailable": None, "pixels": side, "resolution": grid.resolution,
                "extent": [-half, half], "current_scan": current + 1, "scans": images}

    def _profile(self) -> dict[str, Any] | None:
        latest = self.profile.latest() if self.profile is not None else None
        if latest is None:
            return None
        return {**latest, "x": encode_array(latest["x"]),
                "height": encode_array(latest["height"]),
                "deflection": encode_array(latest["deflection"])}

    def _traces(self) -> dict[str, Any]:
        arrays = self.traces.arrays()
        out = {name: encode_array(values) for name, values in arrays.items()
               if name != self._lateness}
        if self._lateness:
            out["lateness_max"] = encode_array(arrays[self._lateness])
        return {"series": out, "points": len(arrays["tau"]), "e_z_star": self.info.e_z_star,
                "tau_end": _finite(self.info.tau_end)}

    def _hil(self) -> dict[str, Any] | None:
        if not self.hil:
            return None
        probe = dict(zip(self.probe_names, self.probes.tolist(), strict=True))
        rate = math.nan
        if len(self._rate) >= 2:
            (w0, s0), (w1, s1) = self._rate[0], self._rate[-1]
            rate = (s1 - s0) / (w1 - w0) if w1 > w0 else math.nan
        lat = self.lateness
        final = (self.end or {}).get("hil") or {}
        return {"target_rate_hz": self.hil.get("target_rate_hz"), "rate_hz": _finite(rate),
                "deadline_s": self.hil.get("deadline_s"),
                "policy": self.hil.get("policy"),
                "paced_steps": _int(probe.get("paced_steps")),
                "late_steps": _int(probe.get("late_steps")),
                "skipped_periods": _int(probe.get("skipped_periods")),
                "deadline_misses": _int(final.get("deadline_misses",
                                                  probe.get("deadline_misses"))),
                "consecutive_misses": _int(probe.get("consecutive_misses")),
                "lateness_s": {"p50": _finite(lat.percentile(50)),
                               "p99": _finite(lat.percentile(99)),
                               "max": _finite(lat.maximum), "count": lat.count},
                "daq": self.hil.get("daq"),
                "daq_state": "running" if self.end is None else "ended",
                "safe_state": final.get("safe_state")}


def _limits(topography: np.ndarray, deflection: np.ndarray
            ) -> dict[str, list[float] | None]:
    """Colour limits: the topography's range, the deflection symmetric about zero."""
    finite = np.isfinite(topography)
    if not finite.any():
        return {"topography": None, "deflection": None}
    bound = float(np.nanmax(np.abs(deflection))) or 1.0
    return {"topography": [float(np.nanmin(topography)), float(np.nanmax(topography))],
            "deflection": [-bound, bound]}


def _finite(value: Any) -> float | None:
    """JSON has no NaN or infinity: None."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _int(value: Any) -> int | None:
    return None if value is None or not math.isfinite(value) else int(value)
