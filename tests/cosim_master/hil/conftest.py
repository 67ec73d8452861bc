"""Fixtures of the HIL tests: built scenarios, a reference ``cosim run``, NI stand-ins.

``@pytest.mark.hil`` tests need a real NI-DAQmx device; they are skipped, saying why,
when the ``nidaqmx`` package, the NI-DAQmx driver or a device is missing.
"""

from __future__ import annotations

import ctypes
import inspect
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np
import pytest


def _ni_devices() -> tuple[list[str], str]:
    """Names of the NI devices present, and why there are none."""
    try:
        import nidaqmx.system
    except ImportError:
        return [], "the nidaqmx package is not installed"
    try:
        names = list(nidaqmx.system.System.local().devices.device_names)
    except Exception as exc:  # DaqNotFoundError without the driver
        return [], f"no NI-DAQmx driver: {type(exc).__name__}"
    return names, "" if names else "NI-DAQmx finds no device"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    # Not item.keywords: that holds the folder name "hil" for every test here.
    marked = [item for item in items if item.get_closest_marker("hil") is not None]
    if not marked:
        return
    names, why = _ni_devices()
    if names:
        return
    skip = pytest.mark.skip(reason=f"needs real DAQ hardware: {why}")
    for item in marked:
        item.add_marker(skip)


@pytest.fixture(scope="session")
def ni_device() -> str:
    """The first NI device (the ``hil`` tests only run when there is one)."""
    names, why = _ni_devices()
    if not names:
        pytest.skip(f"needs real DAQ hardware: {why}")
    return names[0]


@pytest.fixture(scope="session")
def scenario1(build_dir: Path) -> Path:
    """``scenario1.ssp`` of ``fmus.build``."""
    return build_dir / "scenario1.ssp"


class StandInRefusal(AssertionError):
    """The backend made a call the NI stand-in does not know, or with arguments NI-DAQmx's
    interpreter would not take."""


def _interface() -> Any:
    from nidaqmx._base_interpreter import BaseInterpreter

    return BaseInterpreter


