"""The master's stepping loop, on mock components with analytic results.

Every test runs twice: with the compiled kernel (the mock components are called back from
it) and with the Python loop.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim_master.observers.base import Observer, RunInfo, RunStatus
from cosim_master.options import RunOptions
from cosim_master.scan_run import ScanRun
from cosim_master.scenario import (
    ComponentSpec,
    ConnectionSpec,
    ExperimentSpec,
    Scenario,
    SignalRef,
)
from tests.cosim_master.mock_component import MockComponent

H = 1e-3
KERNEL = "compiled"


@pytest.fixture(autouse=True, params=["compiled", "python"])
def kernel(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    monkeypatch.setattr(sys.modules[__name__], "KERNEL", request.param)
    return request.param


def opts(**kwargs: object) -> RunOptions:
    return RunOptions(kernel=KERNEL, **kwargs)  # type: ignore[arg-type]


class Recorder(Observer):
    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []
        self.info: RunInfo | None = None
        self.status: RunStatus | None = None

    def simulation_initialized(self, info: RunInfo) -> None:
        self.info = info

    def block_complete(self, block: np.ndarray) -> None:
        self.rows.append(block.copy())

    def finished(self, status: RunStatus) -> None:
        self.status = status

    def table(self) -> np.ndarray:
        return np.concatenate(self.rows)


def adapter(eps: float = 0.5, eps_of_tau=None) -> MockComponent:
    def out(s, i):
        e = eps if eps_of_tau is None else eps_of_tau(s["tau"])
        return {"tau": s["tau"], "eps": e}

    def step(s, i, t, h):
        s["tau"] += out(s, i)["eps"] * h

    return MockComponent("adapter", inputs=["y"], outputs=["tau", "eps"], state={"tau": 0.0},
                         out=out, step=step)


def scan(tau_end: float = 1.0) -> MockComponent:
    return MockComponent("scan", inputs=["tau"], outputs=["r", "tau_end"],
                         out=lambda s, i: {"r": 2.0 * i["tau"], "tau_end": tau_end},
                         feedthrough=["r"])


def integrator(fail_at: float | None = None, nan_at: float | None = None) -> MockComponent:
    def out(s, i):
        return {"y": math.nan if nan_at is not None and s["t"] >= nan_at else s["y"]}

    def step(s, i, t, h):
        if fail_at is not None and t >= fail_at - 1e-12:
            raise RuntimeError("boom")
        s["y"] += i["r"] * h
        s["t"] = t + h

    return MockComponent("integrator", inputs=["r"], outputs=["y"], state={"y": 0.0, "t": 0.0},
                         out=out, step=step)


def system(*components: MockComponent, tau_end_role: bool = True) -> Scenario:
    cons = (ConnectionSpec("adapter", "tau", "scan", "tau"),
            ConnectionSpec("scan", "r", "integrator", "r"),
            ConnectionSpec("integrator", "y", "adapter", "y"))
    signals = {"tau": SignalRef("adapter", "tau"), "eps": SignalRef("adapter", "eps")}
    if tau_end_role:
        signals["tau_end"] = SignalRef("scan", "tau_end")
    return Scenario("mock", Path("mock.ssp"),
                    tuple(ComponentSpec(c.name, Path(c.name)) for c in components), cons,
                    ExperimentSpec(0.0, None, H), signals)


def run(options: RunOptions | None = None, *, tmp_path: Path, comps=None,
        observers=None, **kw) -> tuple[RunStatus, Recorder, dict]:
    comps = comps or [adapter(), scan(), integrator()]
    ex = ScanRun(system(*comps, **kw), {c.name: c for c in comps}, options or opts(),
                   tmp_path)
    rec = Recorder()
    status = ex.run([rec, *(observers or [])])
    return status, rec, {c.name: c for c in comps}


def test_gauss_seidel_gives_the_sampled_data_solution(tmp_path: Path) -> None:
    status, rec, comps = run(tmp_path=tmp_path)
    # tau_k = 0.5 k h, r_k = 2 tau_k (same point), y_k = sum_{j<k} r_j h = 0.5 h^2 k (k - 1)
    k, tau = 0, 0.0
    while tau < 1.0:  # the same float accumulation as the adapter's
        tau += 0.5 * H
        k += 1
    assert status.ok and status.reason == "scan complete"
    assert status.steps == k
    assert comps["integrator"].state["y"] == pytest.approx(0.5 * H * H * k * (k - 1), rel=1e-12)
    assert all(c.ended for c in comps.values())
    table = rec.table()
    assert table.shape[0] == k + 1  # t_0 ... t_k, the end point included
    np.testing.assert_allclose(table[:, 0], H * np.arange(k + 1), rtol=0, atol=1e-12)
    assert rec.info.names[:3] == ("time", "tau", "eps")


def test_jacobi_delays_the_feedthrough_by_one_step(tmp_path: Path) -> None:
    status, _, comps = run(opts(mode="jacobi"), tmp_path=tmp_path)
    k = status.steps
    # r_j = 2 tau_{j-1}: y_k = sum_{j=1}^{k-1} (j - 1) h^2 = 0.5 h^2 (k - 1)(k - 2)
    assert comps["integrator"].state["y"] == pytest.approx(0.5 * H * H * (k - 1) * (k - 2),
                                                           rel=1e-12)


def test_record_every_keeps_the_last_row(tmp_path: Path) -> None:
    status, rec, _ = run(opts(record_every=7), tmp_path=tmp_path)
    table = rec.table()
    assert table.shape[0] == status.steps // 7 + 1 + (status.steps % 7 != 0)
    assert table[-1, 0] == pytest.approx(status.t_end)
    assert table[-1, 1] >= 1.0


def test_several_scans_run_k_times_longer(tmp_path: Path) -> None:
    status, rec, _ = run(opts(scans=3), tmp_path=tmp_path)
    assert status.tau_end == pytest.approx(3.0)
    assert rec.info.tau_end == pytest.approx(3.0)


def test_stop_time_ends_the_run_early(tmp_path: Path) -> None:
    status, _, _ = run(opts(stop_time=0.25), tmp_path=tmp_path)
    assert status.ok and status.reason == "stop time reached"
    assert status.steps == 250
    assert status.t_end == pytest.approx(0.25)


def test_tau_uniform_mode_advances_tau_by_a_fixed_amount(tmp_path: Path) -> None:
    comps = [adapter(eps_of_tau=lambda tau: 0.5 + 0.25 * math.sin(7.0 * tau)), scan(),
             integrator()]
    status, rec, _ = run(opts(tau_step=1e-3), tmp_path=tmp_path, comps=comps)
    tau = rec.table()[:, 1]
    np.testing.assert_allclose(np.diff(tau), 1e-3, rtol=1e-9)
    assert status.steps == 1000
    dt = np.diff(rec.table()[:, 0])
    np.testing.assert_allclose(dt, 1e-3 / rec.table()[:-1, 2], rtol=1e-12)


def test_a_failing_component_ends_the_run_with_its_name_and_time(tmp_path: Path) -> None:
    comps = [adapter(), scan(), integrator(fail_at=0.1)]
    status, rec, comps_ = run(tmp_path=tmp_path, comps=comps)
    assert not status.ok
    assert status.error["component"] == "integrator"
    assert "boom" in status.error["message"]
    assert status.error["t"] == pytest.approx(0.1)
    assert status.error["tau"] == pytest.approx(0.05)
    assert rec.status is status
    assert rec.table().shape[0] == 101  # everything up to the failing step was delivered
    assert all(c.ended for c in comps_.values())


def test_a_nan_output_is_caught_and_named(tmp_path: Path) -> None:
    comps = [adapter(), scan(), integrator(nan_at=0.05)]
    status, rec, _ = run(tmp_path=tmp_path, comps=comps)
    assert not status.ok
    assert status.error["component"] == "integrator"
    assert status.error["variable"] == "y"
    assert status.error["t"] == pytest.approx(0.05)
    assert rec.table().shape[0] == 50


def test_an_observer_that_raises_is_detached_and_the_run_goes_on(tmp_path: Path,
                                                                 capsys) -> None:
    class Broken(Observer):
        calls = 0

        def block_complete(self, block: np.ndarray) -> None:
            self.calls += 1
            raise OSError("disk full")

        def finished(self, status: RunStatus) -> None:
            raise AssertionError("a detached observer is not finished")

    broken = Broken()
    status, rec, _ = run(opts(block_rows=100), tmp_path=tmp_path, observers=[broken])
    assert status.ok
    assert rec.status is status
    assert len(rec.rows) > 1 and broken.calls == 1  # detached after its first failure
    err = capsys.readouterr().err
    assert "observer Broken failed in block_complete and is detached: disk full" in err


def test_a_run_without_an_end_is_refused(tmp_path: Path) -> None:
    from cosim_master.errors import ScenarioError

    with pytest.raises(ScenarioError, match="cannot tell when the run ends"):
        run(tmp_path=tmp_path, tau_end_role=False)


def test_a_scan_length_of_nan_is_refused_before_the_observers_start(tmp_path: Path) -> None:
    """Known once initialised, before the first step: a refusal, no observer started."""
    from cosim_master.errors import ScenarioError

    comps = [adapter(), scan(math.nan), integrator()]
    rec = Recorder()
    with pytest.raises(ScenarioError, match="cannot tell when the run ends"):
        ScanRun(system(*comps), {c.name: c for c in comps}, opts(), tmp_path).run([rec])
    assert rec.info is None and rec.status is None
    assert all(c.ended for c in comps)


def test_any_exception_after_the_observers_started_gives_a_failed_status(
        tmp_path: Path) -> None:
    def out(s, i):
        if s["y"] > 1e-3:
            raise KeyError("bug")
        return {"y": s["y"]}

    integ = MockComponent("integrator", inputs=["r"], outputs=["y"], state={"y": 0.0},
                          out=out, step=lambda s, i, t, h: s.update(y=s["y"] + i["r"] * h))
    status, rec, comps = run(tmp_path=tmp_path, comps=[adapter(), scan(), integ])
    assert not status.ok and status.reason == "KeyError: 'bug'"
    assert status.steps > 0 and status.t_end == pytest.approx(status.steps * H)
    assert rec.status is status and rec.table().shape[0] == status.steps
    assert all(c.ended for c in comps.values())


@pytest.mark.parametrize(("options", "words"), [
    ({"tau_step": -1.0}, "--tau-step must be a finite time > 0 s, not -1.0"),
    ({"tau_step": 0.0}, "--tau-step must be a finite time > 0 s, not 0.0"),
    ({"tau_step": math.inf}, "--tau-step must be a finite time > 0 s, not inf"),
    ({"step_size": 0.0}, "--step-size must be a finite time > 0 s, not 0.0"),
    ({"step_size": -1.0}, "--step-size must be a finite time > 0 s, not -1.0"),
    ({"step_size": math.inf}, "--step-size must be a finite time > 0 s, not inf"),
    ({"step_size": math.nan}, "--step-size must be a finite time > 0 s, not nan"),
    ({"stop_time": math.nan}, "--stop-time must be a finite time in s, not nan"),
    ({"stop_time": -math.inf}, "--stop-time must be a finite time in s, not -inf"),
    ({"stop_time": -1.0}, "--stop-time = -1 s is not after the start time 0 s"),
    ({"stop_time": 0.0}, "--stop-time = 0 s is not after the start time 0 s"),
    ({"scans": 0}, "--scans 0 runs until the stop time: give --stop-time"),
    ({"scans": -1}, "--scans must be an integer >= 0, not -1"),
    ({"record_every": 0}, "--record-every must be an integer >= 1, not 0"),
], ids=lambda v: str(v) if isinstance(v, dict) else None)
def test_bad_options_are_refused_before_any_observer_starts(
        tmp_path: Path, options: dict, words: str) -> None:
    from cosim_master.errors import ScenarioError

    comps = [adapter(), scan(), integrator()]
    with pytest.raises(ScenarioError, match=re.escape(words)):
        ScanRun(system(*comps), {c.name: c for c in comps}, opts(**options), tmp_path)
    assert not tmp_path.joinpath("summary.json").exists()


def test_tau_uniform_stepping_needs_variable_step_components(tmp_path: Path) -> None:
    from cosim_master.errors import ScenarioError

    comps = [adapter(), scan(), integrator()]
    comps[2].can_handle_variable_step = False
    with pytest.raises(ScenarioError, match="'integrator' cannot handle a variable"):
        ScanRun(system(*comps), {c.name: c for c in comps}, opts(tau_step=1e-3),
                  tmp_path)


def test_scans_0_runs_to_the_stop_time_with_no_scan_length(tmp_path: Path) -> None:
    status, rec, _ = run(opts(scans=0, stop_time=0.5),
                         tmp_path=tmp_path, comps=[adapter(), scan(0.1), integrator()])
    assert status.ok and status.reason == "stop time reached" and status.steps == 500
    assert math.isnan(rec.info.tau_end) and not rec.info.tau_end_known
    assert status.tau_end > 0.1  # past one scan length: nothing ends or bins on it


def test_a_repeated_record_gives_one_column(tmp_path: Path) -> None:
    status, rec, _ = run(opts(record=("integrator.y", "scan.r", "integrator.y")),
                         tmp_path=tmp_path)
    assert status.ok
    assert rec.info.names[-2:] == ("integrator.y", "scan.r")


def test_tau_uniform_stepping_ends_on_the_stop_time(tmp_path: Path) -> None:
    # eps = 0.5: h = 2e-3 would step past the stop time 1e-3
    status, rec, _ = run(opts(tau_step=1e-3, stop_time=1e-3), tmp_path=tmp_path)
    assert status.ok and status.reason == "stop time reached"
    assert status.t_end == 1e-3 and status.steps == 1
    assert rec.table()[-1, 0] == 1e-3


@pytest.mark.parametrize("eps", [0.0, -0.5])
def test_tau_uniform_stepping_refuses_eps_at_or_below_zero(tmp_path: Path,
                                                           eps: float) -> None:
    status, rec, _ = run(opts(tau_step=1e-3), tmp_path=tmp_path,
                         comps=[adapter(eps), scan(), integrator()])
    assert not status.ok and status.steps == 0
    assert status.error["component"] == "adapter" and status.error["variable"] == "eps"
    assert status.error["t"] == 0.0 and status.error["tau"] == 0.0
    assert "needs eps > 0" in status.reason and rec.status is status


def test_a_component_failing_to_start_is_a_refusal_at_the_start_time(tmp_path: Path) -> None:
    """Before the first step a failure is bad input: raised, no observer started, all ended."""
    from dataclasses import replace

    from cosim_master.errors import ComponentError

    class FailsAtStart(MockComponent):
        def start(self) -> None:
            raise ComponentError(self.name, "refused")

    comps = [adapter(), scan(), FailsAtStart("integrator", inputs=["r"], outputs=["y"],
                                             out=lambda s, i: {"y": 0.0})]
    sc = replace(system(*comps), experiment=ExperimentSpec(2.5, None, H))
    rec = Recorder()
    with pytest.raises(ComponentError) as caught:
        ScanRun(sc, {c.name: c for c in comps}, opts(), tmp_path).run([rec])
    assert caught.value.component == "integrator" and caught.value.t == 2.5
    assert str(caught.value) == "component 'integrator' at t = 2.5 s: refused"
    assert rec.info is None and rec.status is None
    assert all(c.ended for c in comps)


def test_the_rate_limit_refuses_a_nan_eps_max(tmp_path: Path) -> None:
    from dataclasses import replace

    from cosim_master.errors import ScenarioError

    comps = [adapter(), scan(), integrator()]
    sc = system(*comps)
    sc = replace(sc, signals={**sc.signals, "eps_max": SignalRef("adapter", "eps_max"),
                              "eps_bar": SignalRef("xy", "eps_bar")})
    ex = ScanRun(sc, {c.name: c for c in comps}, opts(), tmp_path)
    ex.supervisor.check_rate_limit({"eps_max": 0.1, "eps_bar": 0.2})
    for eps_max in (0.2, math.nan):
        with pytest.raises(ScenarioError, match="is not below the stability limit"):
            ex.supervisor.check_rate_limit({"eps_max": eps_max, "eps_bar": 0.2})


def _bare(*components: MockComponent, cons: tuple[ConnectionSpec, ...],
          tau: SignalRef) -> Scenario:
    return Scenario("mock", Path("mock.ssp"),
                    tuple(ComponentSpec(c.name, Path(c.name)) for c in components), cons,
                    ExperimentSpec(0.0, None, H), {"tau": tau})


def _counter() -> MockComponent:
    """State-only: x = tau = the number of steps taken."""
    return MockComponent("s", outputs=["x", "tau"], state={"n": 0.0},
                         out=lambda s, i: {"x": s["n"], "tau": s["n"]},
                         step=lambda s, i, t, h: s.update(n=s["n"] + 1))


def _seen(name: str, inputs: list[str], out) -> tuple[MockComponent, list[float]]:
    """A feedthrough component that records the w it steps with."""
    seen: list[float] = []
    comp = MockComponent(name, inputs=inputs, outputs=["z" if name == "b" else "y"],
                         out=out, step=lambda s, i, t, h: seen.append(i.get("w", math.nan)),
                         feedthrough=["z" if name == "b" else "y"])
    return comp, seen


@pytest.mark.parametrize("cycle", [False, True])
def test_an_input_without_feedthrough_steps_with_the_current_value(
        tmp_path: Path, cycle: bool) -> None:
    """b's z depends on v only; b also takes w = a.y. b must step with a.y of this point."""
    b, seen = _seen("b", ["v", "w"], lambda s, i: {"z": i["v"]})
    b.output_dependencies = lambda: {"z": ("v",)}
    a, _ = _seen("a", ["u"], lambda s, i: {"y": i["u"]})
    s_ = _counter()
    # cycle: a takes b.z (a -> b -> a through the non-feedthrough w); else a takes s.x
    cons = (ConnectionSpec("s", "x", "b", "v"), ConnectionSpec("a", "y", "b", "w"),
            ConnectionSpec("b" if cycle else "s", "z" if cycle else "x", "a", "u"))
    ex = ScanRun(_bare(b, a, s_, cons=cons, tau=SignalRef("s", "tau")),
                   {c.name: c for c in (b, a, s_)}, opts(stop_time=5 * H), tmp_path)
    status = ex.run([])
    assert status.ok and status.steps == 5
    assert ex.execution.algorithm.plan.jacobi_breaks == ()
    assert seen == [0.0, 1.0, 2.0, 3.0, 4.0]


