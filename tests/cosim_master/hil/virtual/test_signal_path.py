"""The virtual DAQ's signal path, in-process: quantisation, noise, latency, late commands."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim_master.hil.channels import ChannelSpec, default_channel_map, parse_channel_map
from cosim_master.hil.virtual.plants import ModelPlantSource, make_plant
from cosim_master.hil.virtual.signal_path import Converter, VirtualDaq

SPEC = ChannelSpec(signal="p_z", direction="input", channel="x", low=-10.0, high=10.0,
                   scale=25.0, offset=3.0, unit="nm")


class TestConverter:
    @settings(max_examples=300, deadline=None)
    @given(value=st.floats(-240.0, 240.0), bits=st.integers(4, 20))
    def test_quantisation_error_is_at_most_half_an_lsb_inside_the_range(self, value: float,
                                                                        bits: int) -> None:
        conv = Converter(SPEC, bits)
        lsb_signal = conv.lsb * SPEC.scale  # one code in nm
        out = conv(value)
        # Analytic bound: round to nearest, codes 0 .. 2**bits - 1 over [low, high).
        if SPEC.to_volts(value) <= SPEC.high - conv.lsb / 2:
            assert abs(out - value) <= lsb_signal / 2 * (1 + 1e-9)
        # Every output is a code: an integer number of lsb above the low end.
        code = (SPEC.to_volts(out) - SPEC.low) / conv.lsb
        assert code == pytest.approx(round(code), abs=1e-6)
        assert 0 <= round(code) <= 2**bits - 1

    def test_lsb_of_a_16_bit_channel(self) -> None:
        assert Converter(SPEC, 16).lsb == 20.0 / 65536

    def test_saturates_at_the_range_and_counts(self) -> None:
        conv = Converter(SPEC)
        assert conv(1e6) == SPEC.from_volts(10.0)
        assert conv(-1e6) == SPEC.from_volts(-10.0)
        assert conv(100.0) == 100.0  # ideal inside the range
        assert conv.saturated == 2

    def test_noise_is_added_at_the_terminal_in_volts(self) -> None:
        assert Converter(SPEC)(3.0, 0.1) == pytest.approx(3.0 + 25.0 * 0.1)


class _Integrator:
    """A plant whose output is the sum of its past inputs: y_{k+1} = y_k + u_k."""

    inputs = ("u_x",)
    outputs = ("p_x",)

    def __init__(self) -> None:
        self.y = 0.0
        self.seen: list[float] = []

    def start(self) -> None:
        pass

    def read(self) -> list[float]:
        return [self.y]

    def step(self, u: list[float], h: float) -> None:
        self.seen.append(u[0])
        self.y += u[0]

    def end(self) -> None:
        pass


MAP = parse_channel_map("""
[[input]]
signal = "p_x"
channel = "a"
range = [-1000.0, 1000.0]
unit = "um"
[[output]]
signal = "u_x"
channel = "b"
range = [-10.0, 10.0]
unit = "V"
initial = 0.5
safe = -2.0
""")


def _run(daq: VirtualDaq, commands: list[float], late: set[int] = frozenset()) -> None:
    sample = np.zeros(1)
    daq.start(sample)
    for k, u in enumerate(commands):
        daq.step([u], k in late, sample)


class TestVirtualDaq:
    def test_latency_shifts_the_commands_by_whole_samples(self) -> None:
        commands = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
        for latency in (0, 1, 3):
            plant = _Integrator()
            _run(VirtualDaq(plant, MAP, 1e-4, latency=latency), commands)
            # The plant sees the 'initial' value until the first command arrives.
            assert plant.seen == [0.5] * latency + commands[:len(commands) - latency]

    def test_a_late_command_is_held_one_step_then_applied(self) -> None:
        plant = _Integrator()
        daq = VirtualDaq(plant, MAP, 1e-4)
        _run(daq, [1.0, 2.0, 3.0, 4.0, 5.0], late={1, 2})
        # Steps 1 and 2 late: each still sees the previous register (1.0, then 2.0).
        assert plant.seen == [1.0, 1.0, 2.0, 4.0, 5.0]
        assert daq.late_steps == 2

    def test_safe_state_sets_numeric_safe_values_and_holds_the_rest(self) -> None:
        plant = _Integrator()
        cmap = replace(MAP, outputs=(*MAP.outputs, replace(
            MAP.outputs[0], signal="u_y", safe=None)))
        daq = VirtualDaq(plant, cmap, 1e-4)
        daq.dac[1] = 1.5
        assert daq.safe_state() == {"u_x": -2.0, "u_y": 1.5}

    def test_noise_has_the_requested_rms_and_is_reproducible(self) -> None:
        cmap = replace(MAP, inputs=(replace(MAP.inputs[0], noise=0.3),))
        samples = []
        for _ in range(2):
            daq = VirtualDaq(_Integrator(), cmap, 1e-4, noise_volts=0.4, seed=7)
            out = np.zeros(1)
            daq.start(out)
            values = []
            for _ in range(20000):
                daq.step([0.0], False, out)
                values.append(out[0])
            samples.append(np.array(values))
        # Independent sources add in quadrature: sqrt(0.3^2 + 0.4^2) = 0.5 (scale 1).
        assert samples[0].std() == pytest.approx(0.5, rel=0.03)
        assert abs(samples[0].mean()) < 0.02
        np.testing.assert_array_equal(samples[0], samples[1])

    def test_ideal_path_passes_the_plant_outputs_through(self) -> None:
        cmap = default_channel_map()
        written = [c.signal for c in cmap.outputs]
        plant = make_plant(ModelPlantSource(), cmap.input_signals, written, 1e-4)
        twin = make_plant(ModelPlantSource(), cmap.input_signals, written, 1e-4)
        daq = VirtualDaq(plant, cmap, 1e-4)
        sample = np.zeros(len(cmap.inputs))
        daq.start(sample)
        twin.start()
        u = [1.0, -0.5, 100.0]
        for _ in range(200):
            daq.step(u, False, sample)
            twin.step(u, 1e-4)
            np.testing.assert_allclose(sample, twin.read(), rtol=1e-14, atol=1e-12)

    def test_rejects_negative_latency(self) -> None:
        with pytest.raises(ValueError, match="latency must be >= 0"):
            VirtualDaq(_Integrator(), MAP, 1e-4, latency=-1)


def test_model_plant_rejects_unknown_signals() -> None:
    with pytest.raises(ValueError, match=r"no output\(s\) \['amplitude'\]"):
        make_plant(ModelPlantSource(), ["amplitude"], ["u_x"], 1e-4)
    with pytest.raises(ValueError, match=r"no input\(s\) \['u_z'\].*Z is closed inside"):
        make_plant(ModelPlantSource(closes_z=True), ["p_x"], ["u_x", "u_z"], 1e-4)