class FakeInterpreter:
    """Stands in for nidaqmx's C-library interpreter: a small device behind NI-DAQmx's API.

    nidaqmx's own ``Task``, channel collections, ``Timing``, ``Scale``, stream readers
    and writers run unchanged on top of it, so the test sees exactly the calls (and enum
    values) that would reach NI-DAQmx. It is strict and physical:

    - only the calls the backend makes are answered, each with its arguments bound to the
      signature of nidaqmx's abstract interpreter; anything else is refused
      (:class:`StandInRefusal`, also kept in :attr:`refused` in case the backend swallows
      it, and checked when the fixture ends);
    - reads and writes go through the channels' custom linear scales: a test sets the
      voltage at an input terminal (:attr:`terminal_volts`) and reads signal units; a
      write puts ``(signal - intercept) / slope`` volts on the output terminal
      (:attr:`output_volts`);
    - :attr:`status` queues DAQmx status codes per call: a negative code raises the
      DaqError nidaqmx raises, a positive one the DaqWarning it warns, through nidaqmx's
      own ``check_for_error``.
    """

    _KNOWN = ("create_task", "get_task_attribute_string", "create_lin_scale",
              "create_ai_voltage_chan", "create_ao_voltage_chan",
              "internal_get_last_created_chan", "cfg_samp_clk_timing", "write_analog_f64",
              "read_analog_f64", "create_watchdog_timer_task_ex",
              "cfg_watchdog_ao_expir_states", "control_watchdog_task", "start_task",
              "stop_task", "clear_task", "set_timing_attribute_int32", "get_error_string")

    def __init__(self) -> None:
        self.calls: list[tuple[str, tuple[Any, ...]]] = []
        self.refused: list[str] = []
        self.status: dict[str, list[int]] = {}
        self.terminal_volts: dict[str, float] = {}
        self.output_volts: dict[str, float] = {}
        self.scales: dict[str, tuple[float, float]] = {}
        self.tasks: dict[str, dict[str, Any]] = {}
        self._handles = 0
        self._last_channel = ""

    # -- strictness ------------------------------------------------------------------------
    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        self.refused.append(name)
        raise StandInRefusal(f"the backend called {name}, which it is not known to make; "
                             "add it to the NI stand-in with what NI-DAQmx does")

    def __getattribute__(self, name: str) -> Any:
        attr = object.__getattribute__(self, name)
        if name in FakeInterpreter._KNOWN:
            return object.__getattribute__(self, "_checked")(name, attr)
        return attr

    def _checked(self, name: str, method: Any) -> Any:
        signature = inspect.signature(getattr(_interface(), name))

        def call(*args: Any, **kwargs: Any) -> Any:
            try:
                signature.bind(None, *args, **kwargs)
            except TypeError as exc:
                self.refused.append(f"{name}{args}")
                raise StandInRefusal(f"{name}{args}: {exc}") from None
            self.calls.append((name, args))
            return method(*args, **kwargs)

        return call

    def _finish(self, name: str, **counts: Any) -> None:
        """Return the next queued status of ``name`` the way NI-DAQmx's interpreter does."""
        from nidaqmx._library_interpreter import LibraryInterpreter

        queue = self.status.get(name)
        code = queue.pop(0) if queue else 0
        if code:
            self.last_code = code
            LibraryInterpreter.check_for_error(self, code, **counts)

    def get_error_string(self, error_code: int) -> str:
        from nidaqmx.error_codes import DAQmxErrors, DAQmxWarnings

        table = DAQmxErrors if error_code < 0 else DAQmxWarnings
        try:
            return f"{table(error_code).name} (stand-in)"
        except ValueError:
            return f"status {error_code} (stand-in)"

    def get_extended_error_info(self) -> str:  # not in the abstract interface
        return self.get_error_string(self.last_code)

    def named(self, name: str) -> list[tuple[Any, ...]]:
        """Arguments of every call of ``name``."""
        return [args for n, args in self.calls if n == name]

    # -- tasks and channels ----------------------------------------------------------------
    def create_task(self, session_name: str) -> tuple[str, bool]:
        self._handles += 1
        handle = f"handle{self._handles}"
        self.tasks[handle] = {"name": session_name or f"task{self._handles}", "channels": [],
                              "running": False, "timing": None, "cleared": False}
        self._finish("create_task")
        return handle, True

    def create_watchdog_timer_task_ex(self, device_name: str, session_name: str,
                                      timeout: float) -> tuple[str, bool]:
        handle, made = self.create_task(session_name)
        self.tasks[handle]["watchdog"] = {"device": device_name, "timeout": timeout}
        return handle, made

    def _task(self, task: Any) -> dict[str, Any]:
        info = self.tasks.get(task)
        if info is None or info["cleared"]:
            self.refused.append(f"task {task!r}")
            raise StandInRefusal(f"{task!r} is not a live task handle")
        return info

    def get_task_attribute_string(self, task: Any, attribute: int) -> str:
        info = self._task(task)
        if attribute == 0x1276:  # DAQmx_Task_Name
            return info["name"]
        if attribute == 0x1273:  # DAQmx_Task_Channels
            return ", ".join(c["name"] for c in info["channels"])
        self.refused.append(f"get_task_attribute_string {attribute:#x}")
        raise StandInRefusal(f"task attribute {attribute:#x} is not one the backend reads")

    def create_lin_scale(self, name: str, slope: float, y_intercept: float,
                         pre_scaled_units: int, scaled_units: str) -> None:
        from nidaqmx.constants import UnitsPreScaled

        assert pre_scaled_units == UnitsPreScaled.VOLTS.value, pre_scaled_units
        assert slope != 0, f"scale {name}: slope 0"
        self.scales[name] = (slope, y_intercept)
        self._finish("create_lin_scale")

    def _add_channel(self, task: Any, physical: str, name: str, kind: str, low: float,
                     high: float, units: int, scale: str) -> None:
        from nidaqmx.constants import VoltageUnits

        info = self._task(task)
        assert units == VoltageUnits.FROM_CUSTOM_SCALE.value and scale in self.scales, \
            (physical, units, scale)
        info["channels"].append({"physical": physical.strip().lower(), "name": name,
                                 "kind": kind, "scale": scale, "range": (low, high)})
        self._last_channel = name

    def create_ai_voltage_chan(self, task: Any, physical_channel: str,
                               name_to_assign_to_channel: str, terminal_config: int,
                               min_val: float, max_val: float, units: int,
                               custom_scale_name: str) -> None:
        self._add_channel(task, physical_channel, name_to_assign_to_channel, "ai", min_val,
                          max_val, units, custom_scale_name)
        self._finish("create_ai_voltage_chan")

    def create_ao_voltage_chan(self, task: Any, physical_channel: str,
                               name_to_assign_to_channel: str, min_val: float,
                               max_val: float, units: int, custom_scale_name: str) -> None:
        self._add_channel(task, physical_channel, name_to_assign_to_channel, "ao", min_val,
                          max_val, units, custom_scale_name)
        self._finish("create_ao_voltage_chan")

    def internal_get_last_created_chan(self) -> str:
        return self._last_channel

    def cfg_samp_clk_timing(self, task: Any, rate: float, source: str, active_edge: int,
                            sample_mode: int, samps_per_chan: int) -> None:
        self._task(task)["timing"] = (rate, source, active_edge, sample_mode)
        self._finish("cfg_samp_clk_timing")

    def set_timing_attribute_int32(self, task: Any, attribute: int, value: int) -> None:
        self._task(task)["timing_attribute"] = (attribute, value)
        self._finish("set_timing_attribute_int32")

    def cfg_watchdog_ao_expir_states(self, task: Any, channel_names: str,
                                     expir_state_array: Any, output_type_array: Any) -> None:
        self._task(task)["expiration"] = (channel_names, list(expir_state_array),
                                          list(output_type_array))
        self._finish("cfg_watchdog_ao_expir_states")

    def control_watchdog_task(self, task: Any, action: int) -> None:
        assert "watchdog" in self._task(task), f"{task} is not a watchdog task"
        self._finish("control_watchdog_task")

    def start_task(self, task: Any) -> None:
        self._task(task)["running"] = True
        self._finish("start_task")

    def stop_task(self, task: Any) -> None:
        self._task(task)["running"] = False
        self._finish("stop_task")

    def clear_task(self, task: Any) -> None:
        self._task(task)["cleared"] = True
        self._finish("clear_task")

    # -- samples -----------------------------------------------------------------------------
    def read_analog_f64(self, task: Any, num_samps_per_chan: int, timeout: float,
                        fill_mode: int, read_array: np.ndarray) -> tuple[np.ndarray, int]:
        info = self._task(task)
        channels = [c for c in info["channels"] if c["kind"] == "ai"]
        assert num_samps_per_chan == 1 and read_array.size == len(channels), \
            (num_samps_per_chan, read_array.shape, len(channels))
        for i, c in enumerate(channels):
            slope, intercept = self.scales[c["scale"]]
            read_array[i] = slope * self.terminal_volts.get(c["physical"], 0.0) + intercept
        self._finish("read_analog_f64", samps_per_chan_read=1)
        return read_array, 1

    def write_analog_f64(self, task: Any, num_samps_per_chan: int, auto_start: bool,
                         timeout: float, data_layout: int, write_array: np.ndarray) -> int:
        info = self._task(task)
        channels = [c for c in info["channels"] if c["kind"] == "ao"]
        assert num_samps_per_chan == 1 and write_array.size == len(channels), \
            (num_samps_per_chan, write_array.shape, len(channels))
        for value, c in zip(write_array.tolist(), channels, strict=True):
            slope, intercept = self.scales[c["scale"]]
            low, high = c["range"]
            assert low <= value <= high, f"{c['name']} = {value} outside [{low}, {high}]"
            self.output_volts[c["physical"]] = (value - intercept) / slope
        self._finish("write_analog_f64", samps_per_chan_written=1)
        return 1


