"""A finished run read back from its folder: time series, summary, and per-line views.

This module's one job is loading: :func:`load_run` reads the time series
(``timeseries.npy`` or ``.csv``) and ``summary.json`` of one results folder into a
:class:`RunData`, whose columns the figures and metrics use by name. The time series is
decimated (``record_every``);
``L_e``, the moving maximum of ``|e_z|`` over the last line, is computed by the adapter
at every step, so :meth:`RunData.line_maxima` reads the maximum of a whole line, but at
the last recorded row before the line end: up to ``record_every - 1`` steps early, its
window misses the line's last steps and covers as many of the line before (exact only
with ``record_every = 1`` or when line ends fall on recorded rows).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cosim_master.observers import read_timeseries

__all__ = ["RunData", "load_run"]


@dataclass(frozen=True)
class RunData:
    """One finished run.

    Attributes
    ----------
    folder : Path
    columns : dict of str to numpy.ndarray
        Recorded columns by name (``time``, ``tau``, ``eps``, ``eps_hat``, ``e_z``,
        ``L_e``, ``p_x``, ``p_y``, ``p_z``).
    units : dict of str to str
    summary : dict
        ``summary.json``.
    """

    folder: Path
    columns: dict[str, NDArray[np.float64]]
    units: dict[str, str]
    summary: dict[str, Any]

    def __getitem__(self, name: str) -> NDArray[np.float64]:
        return self.columns[name]

    @property
    def tau(self) -> NDArray[np.float64]:
        """Scan progress (s)."""
        return self.columns["tau"]

    @property
    def duration(self) -> float:
        """Physical duration of all scans (s), from the summary."""
        return float(self.summary["scan_duration_s"])

    @property
    def tau_end(self) -> float:
        """Scan progress at the end of all requested scans (s)."""
        return float(self.summary["run"]["tau_end"])

    @property
    def line_period(self) -> float:
        """Nominal line period ``T_l`` (s)."""
        return float(self.summary["run"]["line_period"])

    @property
    def n_lines(self) -> int:
        """Lines per scan ``N``."""
        return int(self.summary["run"]["n_lines"])

    @property
    def scans(self) -> int:
        """Scans in the run."""
        return int(self.summary["run"]["scans"])

    def window(self, tau_from: float = -np.inf, tau_to: float = np.inf) -> NDArray[np.bool_]:
        """Rows with ``tau_from <= tau <= tau_to``."""
        return (self.tau >= tau_from) & (self.tau <= tau_to)

    def line_maxima(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Per-line maximum of ``|e_z|``: ``L_e`` read at every line end ``k T_l``.

        Returns
        -------
        tau_line : numpy.ndarray
            ``k T_l`` for every whole line ``k = 1, 2, ...`` the run recorded.
        maxima : numpy.ndarray
            ``L_e`` at the last recorded row with ``tau <= k T_l`` (nm).
        """
        tau = self.tau
        ends = self.line_period * np.arange(1, int(np.floor(tau[-1] / self.line_period
                                                             + 1e-9)) + 1)
        rows = np.searchsorted(tau, ends, side="right") - 1
        keep = rows >= 0
        return ends[keep], self.columns["L_e"][rows[keep]]


def load_run(folder: str | Path) -> RunData:
    """Read the time series and ``summary.json`` of ``folder``.

    Raises
    ------
    FileNotFoundError
        Either file is missing (the run did not write a time series).
    """
    folder = Path(folder)
    names, units, data = read_timeseries(folder)
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    columns = {name: np.ascontiguousarray(data[:, i]) for i, name in enumerate(names)}
    return RunData(folder=folder, columns=columns, units=dict(zip(names, units, strict=True)),
                   summary=summary)
