"""Loading a run back, looking runs up, and writing results.md / results.json."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from cosim_master.reproduce import add_reproduce_command
from cosim_master.reproduce.results import FigureResult, write_results
from cosim_master.reproduce.rundata import load_run
from cosim_master.reproduce.runset import MissingRun, RunSet
from cosim_master.sweep import add_sweep_command
from cosim_master.sweep.points import Point
from cosim_master.sweep.task import PointResult


def fake_run(folder: Path, l_e: np.ndarray, tau: np.ndarray) -> Path:
    folder.mkdir(parents=True)
    rows = np.column_stack([tau / 0.02, tau, np.full_like(tau, 0.02), l_e])
    header = "time [s],tau [s],eps [1],L_e [nm]"
    np.savetxt(folder / "timeseries.csv", rows, delimiter=",", header=header, comments="")
    summary = {"scan_duration_s": float(tau[-1] / 0.02),
               "run": {"tau_end": 0.05, "line_period": 0.01, "n_lines": 5, "scans": 1}}
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder


def test_line_maxima_read_l_e_at_every_line_end(tmp_path: Path) -> None:
    tau = np.arange(0, 5001) * 1e-5  # 0 .. 0.05, 1000 rows per line
    line = np.floor(tau / 0.01 - 1e-9)
    l_e = 1.0 + line + 0.01 * (tau % 0.01)  # line k holds ~k + 1 at its end
    run = load_run(fake_run(tmp_path / "r", l_e, tau))
    ends, maxima = run.line_maxima()
    np.testing.assert_allclose(ends, [0.01, 0.02, 0.03, 0.04, 0.05])
    np.testing.assert_allclose(maxima, [1.0, 2.0, 3.0, 4.0, 5.0], atol=2e-4)
    assert run.units["L_e"] == "nm" and run.duration == pytest.approx(2.5)


def test_runset_finds_runs_by_short_value_names(tmp_path: Path) -> None:
    tau = np.linspace(0, 0.05, 11)
    good = fake_run(tmp_path / "good", np.ones_like(tau), tau)
    members = []
    for value, status in ((0.02, "ok"), (0.01, "ok"), (0.04, "failed")):
        point = Point(ssp=tmp_path / "s.ssp", overrides=(("adapter.eps_hat0", value),),
                      values=(("adapter.eps_hat0", value),), label=f"s:{value}",
                      meta={"family": "s1_start"})
        members.append((point, PointResult(point.key, status, "r", "boom", good, 1.0,
                                           {"scan_complete": status == "ok"})))
    runs = RunSet(members)
    assert [m.value("adapter.eps_hat0") for m in runs.members("s1_start")] == [0.01, 0.02,
                                                                                0.04]
    assert runs.get("s1_start", eps_hat0=0.02).folder == good
    with pytest.raises(MissingRun, match="failed: boom"):
        runs.get("s1_start", eps_hat0=0.04)
    with pytest.raises(MissingRun, match="no run"):
        runs.get("s1_start", eps_hat0=0.03)
    cut = Point(ssp=tmp_path / "s.ssp", values=(("adapter.eps_hat0", 0.05),),
                meta={"family": "s1_start"}, label="cut")
    runs = RunSet([(cut, PointResult(cut.key, "ok", "stop time reached", "", good, 1.0,
                                     {"scan_complete": False}))])
    with pytest.raises(MissingRun, match="did not complete its scans"):
        runs.get("s1_start", eps_hat0=0.05)


def test_results_md_and_json(tmp_path: Path) -> None:
    a = FigureResult("sim1_1", "convergence", files=[tmp_path / "sim1_1.png"],
                     numbers={"spread": np.float64(0.001), "nan": float("nan"),
                              "flags": np.array([True, False])})
    a.claim("All trajectories converge | to one", "spread 0.1 %", True, "spread < 2 %")
    b = FigureResult("sim2_4", "edge")
    b.claim("Edge error halved", "ratio 1.14", False, "0.35-0.65")
    b.claim("Something else", "not measured: run failed", None, "")
    b.tables.append((["c (nm)", "paper | robust"], [["75", "> 40 / 4"], ["600", "2 / 1"]]))
    md, js = write_results([a, b], tmp_path, header={"mode": "quick"})
    text = md.read_text()
    assert "| sim1_1 | All trajectories converge \\| to one | spread 0.1 % | yes |" in text
    assert "| sim2_4 | Edge error halved | ratio 1.14 | no |" in text
    assert "| not measured |" in text and "![sim1_1](sim1_1.png)" in text
    data = json.loads(js.read_text())
    assert data["figures"]["sim1_1"]["numbers"] == {"spread": 0.001, "nan": None,
                                                    "flags": [True, False]}
    assert data["figures"]["sim2_4"]["claims"][0]["holds"] is False
    # A figure's table, after its notes; the header of the run stays the header.
    assert "| c (nm) | paper \\| robust |\n|---|---|\n| 75 | > 40 / 4 |\n| 600 | 2 / 1 |" in text
    assert data["figures"]["sim2_4"]["tables"] == [
        {"header": ["c (nm)", "paper | robust"], "rows": [["75", "> 40 / 4"], ["600", "2 / 1"]]}]
    assert data["header"] == {"mode": "quick"}


def test_commands_register_with_their_defaults() -> None:
    parser = argparse.ArgumentParser(prog="cosim")
    sub = parser.add_subparsers(dest="command")
    add_reproduce_command(sub)
    add_sweep_command(sub)
    args = parser.parse_args(["reproduce", "--quick", "--figure", "sim1_1", "--figure",
                              "sim3_2", "--workers", "2"])
    assert (args.quick, args.figure, args.workers, args.scheduler) == (
        True, ["sim1_1", "sim3_2"], 2, None)
    assert callable(args.func)
    args = parser.parse_args(["sweep", "s.toml", "--scheduler", "tcp://h:8786"])
    assert (args.spec, args.scheduler, args.workers) == (Path("s.toml"), "tcp://h:8786", None)
    with pytest.raises(SystemExit):
        parser.parse_args(["reproduce", "--figure", "sim9_9"])
