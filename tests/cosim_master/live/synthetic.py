"""Rows of a made-up run (a raster or a spiral over a tilted plane) for the live-view tests."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cosim_master.observers.base import RunInfo

NAMES = ("time", "tau", "eps", "eps_hat", "e_z", "L_e", "p_x", "p_y", "p_z")
UNITS = ("s", "s", "1", "1", "nm", "nm", "um", "um", "nm")
LINE_PERIOD = 0.01
N_LINES = 20
SCAN_SIZE = 4.0


def run_info(pattern: str = "sinusoidal_raster", scans: int = 1, *, n_lines: int = N_LINES,
             names: tuple[str, ...] = NAMES, units: tuple[str, ...] = UNITS,
             output_dir: Path = Path("unused")) -> RunInfo:
    tau_end = (2 * n_lines - 1) * LINE_PERIOD / 2 if "raster" in pattern else \
        n_lines * LINE_PERIOD
    return RunInfo(scenario="synthetic", output_dir=output_dir, names=names, units=units,
                   step_size=1e-4, record_every=1, tau_end=tau_end * scans,
                   line_period=LINE_PERIOD, n_lines=n_lines, scans=scans,
                   scan_size=SCAN_SIZE, pattern=pattern, e_z_star=4.0)


def height(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The sample, nm: Scenario One's bent plane."""
    return -(15.0 * y + 70.0) * x


def rows(info: RunInfo, tau: np.ndarray) -> np.ndarray:
    """Recorded rows at scan progress ``tau`` (eps = 0.02; the tip on the reference)."""
    a = SCAN_SIZE / 2
    omega_l = 2 * math.pi / LINE_PERIOD
    if info.pattern == "spiral":
        omega_s = 2 * math.pi / (4 * info.n_lines * LINE_PERIOD)
        x = a * np.sin(omega_s * tau) * np.cos(omega_l * tau)
        y = a * np.sin(omega_s * tau) * np.sin(omega_l * tau)
    else:
        omega_fr = 2 * math.pi / ((2 * info.n_lines - 1) * LINE_PERIOD)
        x = a * np.sin(omega_l * tau - math.pi / 2)
        y = a * np.sin(omega_fr * tau - math.pi / 2)
    e_z = 0.01 * np.cos(omega_l * tau)
    p_z = e_z - height(x, y)  # e_z = p_z + f_s
    eps = 0.02 + 0.001 * np.sin(210 * tau)
    out = np.column_stack([tau / 0.02, tau, eps, np.full_like(tau, 0.02), e_z,
                           np.abs(e_z) + 3.9, x, y, p_z])
    # Columns this made-up run does not know (a HIL run's lateness) are zero.
    out = np.column_stack([out, np.zeros_like(tau)])
    return out[:, [NAMES.index(n) if n in NAMES else -1 for n in info.names]]
