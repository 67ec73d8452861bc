"""``cosim hil`` end to end with the virtual DAQ: against ``cosim run``, in real time, failing.

Every run here paces to the wall clock and runs the scenario's own plant FMU in the
virtual-DAQ process. What each test compares with is independent of the HIL code: the
``cosim run`` time series of the same scenario, the paper's set point, the run's own
per-step lateness column, the DAC values the results were recorded with.
"""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

from cosim_master.cli import main
from cosim_master.errors import ComponentError
from cosim_master.hil import runner as runner_module
from cosim_master.hil.bench import machine_stalls
from cosim_master.hil.daq_component import DeadlinePolicy
from cosim_master.hil.loops import HilLoops
from cosim_master.hil.runner import HilOptions, run_hil
from cosim_master.hil.sim import SimDaq, SimOptions
from cosim_master.observers import read_timeseries

E_Z_STAR = 4.0  # nm, Scenario One's set point
# Tests about something other than real time do not let a loaded machine decide: no rate
# check before the first step, no verdict on late steps, no DAQ watchdog. (Those are
# tested in test_kernel_hil.py.)
RELAXED: dict[str, Any] = {"rate_check": 0.0, "max_late_fraction": 1.0}
RELAXED_ARGS = ["--rate-check", "0", "--max-late-fraction", "1", "--watchdog", "0"]
NO_WATCHDOG = SimOptions(watchdog=0.0)


def _columns(path: Path) -> dict[str, np.ndarray]:
    names, _, data = read_timeseries(path)
    return {n: data[:, i] for i, n in enumerate(names)}


def _rms_rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2)))


class _Recorded(SimDaq):
    """SimDaq that remembers its instances (to kill the process from a test)."""

    made: ClassVar[list[SimDaq]] = []

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        _Recorded.made.append(self)


@pytest.fixture
def recorded(monkeypatch: pytest.MonkeyPatch) -> list[SimDaq]:
    _Recorded.made = []
    monkeypatch.setattr(runner_module, "SimDaq", _Recorded)
    return _Recorded.made


def _when_steps(made: list[SimDaq], steps: int, action: Any) -> threading.Thread:
    """Run ``action`` from another thread once the virtual DAQ has seen ``steps`` commands."""

    def watch() -> None:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if made and made[0]._k >= steps:
                action()
                return
            time.sleep(0.01)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


def test_ideal_virtual_daq_reproduces_cosim_run(scenario1: Path, tmp_path: Path) -> None:
    """No noise, no quantisation, no latency: the same numbers as ``cosim run``."""
    stop = "2.0"  # four lines at the start rate eps = 0.02
    assert main(["run", str(scenario1), "--stop-time", stop, "--no-images", "--quiet",
                 "--output-dir", str(tmp_path / "run")]) == 0
    # --deadline inf: a stall of this shared VM must not hold a command (that is tested
    # separately); everything else is the real-time path: process, pacing, DAQ scaling.
    assert main(["hil", str(scenario1), "--stop-time", stop, "--no-images", "--quiet",
                 "--deadline", "inf", "--output-dir", str(tmp_path / "hil"),
                 *RELAXED_ARGS]) == 0
    ref = _columns(tmp_path / "run")
    hil = _columns(tmp_path / "hil")
    assert len(hil["time"]) == len(ref["time"]) == 20001
    np.testing.assert_array_equal(hil["time"], ref["time"])
    for name in ("e_z", "eps"):
        # The same arithmetic: agreement to rounding (a one-sample shift of eps: 1.7e-5).
        assert _rms_rel(hil[name], ref[name]) < 1e-12, name
    summary = json.loads((tmp_path / "hil" / "summary.json").read_text())
    assert summary["ok"] and summary["steps"] == 20000
    assert summary["timing"]["paced_steps"] == 20001
    assert summary["daq"]["safe_state"]["reached"]
    assert summary["daq"]["plant"] == "plant FMU AfmPlantFmu.fmu"


