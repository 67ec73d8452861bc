"""One run per output folder, and result files that are never half-written.

Before: two runs into one ``--output-dir`` interleaved their rows in one ``timeseries.csv``
(rows with the wrong field count, time running backwards), with no warning.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from cosim_master.cli import main
from cosim_master.errors import ScenarioError
from cosim_master.observers import base
from cosim_master.observers.base import RunInfo, RunStatus, write_atomically
from cosim_master.observers.summary import SummaryObserver
from cosim_master.output_lock import LOCK_NAME, OutputFolderInUse, OutputLock

SSP = "scenario1_native.ssp"
ROOT = Path(__file__).parents[2]

_HOLDER = """
import sys, time
from cosim_master.output_lock import OutputLock
OutputLock(sys.argv[1]).acquire()
print("held", flush=True)
time.sleep(120)
"""


def _hold_in_another_process(folder: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", _HOLDER, str(folder)], cwd=ROOT,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


@pytest.mark.fmu
def test_a_folder_in_use_is_refused_and_a_dead_owners_lock_is_taken_over(
        build_dir: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "shared"
    out.mkdir()
    earlier = "time [s],tau [s]\n0,0\n"
    (out / "timeseries.csv").write_text(earlier)
    holder = _hold_in_another_process(out)
    try:
        args = ["run", str(build_dir / SSP), "--stop-time", "0.01", "--quiet",
                "--no-images", "--output-dir", str(out)]
        rc = main(args)
        err = capsys.readouterr().err
        assert rc == 2 and err.count("\n") == 1
        assert err.startswith(f"cosim run: error: output folder {out} is in use by another "
                              f"run (pid {holder.pid} on ")
        assert (out / "timeseries.csv").read_text() == earlier  # not touched
        # The owner dies without letting go (as a killed Dask worker does).
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=30)
        assert (out / LOCK_NAME).exists()  # the file stays; its lock died with its owner
        assert main(args) == 0
    finally:
        holder.kill()
        holder.wait(timeout=30)
    assert json.loads((out / "summary.json").read_text())["ok"] is True
    assert not (out / LOCK_NAME).exists()  # released at the end of the run


def test_the_lock_is_one_per_folder_within_a_process_too(tmp_path: Path) -> None:
    first = OutputLock(tmp_path / "out")
    first.acquire()
    assert (tmp_path / "out" / LOCK_NAME).read_text().startswith(f"pid {os.getpid()} on ")
    with pytest.raises(OutputFolderInUse, match=f"pid {os.getpid()}"):
        OutputLock(tmp_path / "out").acquire()
    first.release()
    with OutputLock(tmp_path / "out") as again:
        assert again.held
    assert not (tmp_path / "out" / LOCK_NAME).exists()
    first.release()  # harmless when not held


def test_a_folder_that_is_a_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "x").write_text("")
    with pytest.raises(OSError):
        OutputLock(tmp_path / "x").acquire()
    (tmp_path / "d" / LOCK_NAME).mkdir(parents=True)  # the lock file's place is taken
    with pytest.raises(ScenarioError, match="cannot be written"):
        OutputLock(tmp_path / "d").acquire()


# -- atomic writes ---------------------------------------------------------------------------
def test_a_write_that_fails_half_way_leaves_the_old_file_and_no_fragment(
        tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "summary.json"
    write_atomically(path, '{"old": true}\n')

    def crash(fd: int) -> None:
        raise OSError(5, "Input/output error")  # the data is written, not yet durable
    monkeypatch.setattr(base.os, "fsync", crash)
    with pytest.raises(OSError):
        write_atomically(path, '{"new": true, "long": "' + "x" * 100_000 + '"}\n')
    assert path.read_text() == '{"old": true}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def _info(out: Path) -> RunInfo:
    return RunInfo(scenario="s", output_dir=out, names=("time", "tau"), units=("s", "s"),
                   step_size=1e-4, record_every=1, tau_end=1.0, line_period=0.01,
                   n_lines=100, scans=1, scan_size=4.0, pattern="raster")


def test_the_summary_is_written_through_a_rename(tmp_path: Path, monkeypatch) -> None:
    """A crash between writing and renaming leaves the previous summary whole."""
    path = tmp_path / "summary.json"
    path.write_text('{"ok": true, "previous": true}\n')
    observer = SummaryObserver(path)
    observer.simulation_initialized(_info(tmp_path))

    def crash(src: str, dst: str) -> None:
        raise KeyboardInterrupt  # the process is stopped right there
    monkeypatch.setattr(base.os, "replace", crash)
    with pytest.raises(KeyboardInterrupt):
        observer.finished(RunStatus(ok=False, reason="x", steps=0, t_end=0.0, tau_end=0.0,
                                    wall_time_s=0.1))
    assert json.loads(path.read_text()) == {"ok": True, "previous": True}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


@pytest.mark.fmu
def test_cosim_hil_is_refused_a_folder_in_use_too(build_dir: Path, tmp_path: Path,
                                                  capsys) -> None:
    out = tmp_path / "hil"
    with OutputLock(out):
        rc = main(["hil", str(build_dir / "scenario1.ssp"), "--stop-time", "0.01",
                   "--no-images", "--quiet", "--output-dir", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert err.startswith(f"cosim hil: error: output folder {out} is in use by another run "
                          f"(pid {os.getpid()} on ")
    assert not (out / "timeseries.npy").exists() and not (out / "summary.json").exists()