def test_a_nan_is_blamed_on_the_component_read_first(tmp_path: Path) -> None:
    """a's NaN reaches b within the point; the bus lists b first, the blame goes to a."""
    b = MockComponent("b", inputs=["v"], outputs=["z"], out=lambda s, i: {"z": 2 * i["v"]},
                      feedthrough=["z"])
    a = MockComponent("a", outputs=["y", "tau"], state={"n": 0.0},
                      out=lambda s, i: {"y": math.nan if s["n"] >= 3 else s["n"],
                                        "tau": 0.5 * s["n"]},
                      step=lambda s, i, t, h: s.update(n=s["n"] + 1))
    cons = (ConnectionSpec("a", "y", "b", "v"),)
    ex = ScanRun(_bare(b, a, cons=cons, tau=SignalRef("a", "tau")),
                   {"b": b, "a": a}, opts(stop_time=1.0, record=("b.z",)), tmp_path)
    assert ex.execution.algorithm.slot[("b", "z")] < ex.execution.algorithm.slot[("a", "y")]
    status = ex.run([])
    assert not status.ok
    assert status.error["component"] == "a" and status.error["variable"] == "y"
    assert status.error["t"] == pytest.approx(3 * H)
    assert status.error["tau"] == 1.5  # this point's tau, not the previous one


