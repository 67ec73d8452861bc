"""The nidaqmx backend, through nidaqmx's own objects on a recording interpreter.

No NI-DAQmx driver and no device are needed: ``fake_ni`` replaces only the layer that
would call the C library, so these tests check the calls (and the real enum values) that
would reach NI-DAQmx. The ``hil``-marked test at the end needs a real device.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim_master.hil.channels import load_channel_map, parse_channel_map
from cosim_master.hil.driver import DaqError

nidaqmx = pytest.importorskip("nidaqmx")
from nidaqmx.constants import (  # noqa: E402
    AcquisitionType,
    Edge,
    SampleTimingType,
    TerminalConfiguration,
    UnitsPreScaled,
    VoltageUnits,
    WatchdogAOExpirState,
)

from cosim_master.hil.nidaq import NidaqDriver  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[2] / "cosim_master" / "hil" / "examples"
H = 1e-4


@pytest.fixture
def cmap():
    return load_channel_map(EXAMPLES / "channels_nidaq.toml")


def test_channels_scales_and_hardware_timed_single_point(fake_ni, cmap) -> None:
    interp, cfun = fake_ni
    driver = NidaqDriver(cmap, H)
    driver.open()
    # One custom linear scale per channel: signal = scale * V + offset, from volts.
    scales = {args[0]: args[1:] for args in interp.named("create_lin_scale")}
    assert scales == {
        "cosim_hil_p_x": (0.5, 0.0, UnitsPreScaled.VOLTS.value, "um"),
        "cosim_hil_p_y": (0.5, 0.0, UnitsPreScaled.VOLTS.value, "um"),
        "cosim_hil_p_z": (25.0, 0.0, UnitsPreScaled.VOLTS.value, "nm"),
        "cosim_hil_e_z": (100.0, 0.0, UnitsPreScaled.VOLTS.value, "nm"),
        "cosim_hil_u_x": (1.0, 0.0, UnitsPreScaled.VOLTS.value, "V"),
        "cosim_hil_u_y": (1.0, 0.0, UnitsPreScaled.VOLTS.value, "V"),
        "cosim_hil_z_retract": (1.0, 0.0, UnitsPreScaled.VOLTS.value, "V"),
    }
    # AI channels: limits in the signal's unit (range [-1, 1] V at 100 nm/V for e_z).
    ai = [args[1:] for args in interp.named("create_ai_voltage_chan")]
    assert ai[3] == ("Dev1/ai3", "e_z", TerminalConfiguration.DIFF.value, -100.0, 100.0,
                     VoltageUnits.FROM_CUSTOM_SCALE.value, "cosim_hil_e_z")
    assert [a[0] for a in ai] == ["Dev1/ai0", "Dev1/ai1", "Dev1/ai2", "Dev1/ai3"]
    ao = [args[1:] for args in interp.named("create_ao_voltage_chan")]
    assert ao == [
        ("Dev1/ao0", "u_x", -10.0, 10.0, VoltageUnits.FROM_CUSTOM_SCALE.value,
         "cosim_hil_u_x"),
        ("Dev1/ao1", "u_y", -10.0, 10.0, VoltageUnits.FROM_CUSTOM_SCALE.value,
         "cosim_hil_u_y"),
        ("Dev1/ao2", "z_retract", 0.0, 5.0, VoltageUnits.FROM_CUSTOM_SCALE.value,
         "cosim_hil_z_retract"),
    ]
    # Both tasks hardware-timed single point at 1/h; AO on the AI task's sample clock.
    timing = [args[1:] for args in interp.named("cfg_samp_clk_timing")]
    assert timing[0][:4] == (1e4, "", Edge.RISING.value,
                             AcquisitionType.HW_TIMED_SINGLE_POINT.value)
    assert timing[1][:4] == (1e4, "/Dev1/ai/SampleClock", Edge.RISING.value,
                             AcquisitionType.HW_TIMED_SINGLE_POINT.value)
    # Late samples become warnings on both tasks (the deadline policy decides).
    assert [n for n, _ in cfun.calls] == ["DAQmxSetRealTimeConvLateErrorsToWarnings"] * 2
    # The initial outputs are written before the start: u_x = u_y = 0, retract 0.
    first = interp.named("write_analog_f64")[0]
    np.testing.assert_array_equal(first[-1], [0.0, 0.0, 0.0])
    assert first[2] is False  # auto_start off


def test_watchdog_expires_to_the_numeric_safe_values_in_volts(fake_ni, cmap) -> None:
    interp, _ = fake_ni
    NidaqDriver(cmap, H).open()
    (device, _name, timeout), = [a for a in interp.named("create_watchdog_timer_task_ex")]
    assert (device, timeout) == ("Dev1", 0.05)
    (_, channels, states, types), = interp.named("cfg_watchdog_ao_expir_states")
    assert channels == "Dev1/ao0:2"  # nidaqmx's own flattening of the three channels
    np.testing.assert_array_equal(states, [0.0, 0.0, 5.0])
    assert types.tolist() == [WatchdogAOExpirState.NO_CHANGE.value,
                              WatchdogAOExpirState.NO_CHANGE.value,
                              WatchdogAOExpirState.VOLTAGE.value]


def test_a_step_waits_for_the_clock_reads_and_writes_in_signal_units(fake_ni, cmap) -> None:
    interp, cfun = fake_ni
    driver = NidaqDriver(cmap, H)
    driver.open()
    driver.start()
    # Handles: AI task 1, AO task 2, watchdog 3. The AO task starts before the AI task
    # whose sample clock it waits for, the watchdog first of all.
    starts = [a[0] for n, a in interp.calls if n == "start_task"]
    assert starts == ["handle3", "handle2", "handle1"]
    interp.sample = np.array([1.0, -2.0, 30.0, 4.0])
    cfun.late = [False, True, True, False]
    out = np.zeros(4)
    runs = []
    for k in range(4):
        driver.pacer(k)
        driver.read(out)
        driver.write(np.array([0.5 * k, -0.25 * k]))
        runs.append(driver.consecutive_misses)
    np.testing.assert_array_equal(out, [1.0, -2.0, 30.0, 4.0])
    assert driver.deadline_misses == 2 and runs == [0, 1, 2, 0]
    waits = [args for n, args in cfun.calls if n == "DAQmxWaitForNextSampleClock"]
    assert len(waits) == 4 and waits[0][1].value == 1.0  # timeout in s
    # The constant retract line rides along with every write.
    np.testing.assert_array_equal(interp.named("write_analog_f64")[-1][-1], [1.5, -0.75, 0.0])


def test_safe_state_writes_safe_values_holds_the_rest_then_stops(fake_ni, cmap) -> None:
    interp, _ = fake_ni
    driver = NidaqDriver(cmap, H)
    driver.open()
    driver.start()
    driver.write(np.array([1.25, -0.5]))
    safe = driver.safe_state()
    assert safe == {"reached": True, "outputs": {"u_x": 1.25, "u_y": -0.5, "z_retract": 5.0}}
    np.testing.assert_array_equal(interp.named("write_analog_f64")[-1][-1], [1.25, -0.5, 5.0])
    assert interp.calls[-1][0] == "stop_task"
    driver.close()
    # AI, AO, and the watchdog last: it guards the outputs until the very end.
    assert interp.named("clear_task") == [("handle1",), ("handle2",), ("handle3",)]


def test_safe_state_before_the_clock_runs_is_output_on_demand(fake_ni, cmap) -> None:
    # Opened, never started (or the input clock failed to start): a hardware-timed
    # output task would never generate the write; it is switched to on-demand first.
    interp, _ = fake_ni
    driver = NidaqDriver(cmap, H)
    driver.open()
    before = len(interp.calls)
    safe = driver.safe_state()
    assert safe == {"reached": True, "outputs": {"u_x": 0.0, "u_y": 0.0, "z_retract": 5.0}}
    after = [(n, a) for n, a in interp.calls[before:]
             if n in ("stop_task", "set_timing_attribute_int32", "start_task",
                      "write_analog_f64")]
    assert [n for n, _ in after] == ["stop_task", "set_timing_attribute_int32", "start_task",
                                     "write_analog_f64", "stop_task"]
    assert after[1][1] == ("handle2", 0x1347, SampleTimingType.ON_DEMAND.value)
    assert after[2][1] == ("handle2",)  # the AO task (handle 2) started on demand
    np.testing.assert_array_equal(after[3][1][-1], [0.0, 0.0, 5.0])


def test_a_failed_safe_state_lets_the_watchdog_expire_before_clearing_it(
        fake_ni, cmap, monkeypatch) -> None:
    interp, _ = fake_ni
    driver = NidaqDriver(cmap, H)
    driver.open()
    driver.start()

    def broken(*args):
        raise RuntimeError("device gone")

    interp.write_analog_f64 = broken
    assert driver.safe_state()["reached"] is False
    monkeypatch.setattr("cosim_master.hil.nidaq.time.sleep",
                        lambda s: interp.calls.append(("sleep", (s,))))
    driver.close()
    tail = [(n, a) for n, a in interp.calls if n in ("sleep", "clear_task", "reset_timer")]
    # The watchdog (handle 3) is cleared only after a sleep past its 50 ms timeout.
    assert [n for n, _ in tail] == ["clear_task", "clear_task", "sleep", "clear_task"]
    assert tail[2][1][0] >= 0.05 and tail[3][1] == ("handle3",)
    assert driver.report()["watchdog_left_to_expire"] is True


def test_a_safe_state_reached_clears_the_watchdog_at_once(fake_ni, cmap, monkeypatch) -> None:
    interp, _ = fake_ni
    driver = NidaqDriver(cmap, H)
    driver.open()
    driver.start()
    assert driver.safe_state()["reached"]
    monkeypatch.setattr("cosim_master.hil.nidaq.time.sleep",
                        lambda s: interp.calls.append(("sleep", (s,))))
    driver.close()
    assert interp.named("sleep") == []
    assert driver.report()["watchdog_left_to_expire"] is False


def test_without_outputs_a_step_writes_nothing(fake_ni) -> None:
    # A map without [[output]] (or whose only output the hardware's Z loop took over).
    interp, _ = fake_ni
    only_inputs = parse_channel_map('[[input]]\nsignal = "e_z"\nchannel = "Dev1/ai0"\n'
                                    'range = [-1, 1]\nunit = "nm"\nscale = 100.0\n',
                                    "in.toml")
    driver = NidaqDriver(only_inputs, H)
    driver.open()
    driver.start()
    out = np.zeros(1)
    interp.sample = np.array([0.25])
    for k in range(3):
        driver.pacer(k)
        driver.read(out)
        driver.write(np.zeros(0))
    assert out[0] == 0.25 and interp.named("write_analog_f64") == []
    assert driver.safe_state()["reached"]
    driver.close()


def test_truth_channels_are_refused() -> None:
    cmap = parse_channel_map('[[input]]\nsignal = "grad_x"\nchannel = "x"\n'
                             'range = [-1, 1]\nunit = "nm/um"\ntruth = true\n', "t.toml")
    with pytest.raises(DaqError, match=r"t\.toml: \['grad_x'\] are simulation-only truths"):
        NidaqDriver(cmap, H)


def test_without_the_driver_the_error_says_so(cmap) -> None:
    # The real nidaqmx package, no NI-DAQmx on this machine: a clear DaqError at open.
    names: list[str] = []
    try:
        names = list(nidaqmx.system.System.local().devices.device_names)
    except Exception:
        pass
    if names:
        pytest.skip("NI-DAQmx is installed here")
    with pytest.raises(DaqError, match=r"nidaqmx: configuring .*channels_nidaq\.toml failed: "
                       r".*NI-DAQmx"):
        NidaqDriver(cmap, H).open()


@pytest.mark.hil
def test_real_device_loopback_round_trip(ni_device: str, tmp_path: Path) -> None:
    """On real hardware: AO0 wired to AI0, 1000 steps at 10 kHz, the value comes back.

    Needs ``Dev/ao0 -> Dev/ai0`` wired. Never run by the project (no device).
    """
    path = tmp_path / "loop.toml"
    path.write_text(f"""
