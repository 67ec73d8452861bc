"""The backends ``--daq`` names: one list, the channel map each defaults to, its driver."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from cosim_master.errors import ScenarioError
from cosim_master.hil.backends import (
    DAQ_BACKENDS,
    VIRTUAL_BACKENDS,
    channel_map_for,
    make_driver,
)
from cosim_master.hil.channels import default_channel_map
from cosim_master.hil.command import add_hil_arguments
from cosim_master.hil.loops import plan_hil
from cosim_master.hil.session import HilOptions
from cosim_master.hil.virtual.inprocess_driver import InProcessDaq
from cosim_master.hil.virtual.process_driver import SimDaq
from cosim_master.ssp_loader import load


def test_the_command_line_offers_exactly_the_backends() -> None:
    parser = argparse.ArgumentParser()
    add_hil_arguments(parser)
    daq = next(a for a in parser._actions if "--daq" in a.option_strings)
    assert tuple(daq.choices) == DAQ_BACKENDS and daq.default == "sim"
    assert set(VIRTUAL_BACKENDS) < set(DAQ_BACKENDS)


@pytest.mark.parametrize("daq", VIRTUAL_BACKENDS)
def test_the_virtual_backends_default_to_the_built_in_map(daq: str) -> None:
    assert channel_map_for(daq, None) == default_channel_map()


def test_a_real_daq_needs_a_map() -> None:
    with pytest.raises(ScenarioError, match="--daq nidaqmx needs --channels FILE"):
        channel_map_for("nidaqmx", None)


@pytest.mark.parametrize(("daq", "driver"), [("sim", SimDaq), ("sim-inprocess", InProcessDaq)],
                         ids=["own process", "in process"])
def test_each_virtual_backend_makes_its_driver(scenario1: Path, daq: str,
                                               driver: type) -> None:
    scenario = load(scenario1)
    plan = plan_hil(scenario, default_channel_map(), backend=daq)
    made = make_driver(HilOptions(daq=daq), plan, scenario, 1e-4)  # not opened: no process
    assert type(made) is driver and made.backend == daq
    assert made.plant is not None and made.plant.describe() == "plant FMU AfmPlantFmu.fmu"


def test_an_unknown_backend_is_named_with_those_there_are() -> None:
    with pytest.raises(ScenarioError, match="--daq must be one of sim, sim-inprocess, "
                       "nidaqmx, not 'ni'"):
        make_driver(HilOptions(daq="ni"), None, None, 1e-4)  # type: ignore[arg-type]
