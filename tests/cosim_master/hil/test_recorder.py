"""Deferred result writing, replay after a killed master, and the timing summary."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cosim_master.hil.recorder import (
    RAW_NAME,
    DeferredObservers,
    TimingObserver,
    format_timing,
    replay_directory,
)
from cosim_master.observers import SummaryObserver, read_timeseries
from cosim_master.observers.base import Observer, RunInfo, RunStatus


def _info(tmp_path: Path) -> RunInfo:
    return RunInfo(scenario="s", output_dir=tmp_path, names=("time", "tau", "e_z"),
                   units=("s", "s", "nm"), step_size=1e-3, record_every=1, tau_end=math.nan,
                   line_period=0.01, n_lines=10, scans=1, scan_size=4.0, pattern="raster")


class Keep(Observer):
    def __init__(self) -> None:
        self.blocks: list[np.ndarray] = []
        self.status: RunStatus | None = None

    def block_complete(self, block: np.ndarray) -> None:
        self.blocks.append(block.copy())

    def finished(self, status: RunStatus) -> None:
        self.status = status


STATUS = RunStatus(ok=True, reason="stop time reached", steps=9999, t_end=9.999,
                   tau_end=1.0, wall_time_s=10.0)


def test_rows_reach_the_observers_only_at_the_end_and_unchanged(tmp_path: Path) -> None:
    keep = Keep()
    deferred = DeferredObservers([keep])
    deferred.simulation_initialized(_info(tmp_path))
    rows = np.random.default_rng(0).normal(size=(10000, 3))
    for start in range(0, len(rows), 1024):
        deferred.block_complete(rows[start:start + 1024])
    assert keep.blocks == [] and (tmp_path / RAW_NAME).stat().st_size == rows.nbytes
    deferred.finished(STATUS)
    np.testing.assert_array_equal(np.concatenate(keep.blocks), rows)
    assert keep.status is STATUS
    assert not (tmp_path / RAW_NAME).exists()  # removed after a good replay


def test_a_failing_observer_keeps_the_raw_rows(tmp_path: Path, capsys) -> None:
    class Broken(Observer):
        def block_complete(self, block: np.ndarray) -> None:
            raise OSError("disk full")

    keep = Keep()
    deferred = DeferredObservers([Broken(), keep])
    deferred.simulation_initialized(_info(tmp_path))
    deferred.block_complete(np.ones((5, 3)))
    deferred.finished(STATUS)
    assert len(keep.blocks) == 1  # the others still got everything
    assert (tmp_path / RAW_NAME).exists()
    assert "observer Broken failed in block_complete and is detached: disk full" in \
        capsys.readouterr().err


def test_timing_is_merged_into_the_summary(tmp_path: Path) -> None:
    info = _info(tmp_path)
    summary = SummaryObserver()
    report = {"timing": {"target_rate_hz": 1e4, "achieved_rate_hz": 9990.0, "paced_steps": 10,
                         "lateness_s": {"p50": 1e-6, "p99": 2e-5, "max": math.inf},
                         "deadline_misses": 3, "deadline_policy": "continue and count"},
              "daq": {"safe_state": {"reached": True, "outputs": {"u_z": -5000.0}}}}
    timing = TimingObserver(lambda: report, stream=None)
    for obs in (summary, timing):
        obs.simulation_initialized(info)
    for obs in (summary, timing):
        obs.finished(STATUS)
    written = json.loads((tmp_path / "summary.json").read_text())
    assert written["scenario"] == "s" and written["reason"] == "stop time reached"
    assert written["timing"]["deadline_misses"] == 3
    assert written["timing"]["lateness_s"]["max"] is None  # strict JSON: no Infinity
    text = format_timing(timing.result)
    assert "10000 Hz target, 9990 Hz achieved; lateness p50 1.0 us, p99 20.0 us" in text
    assert "3 deadline misses of 10 steps" in text
    assert "safe state reached: u_z = -5000" in text


def test_a_killed_master_leaves_replayable_rows_and_no_daq_process(scenario1: Path,
                                                                   tmp_path: Path) -> None:
    master = subprocess.Popen(
        [sys.executable, "-m", "cosim_master.cli", "hil", str(scenario1), "--stop-time",
         "30", "--no-images", "--quiet", "--output-dir", str(tmp_path), "--rate-check", "0",
         "--max-late-fraction", "1", "--watchdog", "0"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        raw = tmp_path / RAW_NAME
        deadline = time.monotonic() + 60
        while (not raw.exists() or raw.stat().st_size < 8 * 10 * 4096) and \
                time.monotonic() < deadline:
            time.sleep(0.1)
        children = Path(f"/proc/{master.pid}/task/{master.pid}/children").read_text().split()
        assert children, "the virtual DAQ process should be running"
        os.kill(master.pid, signal.SIGKILL)
        master.wait(10)
    finally:
        if master.poll() is None:
            master.kill()
    # The orphaned virtual DAQ notices that its parent is gone and leaves.
    daq = int(children[0])
    for _ in range(50):
        if not Path(f"/proc/{daq}").exists() or \
                Path(f"/proc/{daq}/stat").read_text().split()[2] == "Z":
            break
        time.sleep(0.1)
    else:
        os.kill(daq, signal.SIGKILL)
        pytest.fail("the virtual DAQ process outlived its master by 5 s")
    meta = json.loads((tmp_path / "recorded_rows.json").read_text())["run_info"]
    width = len(meta["names"])  # time, the 8 scenario roles, plant.lateness
    assert width == 10
    rows = raw.stat().st_size // (8 * width)
    assert rows >= 4096
    assert replay_directory(tmp_path, images=False) == []
    names, _, data = read_timeseries(tmp_path)
    assert len(data) == rows and names[-1] == "plant.lateness"
    np.testing.assert_allclose(np.diff(data[:, 0]), 1e-4, atol=1e-12)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["ok"] is False and "replayed from recorded_rows.f64" in summary["reason"]
