"""``cosim run`` end to end: the SSP scenarios through the master, against the reference."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from cosim_master.cli import main
from cosim_master.observers import read_timeseries
from es_controller_fmu.extremum_seeking import ExtremumSeekingAdapter, scenario_one_es_params
from plant_models import scenario_one
from plant_models.closed_loop import ReferenceSimulator

pytestmark = pytest.mark.fmu


def reference(adapter, t_end: float | None = None, record_every: int = 1):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ReferenceSimulator(scenario_one(), adapter).run(t_end=t_end,
                                                                record_every=record_every)


def load_run(out: Path) -> tuple[dict[str, np.ndarray], dict]:
    names, _, data = read_timeseries(out)
    summary = json.loads((out / "summary.json").read_text())
    return {n: data[:, i] for i, n in enumerate(names)}, summary


def relative_rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b**2)))


def test_first_seconds_equal_the_reference_simulator(build_dir: Path, tmp_path: Path) -> None:
    """Same models, same sampled-data order: the master reproduces the reference exactly."""
    rc = main(["run", str(build_dir / "scenario1.ssp"), "--stop-time", "2", "--quiet",
               "--no-images", "--output-dir", str(tmp_path)])
    assert rc == 0
    cols, summary = load_run(tmp_path)
    ref = reference(ExtremumSeekingAdapter(scenario_one_es_params(eps_max=0.2)), t_end=2.0)
    assert summary["ok"] and summary["steps"] == 20000
    for name in ("tau", "eps", "eps_hat", "e_z", "L_e", "p_x", "p_y", "p_z"):
        np.testing.assert_allclose(cols[name], ref.column(name), rtol=1e-12, atol=1e-12,
                                   err_msg=name)


def test_parameter_overrides_reach_every_component(build_dir: Path, tmp_path: Path) -> None:
    # N = 10 lowers the raster's XY stability limit to 0.021: eps_max must follow.
    rc = main(["run", str(build_dir / "scenario1.ssp"), "-p", "n_lines=10", "-p",
               "adapter.eps_max=0.02", "-p", "adapter.eps_hat0=0.015", "--quiet", "--no-images",
               "--output-dir", str(tmp_path)])
    assert rc == 0
    cols, summary = load_run(tmp_path)
    assert summary["ok"] and summary["reason"] == "scan complete"
    # N = 10: one forward raster scan ends at tau = (2N - 1) T_l / 2 = 0.095 s
    assert cols["tau"][-1] == pytest.approx(0.095, abs=0.02 * 1e-4)
    assert cols["eps_hat"][0] == pytest.approx(0.015)
    # the scan generator and the XY controller both saw N = 10: Y ends at the top
    assert cols["p_y"][-1] == pytest.approx(2.0, abs=0.05)


def test_unknown_override_is_refused_with_its_name(build_dir: Path, capsys) -> None:
    rc = main(["run", str(build_dir / "scenario1.ssp"), "-p", "adapter.no_such=1", "--quiet"])
    assert rc == 2
    assert "no_such" in capsys.readouterr().err


def test_a_nan_stops_the_run_with_the_component_variable_and_time_named(
        build_dir: Path, tmp_path: Path) -> None:
    """A user metric that returns NaN mid-scan: the run stops, says where, keeps its rows."""
    rc = main(["run", str(build_dir / "scenario1.ssp"), "-p",
               "adapter.performance=tests.cosim_master.nan_metric:nan_after_10000_calls",
               "--stop-time", "3", "--quiet", "--no-images", "--output-dir", str(tmp_path)])
    assert rc == 1
    cols, summary = load_run(tmp_path)
    assert summary["ok"] is False
    err = summary["error"]
    assert err["component"] == "adapter"
    # The master names the non-finite output, unless the adapter refuses the NaN itself.
    assert err["variable"] in ("eps", "eps_hat", "q", "eta") or (
        err["variable"] is None and "must be finite" in err["message"])
    assert 0 < err["t"] < 3 and err["tau"] > 0
    # Every row before the failing point kept (a failing step's own start row too).
    assert len(cols["time"]) == summary["steps"] + (err["variable"] is None)
    assert np.isfinite(cols["eps"]).all()


@pytest.mark.parametrize(("override", "component", "words"), [
    ("xy_gain=1e6", "xy_controller", "XY loop is unstable"),
    ("z_gain=1e7", "z_controller", "Z loop"),
], ids=["xy-gain", "z-gain"])
def test_an_unstable_loop_is_refused_before_the_first_step(
        build_dir: Path, tmp_path: Path, capsys, override: str, component: str,
        words: str) -> None:
    """The FMU refuses its parameters when initialised: bad input, exit 2, nothing written."""
    out = tmp_path / "out"
    rc = main(["run", str(build_dir / "scenario1.ssp"), "-p", override, "--quiet",
               "--no-images", "--output-dir", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert err.startswith(f"cosim run: error: component '{component}' at t = 0 s: "
                          "fmi2ExitInitializationMode returned")
    assert words in err
    assert not out.exists()


def test_eps_max_above_the_xy_limit_of_the_settings_is_refused(build_dir: Path,
                                                               tmp_path: Path, capsys) -> None:
    """N = 20 lowers the raster's limit to 0.0436; the file's eps_max = 0.2 is refused."""
    out = tmp_path / "out"
    rc = main(["run", str(build_dir / "scenario1.ssp"), "-p", "n_lines=20", "--quiet",
               "--output-dir", str(out)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "adapter.eps_max = 0.2 is not below" in err and "0.04357" in err
    assert not out.exists()  # a refused run leaves no (empty) results folder


def test_an_output_dir_under_a_file_is_an_error_naming_it(build_dir: Path, tmp_path: Path,
                                                          capsys) -> None:
    (tmp_path / "file").write_text("")
    out = tmp_path / "file" / "out"
    rc = main(["run", str(build_dir / "scenario1.ssp"), "--stop-time", "0.001", "--quiet",
               "--no-images", "--output-dir", str(out)])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith(f"cosim run: error: {out}: Not a directory") or \
        f"{tmp_path / 'file'}" in err
    assert "Traceback" not in err


@pytest.mark.parametrize(("args", "words"), [
    (["--scans", "0"], "--scans 0 runs until the stop time: give --stop-time"),
    (["--step-size", "0"], "--step-size must be a finite time > 0 s, not 0.0"),
    (["--step-size", "inf"], "--step-size must be a finite time > 0 s, not inf"),
    (["--tau-step", "-1"], "--tau-step must be a finite time > 0 s, not -1.0"),
    (["--stop-time", "nan"], "--stop-time must be a finite time in s, not nan"),
    (["--stop-time", "-1"], "--stop-time = -1 s is not after the start time 0 s"),
])
def test_bad_run_options_are_refused_before_anything_is_written(
        build_dir: Path, tmp_path: Path, capsys, args: list[str], words: str) -> None:
    out = tmp_path / "out"
    rc = main(["run", str(build_dir / "scenario1.ssp"), *args, "--quiet",
               "--output-dir", str(out)])
    assert rc == 2 and words in capsys.readouterr().err
    assert not out.exists()


def test_quiet_still_reports_a_failure_on_stderr(tmp_path: Path, capsys) -> None:
    from tests.fault_fmus import fault_overrides, write_fault_ssp

    args = ["run", str(write_fault_ssp(tmp_path / "fmus")), "--quiet", "--no-images",
            "--output-dir", str(tmp_path / "out")]
    for assignment in fault_overrides("error", 20):
        args += ["-p", assignment]
    rc = main(args)
    assert rc == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("FAILED: component 'faulty'")


def test_a_repeated_record_and_scans_0_run(build_dir: Path, tmp_path: Path) -> None:
    rc = main(["run", str(build_dir / "scenario1.ssp"), "--scans", "0", "--stop-time", "0.01",
               "--record", "plant.p_x", "--record", "plant.p_x", "--quiet", "--no-images",
               "--output-dir", str(tmp_path)])
    assert rc == 0
    cols, summary = load_run(tmp_path)
    assert "plant.p_x" in cols and summary["run"]["names"].count("plant.p_x") == 1
    assert summary["run"]["tau_end"] is None  # no scan length with --scans 0
    assert summary["t_end"] == pytest.approx(0.01)


def test_a_failed_build_is_one_line_on_stderr(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    import fmus.build
    from fmus.fmu_builder import FmuBuildError

    def broken(*_: object, **__: object) -> list[Path]:
        raise FmuBuildError("XyControllerNative.c: the C compiler failed: boom")

    monkeypatch.setattr(fmus.build, "build_all", broken)
    assert main(["build", "--output-dir", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "cosim build: error: XyControllerNative.c: the C compiler failed" in err
    assert "Traceback" not in err


def test_cosim_info_lists_components_parameters_and_plan(build_dir: Path, capsys) -> None:
    assert main(["info", str(build_dir / "scenario1.ssp")]) == 0
    text = capsys.readouterr().out
    for word in ("component plant", "component adapter", "parameter omega = 210",
                 "feedthrough order scan_generator", "adapter.tau -> scan_generator.tau",
                 "calculated parameter eps_bar [1]", "calculated parameter tau_end [s]"):
        assert word in text


@pytest.mark.slow
def test_whole_scan_matches_the_reference_within_one_percent(build_dir: Path,
                                                             tmp_path: Path) -> None:
    rc = main(["run", str(build_dir / "scenario1.ssp"), "--quiet", "--record-every", "10",
               "--output-dir", str(tmp_path)])
    assert rc == 0
    cols, summary = load_run(tmp_path)
    ref = reference(ExtremumSeekingAdapter(scenario_one_es_params(eps_max=0.2)),
                    record_every=10)
    n = min(len(cols["e_z"]), ref.data.shape[0])
    assert abs(len(cols["e_z"]) - ref.data.shape[0]) <= 1
    assert relative_rms(cols["e_z"][:n], ref.column("e_z")[:n]) < 0.01
    assert relative_rms(cols["eps"][:n], ref.column("eps")[:n]) < 0.01
    assert summary["scan_duration_s"] == pytest.approx(ref.t_end, rel=1e-6)
    for name in ("topography.png", "deflection.png", "topography.gsf", "scan_rate.png"):
        assert (tmp_path / name).stat().st_size > 1000


def paper_eps_star(tau: np.ndarray, n_lines: int = 100) -> np.ndarray:
    a_l, t_l, k_sz, e_star = 2.0, 0.01, 2.95e-3, 4.0
    omega_l = 2 * math.pi / t_l
    omega_fr = 2 * math.pi / ((2 * n_lines - 1) * t_l)
    amplitude = (15 * a_l * np.sin(omega_fr * tau - math.pi / 2) + 70) * a_l
    return e_star / (amplitude * k_sz * omega_l)


@pytest.mark.slow
@pytest.mark.parametrize("eps_hat0", [0.01, 0.02, 0.04])
def test_paper_settings_converge_to_the_optimal_scan_rate(build_dir: Path, tmp_path: Path,
                                                         eps_hat0: float) -> None:
    """Fig. sim1_1: from any of the three starts, the second half tracks eps_star(N, tau)."""
    rc = main(["run", str(build_dir / "scenario1.ssp"), "-p", f"adapter.eps_hat0={eps_hat0}",
               "--quiet", "--no-images", "--record-every", "10", "--output-dir", str(tmp_path)])
    assert rc == 0
    cols, _ = load_run(tmp_path)
    tau = cols["tau"]
    second = tau > tau[-1] / 2
    ratio = cols["eps_hat"][second] / paper_eps_star(tau[second])
    assert abs(np.mean(ratio) - 1) < 0.05
    assert abs(np.mean(cols["L_e"][second]) - 4.0) < 0.5


@pytest.mark.slow
def test_fixed_rate_of_equal_duration_spreads_the_line_error(build_dir: Path,
                                                             tmp_path: Path) -> None:
    """Fig. sim1_4: at the same scan duration, a fixed rate gives a far wider L_e spread."""
    adaptive = tmp_path / "es"
    assert main(["run", str(build_dir / "scenario1.ssp"), "--quiet", "--no-images",
                 "--record-every", "10", "--output-dir", str(adaptive)]) == 0
    es_cols, es_summary = load_run(adaptive)
    eps_fixed = 0.995 / es_summary["scan_duration_s"]  # tau_end / duration
    fixed = tmp_path / "fixed"
    assert main(["run", str(build_dir / "scenario1_fixed.ssp"), "-p",
                 f"adapter.eps_fixed={eps_fixed}", "--quiet", "--no-images",
                 "--record-every", "10", "--output-dir", str(fixed)]) == 0
    fx_cols, fx_summary = load_run(fixed)
    assert fx_summary["scan_duration_s"] == pytest.approx(es_summary["scan_duration_s"],
                                                          rel=1e-3)
    # After the first 5 lines (tau > 0.05 s), when the adaptive rate has settled.
    es_le = es_cols["L_e"][es_cols["tau"] > 0.05]
    fx_le = fx_cols["L_e"][fx_cols["tau"] > 0.05]
    assert np.std(fx_le) > 3 * np.std(es_le)
