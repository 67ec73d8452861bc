"""Fitting the built scenarios to a channel map and to the loops the hardware closes."""

from __future__ import annotations

from pathlib import Path

import pytest

from cosim_master.errors import ScenarioError
from cosim_master.hil.channels import default_channel_map, load_channel_map
from cosim_master.hil.loops import HilLoops, plan_hil
from cosim_master.ssp_loader import load

EXAMPLES = Path(__file__).resolve().parents[3] / "cosim_master" / "hil" / "examples"


def test_the_sim_map_fits_scenario_one_as_it_is(scenario1: Path) -> None:
    sc = load(scenario1)
    plan = plan_hil(sc, default_channel_map())
    assert plan.scenario == sc
    assert plan.channel_map.output_signals == ("u_x", "u_y", "u_z")
    assert plan.plant_units["p_x"] == "um" and plan.plant_units["e_z"] == "nm"


def test_hardware_closing_z_leaves_the_z_controller_out(scenario1: Path) -> None:
    sc = load(scenario1)
    plan = plan_hil(sc, default_channel_map(), HilLoops(hardware_closes_z=True))
    names = [c.name for c in plan.scenario.components]
    assert "z_controller" not in names and len(names) == len(sc.components) - 1
    assert not [c for c in plan.scenario.connections
                if "z_controller" in (c.start_component, c.end_component)]
    assert "u_z" not in plan.channel_map  # not written
    assert [c.name for c in plan.removed] == ["z_controller"]
    assert plan.removed_parameters("z_controller")["z_gain"] == pytest.approx(7.14e3)
    assert plan.notes == ("the AFM closes Z: component 'z_controller' left out, "
                          "['u_z'] not written",)


def test_a_map_without_u_z_needs_the_afm_to_close_z(scenario1: Path) -> None:
    cmap = default_channel_map().without_outputs({"u_z"})
    with pytest.raises(ScenarioError, match=r"connection z_controller\.u_z -> plant\.u_z: "
                       r"the DAQ does not write 'u_z'.*or pass --hardware-closes-z"):
        plan_hil(load(scenario1), cmap)


def test_grad_x_is_refused_on_real_hardware_unless_zeroed(scenario1: Path) -> None:
    cmap = load_channel_map(EXAMPLES / "channels_nidaq.toml")
    loops = HilLoops(hardware_closes_z=True)
    with pytest.raises(ScenarioError, match=r"connection plant\.grad_x -> adapter\.grad_x: "
                       r"the DAQ does not read 'grad_x'.*no sensor measures this "
                       r"simulation-only truth.*--zero-unmeasured grad_x"):
        plan_hil(load(scenario1), cmap, loops, backend="nidaqmx")
    plan = plan_hil(load(scenario1), cmap, loops, zero_unmeasured=["grad_x"],
                    backend="nidaqmx")
    assert plan.zero_outputs == ("grad_x",)
    # The retract line is a constant: nothing has to drive it.
    assert plan.channel_map["z_retract"].constant == 0.0


def test_truth_channels_are_refused_on_real_hardware(scenario1: Path) -> None:
    with pytest.raises(ScenarioError, match=r"\['grad_x', 'height'\] are simulation-only "
                       "truths"):
        plan_hil(load(scenario1), default_channel_map(), backend="nidaqmx")


def test_zeroing_a_measured_signal_is_refused(scenario1: Path) -> None:
    with pytest.raises(ScenarioError, match=r"--zero-unmeasured p_x: .* reads p_x on "
                       r"SimDev/ai0; it is measured"):
        plan_hil(load(scenario1), default_channel_map(), zero_unmeasured=["p_x"])


def test_an_output_the_plant_does_not_have_is_refused(scenario1: Path, tmp_path: Path) -> None:
    text = (EXAMPLES / "channels_sim.toml").read_text(encoding="utf-8")
    path = tmp_path / "extra.toml"
    path.write_text(text + '\n[[output]]\nsignal = "u_w"\nchannel = "ao9"\nrange = [-1, 1]'
                    '\nunit = "V"\n', encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"extra\.toml: the DAQ would write \['u_w'\], "
                       "but nothing in scenario1.ssp drives them"):
        plan_hil(load(scenario1), load_channel_map(path))