@pytest.fixture(scope="module")
def realistic_run(build_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Any:
    """10 s at 10 kHz with 16-bit DAQ, sensor noise and one sample of latency."""
    out = tmp_path_factory.mktemp("realistic")
    options = HilOptions(
        sim=SimOptions(bits=16, noise_volts=5e-4, noise={"e_z": 0.05}, latency=1, seed=4,
                       watchdog=0.0),
        stop_time=10.0, output_dir=out, images=False, quiet=True, **RELAXED)
    return run_hil(build_dir / "scenario1.ssp", options)


def test_with_noise_quantisation_and_latency_it_still_converges(realistic_run: Any) -> None:
    assert realistic_run.status.ok, realistic_run.status.reason
    data = _columns(realistic_run.output_dir)
    window = data["time"] >= 8.0  # the ES adapter settles after about 6 s (reference run)
    l_e = data["L_e"][window]
    assert abs(l_e.mean() - E_Z_STAR) < 1.0, l_e.mean()
    assert np.all(np.isfinite(l_e)) and l_e.max() < 2 * E_Z_STAR
    daq = realistic_run.report["daq"]
    assert daq["quantisation_bits"] == 16 and daq["latency_samples"] == 1
    assert daq["process"]["lsb_volts"]["e_z"] == 20.0 / 2**16
    assert not daq["process"]["saturated"]


def test_10_khz_pace_is_reported_by_the_run_and_checked_against_its_own_record(
        realistic_run: Any, build_dir: Path, tmp_path: Path,
        record_property: Any) -> None:
    """The run's own timing, checked against the per-step lateness it recorded.

    Then: 10 kHz held, or the highest rate held found by halving it (3 s runs). On a
    machine that itself loses more than 5 % of the wall time to stalls (measured here
    with a spinning loop: a loaded 2-core VM loses 10 % in stalls of up to 100 ms), no
    rate can be held, and the test says so and skips that part instead of failing.
    """
    timing = realistic_run.report["timing"]
    data = _columns(realistic_run.output_dir)
    lateness = data["plant.lateness"]
    assert timing["paced_steps"] == len(lateness) == 100001
    for q, key in ((50, "p50"), (99, "p99")):
        truth = float(np.percentile(lateness, q, method="inverted_cdf"))
        assert timing["lateness_s"][key] == pytest.approx(truth, abs=1.01e-7)
    assert timing["lateness_s"]["max"] == pytest.approx(lateness.max(), abs=1e-12)
    # The first steps (the policy's warm-up) are not counted late: the first calls are slow.
    grace = DeadlinePolicy().warmup
    assert timing["late_steps"] == int(np.count_nonzero(lateness[grace:] > 1e-4))
    # The achieved rate is steps over the paced wall time, which the run's wall time bounds.
    assert timing["achieved_rate_hz"] >= 1e5 / realistic_run.status.wall_time_s
    results = {"10000": _pace(timing)}
    held, rate, factor = _held(timing), 1e4, 1.0
    while not held and factor > 0.2:
        factor /= 2
        rate = 1e4 * factor
        run = run_hil(build_dir / "scenario1.ssp", HilOptions(
            sim=SimOptions(real_time_factor=factor, watchdog=0.0),
            loops=HilLoops(hardware_closes_z=True),
            stop_time=3.0 * factor, output_dir=tmp_path / f"rate{rate:.0f}", images=False,
            quiet=True, **RELAXED))
        held = _held(run.report["timing"])
        results[f"{rate:.0f}"] = _pace(run.report["timing"])
    record_property("hil_pace", json.dumps(results))
    print(f"\nHIL pace per rate (Hz): {json.dumps(results)}")
    if not held:
        # The run itself keeps two processes spinning (master and virtual DAQ): a load
        # above the core count plus one means other work competed for the cores.
        load = os.getloadavg()[0]
        if load > (os.cpu_count() or 1) + 1.0:
            pytest.skip(f"load average {load:.1f} on {os.cpu_count()} cores: other work "
                        f"competes with the paced run; measured: {json.dumps(results)}")
        stalls = machine_stalls(1.0)
        if stalls["fraction"] > 0.05:
            pytest.skip(f"this machine loses {100 * stalls['fraction']:.0f} % of the wall time "
                        f"to stalls (longest {1e3 * stalls['max_s']:.0f} ms): no rate can be "
                        f"held here; measured: {json.dumps(results)}")
    assert held, f"not even {rate:.0f} Hz was held: {results}"
    print(f"highest rate held: {rate:.0f} Hz")


def _held(timing: dict[str, Any]) -> bool:
    """At most 1 % of the steps started late (p99 lateness within one period)."""
    return timing["late_steps"] <= 0.01 * timing["paced_steps"]


def _pace(timing: dict[str, Any]) -> dict[str, Any]:
    steps = timing["paced_steps"]
    return {"achieved_hz": round(timing["achieved_rate_hz"], 1),
            "late_step_fraction": round(timing["late_steps"] / steps, 5),
            "deadline_miss_fraction": round(timing["deadline_misses"] / steps, 5),
            "skipped_periods": timing["skipped_periods"],
            "lateness_p50_us": round(1e6 * timing["lateness_s"]["p50"], 1),
            "lateness_p99_us": round(1e6 * timing["lateness_s"]["p99"], 1),
            "busy_p50_us": round(1e6 * timing["busy_s"]["p50"], 1)}


def test_killing_the_virtual_daq_ends_the_run_with_the_data_kept(
        scenario1: Path, tmp_path: Path, recorded: list[SimDaq]) -> None:
    watcher = _when_steps(recorded, 5000, lambda: os.kill(recorded[0].pid, signal.SIGKILL))
    result = run_hil(scenario1, HilOptions(stop_time=5.0, output_dir=tmp_path, images=False,
                                           quiet=True, sim=NO_WATCHDOG, **RELAXED))
    watcher.join(5)
    status = result.status
    assert not status.ok
    assert status.error["component"] == "plant"
    assert f"virtual DAQ process (pid {recorded[0].pid}) was killed by SIGKILL" in status.reason
    assert 0.5 <= status.t_end < 5.0
    data = _columns(tmp_path)
    # Every step up to the one that found the process dead is on disk.
    assert data["time"][-1] == pytest.approx(status.t_end - 1e-4, abs=1.1e-4)
    assert len(data["time"]) == status.steps
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["ok"] is False and "SIGKILL" in summary["reason"]
    safe = summary["daq"]["safe_state"]
    assert safe["reached"] is False and "SIGKILL" in safe["reason"]


def test_an_error_in_a_component_ends_in_the_safe_state(
        scenario1: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    real_build = runner_module.build_run

    class FailingAfterHalfASecond:
        """The scan generator, called back from the kernel, failing at t = 0.5 s."""

        fmi_functions = None  # not an FMU to the kernel: it calls do_step below

        def __init__(self, inner: Any) -> None:
            self.inner = inner

        def __getattr__(self, name: str) -> Any:
            return getattr(self.inner, name)

        def do_step(self, t: float, h: float) -> None:
            if t >= 0.5:
                raise ComponentError("scan_generator", "injected failure")
            self.inner.do_step(t, h)

    def build_with_a_failing_scan_generator(*args: Any, **kwargs: Any) -> Any:
        run = real_build(*args, **kwargs)
        comps = run.execution.components
        comps["scan_generator"] = FailingAfterHalfASecond(comps["scan_generator"])
        return run

    monkeypatch.setattr(runner_module, "build_run", build_with_a_failing_scan_generator)
    result = run_hil(scenario1, HilOptions(stop_time=2.0, output_dir=tmp_path, images=False,
                                           sim=NO_WATCHDOG, **RELAXED,
                                           record=("xy_controller.u_x", "xy_controller.u_y")))
    status = result.status
    assert not status.ok and status.error["component"] == "scan_generator"
    assert status.t_end == pytest.approx(0.5)
    data = _columns(tmp_path)
    assert data["time"][-1] == pytest.approx(0.5)
    safe = result.report["daq"]["safe_state"]
    assert safe["reached"]
    # Z retracted; X and Y held at the last commands the master wrote (recorded).
    assert safe["outputs"]["u_z"] == -5000.0
    assert safe["outputs"]["u_x"] == data["xy_controller.u_x"][-1]
    assert safe["outputs"]["u_y"] == data["xy_controller.u_y"][-1]
    err = capsys.readouterr().err
    assert "safe state reached: u_x = " in err and "u_z = -5000" in err


def test_ctrl_c_reaches_the_safe_state_and_keeps_the_data(
        scenario1: Path, tmp_path: Path, recorded: list[SimDaq]) -> None:
    watcher = _when_steps(recorded, 3000, lambda: os.kill(os.getpid(), signal.SIGINT))
    # Images on: the results after an interruption are those of cosim run.
    result = run_hil(scenario1, HilOptions(stop_time=8.0, output_dir=tmp_path, quiet=True,
                                           sim=NO_WATCHDOG, **RELAXED))
    watcher.join(5)
    assert list(tmp_path.glob("*.png")), "the images were not written"
    assert result.status.reason == "interrupted"
    assert result.report["daq"]["safe_state"]["reached"]
    assert result.report["daq"]["safe_state"]["outputs"]["u_z"] == -5000.0
    data = _columns(tmp_path)
    # Stopped at the boundary of step k = steps: the points 0 .. k - 1 are all on disk.
    assert len(data["time"]) == result.status.steps > 0
    assert data["time"][-1] == pytest.approx(result.status.t_end - 1e-4)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["reason"] == "interrupted" and summary["timing"]["paced_steps"] > 0


def test_stop_policy_stops_after_k_misses_in_a_row(scenario1: Path, tmp_path: Path) -> None:
    # 200x real time: a 0.5 us period no Python loop can keep, so every step is late.
    result = run_hil(scenario1, HilOptions(
        sim=SimOptions(real_time_factor=200.0, watchdog=0.0),
        policy=DeadlinePolicy(stop_after=5, warmup=20),
        stop_time=1.0, output_dir=tmp_path, images=False, quiet=True, **RELAXED))
    status = result.status
    assert not status.ok and status.error["component"] == "plant"
    assert "deadline misses in a row (policy: stop after 5 in a row" in status.reason
    assert 20 <= status.steps <= 30
    assert result.report["timing"]["deadline_misses"] >= 5
    assert result.report["daq"]["safe_state"]["reached"]


def test_hardware_closing_z_runs_without_the_z_controller(scenario1: Path,
                                                         tmp_path: Path) -> None:
    """The AFM's own Z loop (here: the Z controller FMU inside the virtual DAQ) gives the
    same regulation as the master's: the loop is the same, only where it runs differs."""
    ideal = HilOptions(sim=SimOptions(deadline=math.inf), stop_time=1.0, images=False,
                       quiet=True, **RELAXED)
    run_hil(scenario1, HilOptions(**{**ideal.__dict__, "output_dir": tmp_path / "m"}))
    afm = run_hil(scenario1, HilOptions(**{**ideal.__dict__, "output_dir": tmp_path / "a",
                                           "loops": HilLoops(hardware_closes_z=True)}))
    assert afm.status.ok and "z_controller" not in [c.name for c in
                                                     afm.plan.scenario.components]
    assert afm.report["daq"]["plant"].endswith("with Z closed inside by ZControllerFmu.fmu")
    assert "u_z" not in afm.report["daq"]["safe_state"]["outputs"]
    a = _columns(tmp_path / "a")
    m = _columns(tmp_path / "m")
    assert _rms_rel(a["e_z"], m["e_z"]) < 1e-9


class TestCommandLine:
    def test_bad_noise_is_refused_with_what_was_expected(self, scenario1: Path,
                                                         capsys: Any) -> None:
        assert main(["hil", str(scenario1), "--noise", "loud"]) == 2
        assert "--noise 'loud': expected RMS volts (e.g. 0.001) or SIGNAL=RMS" in \
            capsys.readouterr().err

    def test_virtual_daq_options_are_refused_for_real_hardware(self, scenario1: Path,
                                                                capsys: Any) -> None:
        assert main(["hil", str(scenario1), "--daq", "nidaqmx", "--latency", "2",
                     "--noise", "0.001"]) == 2
        assert "--noise, --latency: only for the virtual DAQ (--daq sim)" in \
            capsys.readouterr().err

    def test_an_unknown_plant_models_scenario_is_refused_up_front(self, scenario1: Path,
                                                                  capsys: Any) -> None:
        assert main(["hil", str(scenario1), "--sim-plant", "models:foo"]) == 2
        assert "--sim-plant models:foo: plant_models scenario must be one of scenario_one, " \
            "scenario_two, raster_comparison, not 'foo'" in capsys.readouterr().err

    def test_nidaqmx_needs_a_channel_map(self, scenario1: Path, capsys: Any) -> None:
        assert main(["hil", str(scenario1), "--daq", "nidaqmx"]) == 2
        assert "--daq nidaqmx needs --channels FILE" in capsys.readouterr().err

    def test_a_bad_channel_map_is_named(self, scenario1: Path, tmp_path: Path,
                                        capsys: Any) -> None:
        bad = tmp_path / "bad.toml"
        bad.write_text('[[input]]\nsignal = "p_x"\nchannel = "a"\nunit = "um"\n')
        assert main(["hil", str(scenario1), "--channels", str(bad)]) == 2
        assert "bad.toml: [[input]] entry 1 (signal 'p_x'): 'range' must be" in \
            capsys.readouterr().err

    def test_nidaqmx_without_the_driver_fails_clearly(self, scenario1: Path, tmp_path: Path,
                                                      capsys: Any) -> None:
        pytest.importorskip("nidaqmx")
        examples = Path(runner_module.__file__).parent / "examples"
        code = main(["hil", str(scenario1), "--daq", "nidaqmx", "--channels",
                     str(examples / "channels_nidaq.toml"), "--hardware-closes-z",
                     "--zero-unmeasured", "grad_x", "--stop-time", "0.01", "--no-images",
                     "--output-dir", str(tmp_path)])
        out = capsys.readouterr()
        if code == 0:
            pytest.skip("NI-DAQmx and a device are present")
        assert code == 2  # the DAQ cannot be opened: refused before the first step
        assert "component 'plant'" in out.out + out.err
        assert "NI-DAQmx" in out.out + out.err


def test_help_lists_the_hil_options(capsys: Any) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["hil", "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    for option in ("--daq {sim,nidaqmx}", "--channels FILE", "--hardware-closes-z",
                   "--quantisation-bits N", "--noise RMS|SIGNAL=RMS", "--latency N",
                   "--deadline-policy {continue,stop}", "--stop-time", "--scans",
                   "--sim-plant SOURCE", "--zero-unmeasured SIGNAL"):
        assert option in text, option


@pytest.mark.slow
def test_rate_sweep_reports_what_each_rate_achieved(build_dir: Path) -> None:
    """``python -m cosim_master.hil.bench``'s sweep: 10 s of wall time per rate."""
    from cosim_master.hil.bench import rate_sweep

    rows = rate_sweep(build_dir / "scenario1.ssp", [10000, 5000, 2500, 1000], seconds=10)
    print("\n" + "\n".join(json.dumps(r) for r in rows))
    for row in rows:
        period = 1.0 / row["rate_hz"]
        # The pacer never runs ahead of the clock, whatever the load.
        assert row["achieved_hz"] <= row["rate_hz"] * 1.001
        # The wall time between the first and the last step is the schedule: one period
        # per step or skipped period, plus at most the last step's lateness.
        span = (row["paced_steps"] - 1) / row["achieved_hz"]
        scheduled = (row["paced_steps"] - 1 + row["skipped_periods"]) * period
        assert scheduled - 1e-6 <= span <= scheduled + 1e-6 * row["lateness_max_us"] + 1e-6