def test_ctrl_c_stops_at_a_step_boundary_and_keeps_the_rows(tmp_path: Path) -> None:
    """SIGINT during a run ends it as 'interrupted' between steps, never inside a component."""
    import os
    import signal

    def step(s, i, t, h):
        s["y"] += i["r"] * h
        if abs(t - 0.2) < 1e-9:
            os.kill(os.getpid(), signal.SIGINT)

    integ = MockComponent("integrator", inputs=["r"], outputs=["y"], state={"y": 0.0},
                          out=lambda s, i: {"y": s["y"]}, step=step)
    before = signal.getsignal(signal.SIGINT)  # SIG_IGN in a background job
    status, rec, comps = run(tmp_path=tmp_path, comps=[adapter(), scan(), integ])
    assert not status.ok and status.reason == "interrupted"
    assert status.steps == 201  # the step that saw the signal finished; the next one did not
    assert rec.table().shape[0] == 201  # t_0 ... t_200
    assert all(c.ended for c in comps.values())
    assert signal.getsignal(signal.SIGINT) is before  # the handler of before the run


def test_the_files_stop_time_does_not_cut_a_scan_short(tmp_path: Path) -> None:
    """The SSD's stop time bounds tools that do not know tau; the master stops on tau."""
    from dataclasses import replace

    comps = [adapter(), scan(), integrator()]
    sc = replace(system(*comps), experiment=ExperimentSpec(0.0, 0.1, H))
    status = ScanRun(sc, {c.name: c for c in comps}, opts(), tmp_path).run([])
    assert status.ok and status.reason == "scan complete"
    assert status.tau_end >= 1.0 and status.t_end > 1.9
    # without a scan length the file's stop time ends the run
    comps = [adapter(), scan(), integrator()]
    sc = replace(system(*comps, tau_end_role=False), experiment=ExperimentSpec(0.0, 0.1, H))
    status = ScanRun(sc, {c.name: c for c in comps}, opts(), tmp_path).run([])
    assert status.reason == "stop time reached" and status.t_end == pytest.approx(0.1)
