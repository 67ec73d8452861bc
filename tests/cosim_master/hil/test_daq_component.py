"""The DAQ component in the master's loop, on a fake driver and mock components."""

from __future__ import annotations

import os
import signal
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cosim_master.errors import ComponentError, ScenarioError
from cosim_master.hil.channels import parse_channel_map
from cosim_master.hil.daq_component import DaqComponent, DeadlinePolicy
from cosim_master.hil.driver import DaqDriver, DaqError
from cosim_master.observers.base import Observer, RunStatus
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

CMAP = parse_channel_map("""
[[input]]
signal = "p"
channel = "ai0"
range = [-10.0, 10.0]
unit = "um"
[[output]]
signal = "u"
channel = "ao0"
range = [-10.0, 10.0]
unit = "V"
safe = -1.0
[[output]]
signal = "retract"
channel = "ao1"
range = [0.0, 5.0]
unit = "V"
constant = 0.0
safe = 5.0
""", "test.toml")


class FakePacer:
    def __init__(self) -> None:
        self.calls: list[int] = []
        self.last_lateness = 0.0

    def __call__(self, k: int) -> None:
        self.calls.append(k)
        self.last_lateness = 1e-6 * k

    def report(self) -> dict[str, Any]:
        return {}


class FakeDriver:
    """p_{k+1} = p_k + h u_k; misses reported from ``miss_from`` on; records the calls."""

    backend = "fake"

    def __init__(self, miss_from: int | None = None, fail_read_at: int | None = None,
                 interrupt_in_safe: bool = False) -> None:
        self.channel_map = CMAP
        self.written = ("u",)
        self.pacer = FakePacer()
        self.p = 0.0
        self.k = 0
        self.log: list[str] = []
        self.miss_from = miss_from
        self.fail_read_at = fail_read_at
        self.interrupt_in_safe = interrupt_in_safe

    @property
    def deadline_misses(self) -> int:
        return max(0, self.k - self.miss_from + 1) if self.miss_from is not None else 0

    @property
    def consecutive_misses(self) -> int:
        return self.deadline_misses

    def open(self) -> None:
        self.log.append("open")

    def start(self) -> None:
        self.log.append("start")

    def read(self, out: np.ndarray) -> None:
        if self.fail_read_at is not None and self.k >= self.fail_read_at:
            raise DaqError("device unplugged")
        out[0] = self.p

    def write(self, values: np.ndarray) -> None:
        self.p += H * float(values[0])
        self.k += 1

    def safe_state(self) -> dict[str, Any]:
        self.log.append("safe")
        if self.interrupt_in_safe:
            os.kill(os.getpid(), signal.SIGINT)  # a second Ctrl-C while making safe
        return {"reached": True, "outputs": {"u": -1.0, "retract": 5.0}}

    def close(self) -> None:
        self.log.append("close")

    def report(self) -> dict[str, Any]:
        return {}


def adapter() -> MockComponent:
    def step(s, i, t, h):
        s["tau"] += 0.5 * h

    return MockComponent("adapter", outputs=["tau", "eps", "tau_end"], state={"tau": 0.0},
                         out=lambda s, i: {"tau": s["tau"], "eps": 0.5, "tau_end": 0.5},
                         step=step)


def controller(fail_at: float | None = None) -> MockComponent:
    """u = 2 (1 - p): drives p to 1."""

    def step(s, i, t, h):
        if fail_at is not None and t >= fail_at - 1e-12:
            raise RuntimeError("controller crashed")
        s["u"] = 2.0 * (1.0 - i["p"])

    return MockComponent("controller", inputs=["p"], outputs=["u"], state={"u": 2.0},
                         out=lambda s, i: {"u": s["u"]}, step=step)


def mock_plant() -> MockComponent:
    def step(s, i, t, h):
        s["p"] += h * i["u"]

    return MockComponent("plant", inputs=["u"], outputs=["p"], state={"p": 0.0},
                         out=lambda s, i: {"p": s["p"]}, step=step)


