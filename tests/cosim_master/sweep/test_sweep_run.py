"""A sweep on a 2-worker local Dask cluster: runs every point, skips them all the second time."""

from __future__ import annotations

import argparse
import csv
import json
import sys
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pytest

import cosim_master.sweep as sweep_package
from cosim_master.observers import read_timeseries
from cosim_master.sweep import add_sweep_command, load_spec, run_sweep, spec_from_mapping
from cosim_master.sweep.spec import SweepSpecError
from cosim_master.sweep.sweep import check_spec
from es_controller_fmu.extremum_seeking import ExtremumSeekingAdapter, scenario_one_es_params

pytestmark = pytest.mark.fmu

# Scenario One at N = 10 (eps_bar = 0.021, so eps_max = 0.019) for 0.05 s of physical time
# (500 steps) per point. eps_hat0 = 0.05 is above eps_max: the adapter refuses it, so those
# two points fail; the other eight run.
SPEC = """
    name = "short"
    ssp = "{ssp}"
    collect = ["scan_duration_s", "steps", "statistics.eps.scan.mean", "t_end"]

    [overrides]
    n_lines = 10
    adapter.eps_max = 0.019

    [parameters]
    adapter.eps_hat0 = [0.01, 0.012, 0.014, 0.016, 0.05]
    adapter.e_z_star = [3.0, 4.0]

    [run]
    stop_time = 0.05
    record_every = 50
"""


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cosim")
    add_sweep_command(p.add_subparsers(dest="command"))
    return p


@pytest.fixture()
def spec_file(build_dir: Path, tmp_path: Path) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(textwrap.dedent(SPEC.format(ssp=build_dir / "scenario1.ssp")))
    return path


