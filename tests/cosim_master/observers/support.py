"""Synthetic runs for the observer tests: scan paths over known surfaces and a mock master.

The helpers stand in for the master: :func:`feed` hands rows over in blocks through one
reused buffer, overwritten with garbage after every call, as the contract allows. The
tests at the bottom check the helpers themselves.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from cosim_master.observers import Observer, RunInfo, RunStatus

__all__ = [
    "NAMES",
    "UNITS",
    "feed",
    "make_info",
    "raster_rows",
    "spiral_rows",
    "status_for",
]

NAMES = ("time", "tau", "eps", "eps_hat", "e_z", "L_e", "p_x", "p_y", "p_z")
UNITS = ("s", "s", "1", "1", "nm", "nm", "um", "um", "nm")

Surface = Callable[[np.ndarray, np.ndarray], np.ndarray]


def make_info(output_dir: Path, **overrides) -> RunInfo:
    """A RunInfo for a small sinusoidal raster (N = 50, L = 4 um, T_l = 0.01)."""
    n_lines = overrides.pop("n_lines", 50)
    line_period = overrides.pop("line_period", 0.01)
    scans = overrides.pop("scans", 1)
    fields = {
        "scenario": "synthetic",
        "output_dir": Path(output_dir),
        "names": NAMES,
        "units": UNITS,
        "step_size": 1e-3,
        "record_every": 1,
        "tau_end": scans * (2 * n_lines - 1) * line_period / 2,
        "line_period": line_period,
        "n_lines": n_lines,
        "scans": scans,
        "scan_size": 4.0,
        "pattern": "sinusoidal_raster",
        "e_z_star": 4.0,
        "extra": {},
    }
    fields.update(overrides)
    return RunInfo(**fields)


def _rows(tau: np.ndarray, eps: float, x: np.ndarray, y: np.ndarray,
          surface: Surface, deflection: Surface) -> np.ndarray:
    """Rows of NAMES for an ideally tracked path: p = r(tau), p_z = -f_s(p)."""
    rows = np.empty((len(tau), len(NAMES)))
    rows[:, 0] = tau / eps
    rows[:, 1] = tau
    dither = 1e-3 * np.sin(210.0 * tau)
    rows[:, 2] = eps + dither
    rows[:, 3] = eps + 1e-4 * tau
    rows[:, 4] = deflection(x, y)
    rows[:, 5] = 4.0 + np.cos(3.0 * tau) + 0.1 * np.sin(1e3 * tau)
    rows[:, 6] = x
    rows[:, 7] = y
    rows[:, 8] = -surface(x, y)
    return rows


def raster_rows(info: RunInfo, surface: Surface, deflection: Surface | None = None,
                eps: float = 0.02, d_tau: float = 2e-5) -> np.ndarray:
    """A sinusoidal raster (forward, back, ... for info.scans) sampled every `d_tau`."""
    deflection = deflection or (lambda x, y: 0.0 * x)
    a_l = info.scan_size / 2
    omega_l = 2 * np.pi / info.line_period
    omega_fr = 2 * np.pi / ((2 * info.n_lines - 1) * info.line_period)
    # Up to the first row at or past the end, as a master stopping on tau would record.
    tau = np.arange(0.0, info.tau_end + d_tau, d_tau)
    x = a_l * np.sin(omega_l * tau - np.pi / 2)
    y = a_l * np.sin(omega_fr * tau - np.pi / 2)
    return _rows(tau, eps, x, y, surface, deflection)


def spiral_rows(info: RunInfo, surface: Surface, deflection: Surface | None = None,
                eps: float = 0.02, d_tau: float = 2e-5) -> np.ndarray:
    """An outward spiral over info.tau_end (N T_l for one scan)."""
    deflection = deflection or (lambda x, y: 0.0 * x)
    a_l = info.scan_size / 2
    omega_l = 2 * np.pi / info.line_period
    omega_fs = 2 * np.pi / (4 * info.n_lines * info.line_period)
    tau = np.arange(0.0, info.tau_end + 0.5 * d_tau, d_tau)
    radius = a_l * np.sin(omega_fs * tau)
    x = radius * np.cos(omega_l * tau)
    y = radius * np.sin(omega_l * tau)
    return _rows(tau, eps, x, y, surface, deflection)


def feed(observers: Observer | Iterable[Observer], info: RunInfo, rows: np.ndarray,
         block_size: int = 4096, status: RunStatus | None = None) -> RunStatus:
    """Drive observers like the master: initialise, blocks via one reused buffer, finish."""
    observers = [observers] if isinstance(observers, Observer) else list(observers)
    status = status or status_for(rows)
    buffer = np.empty((block_size, rows.shape[1]))
    for observer in observers:
        observer.simulation_initialized(info)
    for start in range(0, len(rows), block_size):
        n = min(block_size, len(rows) - start)
        buffer[:n] = rows[start:start + n]
        for observer in observers:
            observer.block_complete(buffer[:n])
        # Whatever an observer kept by reference is now garbage.
        buffer.fill(np.nan)
    for observer in observers:
        observer.finished(status)
    return status


def status_for(rows: np.ndarray, ok: bool = True, reason: str = "scan complete",
               error: dict | None = None, wall_time_s: float = 2.0) -> RunStatus:
    """The status a master would report after recording `rows`."""
    t_end, tau_end = (float(rows[-1, 0]), float(rows[-1, 1])) if len(rows) else (0.0, 0.0)
    return RunStatus(ok=ok, reason=reason, steps=len(rows), t_end=t_end, tau_end=tau_end,
                     wall_time_s=wall_time_s, error=error)


def test_raster_covers_the_extent_and_ends_at_or_past_tau_end(tmp_path):
    info = make_info(tmp_path)
    rows = raster_rows(info, lambda x, y: x)
    half = info.scan_size / 2
    assert np.isclose(rows[:, 6].min(), -half) and np.isclose(rows[:, 6].max(), half)
    assert np.isclose(rows[:, 7].min(), -half) and np.isclose(rows[:, 7].max(), half, atol=1e-6)
    assert rows[-2, 1] < info.tau_end <= rows[-1, 1]
    rows = raster_rows(info, lambda x, y: x, d_tau=7e-5)  # 0.495 is no multiple of 7e-5
    assert rows[-2, 1] < info.tau_end < rows[-1, 1]


def test_spiral_stays_in_its_circle(tmp_path):
    info = make_info(tmp_path, pattern="spiral", tau_end=0.5)
    rows = spiral_rows(info, lambda x, y: x)
    radius = np.hypot(rows[:, 6], rows[:, 7])
    assert radius.max() <= info.scan_size / 2 + 1e-12
    assert radius.max() > 0.99 * info.scan_size / 2


def test_feed_reuses_one_buffer(tmp_path):
    seen = []

    class Spy(Observer):
        def block_complete(self, block):
            seen.append(block)

    info = make_info(tmp_path)
    feed(Spy(), info, np.zeros((10, len(NAMES))), block_size=4)
    assert [len(b) for b in seen] == [4, 4, 2]
    assert all(np.shares_memory(seen[0], b) for b in seen)
    assert np.isnan(seen[0]).all()