[daq]
device = "{ni_device}"
[[input]]
signal = "y"
channel = "{ni_device}/ai0"
range = [-10.0, 10.0]
unit = "V"
terminal = "RSE"
[[output]]
signal = "u"
channel = "{ni_device}/ao0"
range = [-10.0, 10.0]
unit = "V"
safe = 0.0
""", encoding="utf-8")
    driver = NidaqDriver(load_channel_map(path), H)
    driver.open()
    try:
        driver.start()
        out = np.zeros(1)
        for k in range(1000):
            driver.pacer(k)
            driver.read(out)
            driver.write(np.array([1.0]))
        assert out[0] == pytest.approx(1.0, abs=0.01)
        assert driver.safe_state()["reached"]
    finally:
        driver.close()


def test_software_timed_fallback_configures_no_clock(fake_ni, cmap) -> None:
    interp, cfun = fake_ni
    driver = NidaqDriver(cmap, H, hardware_timed=False)
    driver.open()
    driver.start()
    assert interp.named("cfg_samp_clk_timing") == [] and cfun.calls == []
    interp.sample = np.zeros(4)
    out = np.zeros(4)
    for k in range(3):
        driver.pacer(k)  # the wall clock, not the device
        driver.read(out)
        driver.write(np.array([0.1, 0.2]))
    # Initial outputs at the start, then one write per step.
    assert len(interp.named("write_analog_f64")) == 4
    assert driver.report()["timing"] == "on demand, paced by the wall clock"