def read_table(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def test_sweep_runs_on_two_workers_then_skips_everything(spec_file: Path, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "study"
    args = parser().parse_args(["sweep", str(spec_file), "--output-dir", str(out),
                                "--workers", "2"])
    assert args.func(args) == 1  # two points failed: not fatal, but reported
    err = capsys.readouterr().err
    assert err.count("cosim sweep: failed:") == 2 and "eps_hat0=0.05" in err

    rows = read_table(out / "sweep.csv")
    assert len(rows) == 10
    by_status = {s: [r for r in rows if r["status"] == s] for s in ("ok", "failed")}
    assert len(by_status["ok"]) == 8 and len(by_status["failed"]) == 2
    assert len({(r["adapter.eps_hat0"], r["adapter.e_z_star"]) for r in rows}) == 10
    for row in by_status["ok"]:
        # Each row is its own point's run: 500 steps of 1e-4 s, ...
        assert row["reason"] == "stop time reached" and int(row["steps"]) == 500
        assert float(row["t_end"]) == pytest.approx(0.05)
        folder = Path(row["folder"])
        point = json.loads((folder / "point.json").read_text())
        assert point["key"] == row["key"] and point["status"] == "ok"
        assert f"adapter.e_z_star={row['adapter.e_z_star']}" in point["overrides"]
        # ... the adapter in that folder's run had the row's parameters (read back from
        # the FMU into summary.json), ...
        summary = json.loads((folder / "summary.json").read_text())
        assert summary["extra"]["adapter.eps_hat0"] == float(row["adapter.eps_hat0"])
        assert summary["extra"]["adapter.e_z_star"] == float(row["adapter.e_z_star"])
        # ... its eps is the one the adapter computes from the row's eps_hat0 (before the
        # optimiser starts, at tau = T_l + 2 pi / omega, eps = eps_hat0 + a sin(omega tau)
        # whatever e_z), and the table's mean is the folder's.
        names, _, data = read_timeseries(folder)
        eps = data[:, names.index("eps")]
        np.testing.assert_allclose(eps, _adapter_eps(float(row["adapter.eps_hat0"]),
                                                     len(eps), every=50), rtol=1e-12)
        assert float(row["statistics.eps.scan.mean"]) == pytest.approx(eps.mean(), rel=1e-12)
    for row in by_status["failed"]:
        assert row["adapter.eps_hat0"] == "0.05" and "eps_hat0" in row["error"]
    pids = {json.loads((Path(r["folder"]) / "point.json").read_text())["pid"]
            for r in by_status["ok"]}
    assert len(pids) == 2  # two worker processes shared the points

    stamps = {p: p.stat().st_mtime_ns for p in (out / "points").glob("*/point.json")}
    table = (out / "sweep.csv").read_bytes()
    again = run_sweep(load_spec(spec_file), out, workers=2)
    assert (again.ran, again.skipped) == (0, 10)
    assert {p: p.stat().st_mtime_ns for p in (out / "points").glob("*/point.json")} == stamps
    assert (out / "sweep.csv").read_bytes() == table

    retried = run_sweep(load_spec(spec_file), out, workers=2, retry_failed=True)
    assert (retried.ran, retried.skipped) == (2, 8)
    assert sorted(r.status for _, r in retried.results).count("failed") == 2


def _adapter_eps(eps_hat0: float, rows: int, every: int) -> np.ndarray:
    """``eps`` of the ES adapter core at steps 0, ``every``, ... with the SPEC's settings."""
    core = ExtremumSeekingAdapter(scenario_one_es_params(eps_hat0=eps_hat0, eps_max=0.019))
    out = np.empty(rows)
    for k in range(rows * every):
        if k % every == 0:
            out[k // every] = core.eps
        core.step(1e-4, 0.0)
    return out


def test_misspelt_parameter_stops_the_sweep_before_any_scan(build_dir: Path,
                                                            tmp_path: Path) -> None:
    path = tmp_path / "typo.toml"
    path.write_text(textwrap.dedent(f"""
        ssp = "{build_dir / 'scenario1.ssp'}"
        [parameters]
        adapter.e_z_strr = [3.0, 4.0]
    """))
    with pytest.raises(SweepSpecError) as info:
        run_sweep(load_spec(path), tmp_path / "out", workers=2)
    message = str(info.value)
    assert message.startswith(f"{path}: key 'parameters.adapter.e_z_strr': expected a "
                              "parameter of scenario1.ssp")
    assert "no variable 'e_z_strr'" in message
    assert not (tmp_path / "out").exists()


def test_value_of_the_wrong_type_is_a_spec_error(build_dir: Path, tmp_path: Path) -> None:
    spec = load_spec(_write(tmp_path, f"""
        ssp = "{build_dir / 'scenario1.ssp'}"
        [overrides]
        n_lines = 2.5
    """))
    with pytest.raises(SweepSpecError, match=r"key 'overrides\.n_lines': expected a parameter "
                       r"of scenario1\.ssp and a value it takes .*not a valid Integer"):
        check_spec(spec)


def test_command_reports_a_bad_spec_with_exit_code_2(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture) -> None:
    path = _write(tmp_path, 'ssp = "nowhere.ssp"\n')
    args = parser().parse_args(["sweep", str(path)])
    assert args.func(args) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"cosim sweep: error: {path}: key 'ssp': expected an existing .ssp")


def test_zero_workers_is_a_usage_error(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_:
        parser().parse_args(["sweep", "spec.toml", "--workers", "0"])
    assert exit_.value.code == 2
    assert "argument --workers: must be >= 1 worker process, not 0" in capsys.readouterr().err


@pytest.mark.parametrize(("address", "code", "says"), [
    ("tcp://127.0.0.1:1", 1, "cannot reach the scheduler: Timed out trying to connect"),
    ("nowhere", 2, "missing port number"),
], ids=["unreachable", "malformed"])
def test_a_scheduler_that_cannot_be_used_is_one_line_not_a_traceback(
        spec_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture, address: str,
        code: int, says: str) -> None:
    import dask

    args = parser().parse_args(["sweep", str(spec_file), "--output-dir", str(tmp_path / "o"),
                                "--scheduler", address, "--quiet"])
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        assert args.func(args) == code
    err = capsys.readouterr().err
    assert err.startswith(f"cosim sweep: error: --scheduler {address}: ") and says in err
    assert err.count("\n") == 1


def test_without_dask_the_error_says_how_to_get_it(spec_file: Path, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch,
                                                   capsys: pytest.CaptureFixture) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    args = parser().parse_args(["sweep", str(spec_file), "--output-dir", str(tmp_path / "o"),
                                "--quiet"])
    assert args.func(args) == 1
    assert capsys.readouterr().err == ("cosim sweep: error: cosim sweep and cosim reproduce "
                                       "need dask.distributed: pip install "
                                       "'afm-es-cosim[sweep]'\n")


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "spec.toml"
    path.write_text(textwrap.dedent(text))
    return path


def test_the_example_spec_fits_its_scenario(build_dir: Path, tmp_path: Path) -> None:
    example = Path(sweep_package.__file__).parent / "examples" / "raster_es_set_point.toml"
    data = tomllib.loads(example.read_text())
    assert data["ssp"] == "../../../build/raster_es.ssp"
    data["ssp"] = str(build_dir / "raster_es.ssp")
    spec = spec_from_mapping(data, source=str(example))
    check_spec(spec)
    assert spec.n_points == 5