def scenario() -> Scenario:
    cons = (ConnectionSpec("plant", "p", "controller", "p"),
            ConnectionSpec("controller", "u", "plant", "u"))
    return Scenario("loop", Path("loop.ssp"),
                    tuple(ComponentSpec(n, Path(n)) for n in ("adapter", "controller", "plant")),
                    cons, ExperimentSpec(0.0, None, H),
                    {"tau": SignalRef("adapter", "tau"), "eps": SignalRef("adapter", "eps"),
                     "tau_end": SignalRef("adapter", "tau_end")})


class Recorder(Observer):
    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []
        self.status: RunStatus | None = None

    def block_complete(self, block: np.ndarray) -> None:
        self.rows.append(block.copy())

    def finished(self, status: RunStatus) -> None:
        self.status = status

    def table(self) -> np.ndarray:
        return np.concatenate(self.rows)


def run(plant: Any, ctl: MockComponent | None = None, pacer: Any = None,
        tmp_path: Path = Path(".")) -> tuple[RunStatus, Recorder]:
    comps = {"adapter": adapter(), "controller": ctl or controller(), "plant": plant}
    options = RunOptions(record=("plant.p", "controller.u"), pacer=pacer)
    rec = Recorder()
    status = ScanRun(scenario(), comps, options, tmp_path).run([rec])
    return status, rec


def test_variables_are_the_channels_plus_the_timing_outputs() -> None:
    daq = DaqComponent("plant", FakeDriver(), H)
    assert {n: (v.causality, v.unit) for n, v in daq.variables.items()} == {
        "p": ("output", "um"), "u": ("input", "V"), "lateness": ("output", "s"),
        "deadline_misses": ("output", "1")}
    assert daq.output_dependencies() == {"p": (), "lateness": (), "deadline_misses": ()}
    assert isinstance(FakeDriver(), DaqDriver)


def test_in_the_loop_it_gives_what_the_plant_component_gives(tmp_path: Path) -> None:
    truth, rec_truth = run(mock_plant(), tmp_path=tmp_path)
    driver = FakeDriver()
    status, rec = run(DaqComponent("plant", driver, H), pacer=driver.pacer, tmp_path=tmp_path)
    assert status.ok and truth.ok and status.steps == truth.steps == 1000
    np.testing.assert_array_equal(rec.table(), rec_truth.table())
    # The pacer hook: called once per step, before it, with the step index.
    assert driver.pacer.calls == list(range(status.steps + 1))
    assert driver.log == ["open", "start", "safe", "close"]


def test_lateness_and_misses_are_recordable_outputs(tmp_path: Path) -> None:
    driver = FakeDriver()
    comps = {"adapter": adapter(), "controller": controller(),
             "plant": DaqComponent("plant", driver, H)}
    rec = Recorder()
    ScanRun(scenario(), comps, RunOptions(record=("plant.lateness",
                                                    "plant.deadline_misses"),
                                            pacer=driver.pacer), tmp_path).run([rec])
    table = rec.table()
    np.testing.assert_allclose(table[:, -2], 1e-6 * np.arange(len(table)))
    assert not table[:, -1].any()


def test_stop_policy_ends_the_run_in_the_safe_state(tmp_path: Path) -> None:
    driver = FakeDriver(miss_from=200)
    daq = DaqComponent("plant", driver, H, policy=DeadlinePolicy(stop_after=3, warmup=10))
    status, rec = run(daq, tmp_path=tmp_path)
    assert not status.ok
    assert status.error["component"] == "plant"
    assert "3 deadline misses in a row (policy: stop after 3 in a row" in status.reason
    # Misses from the command of step 200: at step 202's read the run has 3.
    assert status.steps == 202
    assert rec.table().shape[0] == 202
    assert driver.log[-2:] == ["safe", "close"]
    assert daq.safe_state == {"reached": True, "outputs": {"u": -1.0, "retract": 5.0}}