class FakeCFunctions:
    """The two DAQmx real-time C functions nidaqmx does not wrap: recorded, strict, with
    queued status codes (:attr:`codes`) and isLate flags (:attr:`late`)."""

    _KNOWN = ("DAQmxSetRealTimeConvLateErrorsToWarnings", "DAQmxWaitForNextSampleClock")

    def __init__(self, interpreter: FakeInterpreter) -> None:
        self.interpreter = interpreter
        self.calls: list[tuple[str, tuple[Any, ...]]] = []
        self.late: list[bool] = []
        self.codes: dict[str, list[int]] = {}

    def __call__(self, name: str) -> Any:
        if name not in self._KNOWN:
            self.interpreter.refused.append(name)
            raise StandInRefusal(f"the backend looked up the C function {name}, which it is "
                                 "not known to call")

        def fn(*args: Any) -> int:
            self.calls.append((name, args))
            self.interpreter._task(args[0])  # a live task handle first
            if name == "DAQmxWaitForNextSampleClock":
                assert len(args) == 3 and isinstance(args[1], ctypes.c_double), args
                flag = ctypes.cast(args[2], ctypes.POINTER(ctypes.c_uint32))
                flag.contents.value = int(self.late.pop(0)) if self.late else 0
            else:
                assert len(args) == 2 and isinstance(args[1], ctypes.c_uint32), args
            queue = self.codes.get(name)
            return queue.pop(0) if queue else 0

        return fn


@pytest.fixture
def fake_ni() -> Iterator[tuple[FakeInterpreter, FakeCFunctions]]:
    """nidaqmx running on the NI stand-in (no driver, no device needed).

    At the end, no call the stand-in does not know may have been made (even one the
    backend caught and turned into its own error).
    """
    pytest.importorskip("nidaqmx")
    import nidaqmx.utils

    interpreter = FakeInterpreter()
    c_functions = FakeCFunctions(interpreter)
    with mock.patch.object(nidaqmx.utils, "_select_interpreter",
                           lambda *a, **k: interpreter), \
            mock.patch("cosim_master.hil.nidaq._c_function", c_functions):
        yield interpreter, c_functions
    assert not interpreter.refused, f"calls refused by the NI stand-in: {interpreter.refused}"