def test_misses_in_the_warm_up_do_not_count_towards_the_stop(tmp_path: Path) -> None:
    # Misses from step 8 on, warm-up 10 steps: at step 10's read the run is 3 long, but
    # only one of those misses is after the warm-up; the third after it is at step 12.
    driver = FakeDriver(miss_from=8)
    daq = DaqComponent("plant", driver, H, policy=DeadlinePolicy(stop_after=3, warmup=10))
    status, _ = run(daq, tmp_path=tmp_path)
    assert not status.ok and "3 deadline misses in a row" in status.reason
    assert status.steps == 12


def test_continue_policy_only_counts(tmp_path: Path) -> None:
    driver = FakeDriver(miss_from=200)
    status, _ = run(DaqComponent("plant", driver, H), tmp_path=tmp_path)
    # The master writes the inputs at every communication point, the last one too.
    assert status.ok and driver.k == status.steps + 1
    assert driver.deadline_misses == driver.k - 200 + 1


def test_an_error_elsewhere_still_reaches_the_safe_state(tmp_path: Path) -> None:
    driver = FakeDriver()
    daq = DaqComponent("plant", driver, H)
    status, rec = run(daq, ctl=controller(fail_at=0.1), tmp_path=tmp_path)
    assert not status.ok and status.error["component"] == "controller"
    assert driver.log == ["open", "start", "safe", "close"]
    assert daq.safe_state["reached"]
    assert rec.table().shape[0] == 101


def test_a_daq_error_is_a_component_error_naming_the_component(tmp_path: Path) -> None:
    driver = FakeDriver(fail_read_at=50)
    status, _ = run(DaqComponent("plant", driver, H), tmp_path=tmp_path)
    assert status.error["component"] == "plant"
    assert status.error["message"] == "device unplugged"
    assert driver.log[-2:] == ["safe", "close"]


def test_a_second_ctrl_c_does_not_cut_the_safe_state_off(tmp_path: Path) -> None:
    driver = FakeDriver(interrupt_in_safe=True)
    daq = DaqComponent("plant", driver, H)
    daq.setup(0.0, None)
    daq.end()  # the SIGINT raised inside safe_state is held off
    assert driver.log == ["open", "safe", "close"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_zero_outputs_are_exactly_zero(tmp_path: Path) -> None:
    daq = DaqComponent("plant", FakeDriver(), H, zero_outputs=("grad_x",),
                       units={"grad_x": "nm/um"})
    bus = np.full(3, 7.0)
    daq.bind(["p", "grad_x"], np.array([0, 1]), ["u"], np.array([2]), bus)
    daq.setup(0.0, None)
    daq.start()
    daq.read_outputs()
    assert bus[1] == 0.0 and daq.variables["grad_x"].unit == "nm/um"
    daq.end()


def test_a_unit_that_differs_from_the_plant_is_refused() -> None:
    with pytest.raises(ScenarioError, match=r"test\.toml: \[\[input\]\] signal 'p' has unit "
                       r"'um', but the plant it replaces declares 'nm'"):
        DaqComponent("plant", FakeDriver(), H, units={"p": "nm"})


def test_an_undriven_written_signal_is_refused() -> None:
    daq = DaqComponent("plant", FakeDriver(), H)
    with pytest.raises(ScenarioError, match=r"the DAQ writes \['u'\], but nothing"):
        daq.bind(["p"], np.array([0]), [], np.array([], dtype=np.intp), np.zeros(1))


def test_a_different_step_size_is_refused() -> None:
    daq = DaqComponent("plant", FakeDriver(), H)
    with pytest.raises(ComponentError, match=r"the DAQ's clock runs at a step of 0\.001 s"):
        daq.do_step(0.0, 2 * H)


def test_policy_is_checked() -> None:
    with pytest.raises(ValueError, match="stop after must be >= 1 miss"):
        DeadlinePolicy(stop_after=0)
