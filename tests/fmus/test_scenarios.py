"""The scenario definitions: derived values, and agreement with plant_models' scenarios."""

from __future__ import annotations

import math
import warnings

import pytest

from es_controller_fmu import ExtremumSeekingAdapter
from fmus.scenarios import (
    EPS_MAX_FRACTION,
    FIXED_RATES,
    SCENARIOS,
    ScenarioDef,
    adapter_parameters,
    scenario,
)
from plant_models.actuators import UnstableModelWarning
from plant_models.closed_loop import ReferenceSimulator
from plant_models.samples import sample_from_spec
from plant_models.scan_patterns import pattern_from_spec
from plant_models.stability import xy_stability_limit


@pytest.fixture(scope="module")
def definitions() -> dict[str, ScenarioDef]:
    return {name: scenario(name) for name in SCENARIOS}


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_eps_max_sits_below_the_sampled_xy_stability_limit(definitions: dict[str, ScenarioDef],
                                                           name: str) -> None:
    sd = definitions[name]
    limit = xy_stability_limit(sd.scene.pattern, h=1e-4).eps_bar
    assert sd.stability.eps_bar == limit
    adapter = sd.component("adapter").parameters
    if "eps_max" in adapter:
        assert 0.99 * EPS_MAX_FRACTION * limit <= adapter["eps_max"] <= EPS_MAX_FRACTION * limit
    else:
        assert adapter["eps_fixed"] < limit


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_component_parameters_rebuild_the_plant_scenario(definitions: dict[str, ScenarioDef],
                                                         name: str) -> None:
    sd = definitions[name]
    ps = sd.scene
    scan = sd.component("scan_generator").parameters
    pattern = pattern_from_spec(scan["pattern"], size=scan["scan_size"],
                                line_period=scan["line_period"], n_lines=scan["n_lines"])
    assert pattern == ps.pattern
    xy = sd.component("xy_controller").parameters
    assert {k: v for k, v in xy.items() if k not in ("xy_gain", "coefficients")} == {
        k: v for k, v in scan.items() if k != "scans"}
    plant = sd.component("plant").parameters
    prefix = {"bent_plane": "bent_plane_", "grating": "grating_"}[plant["sample"]]
    fields = {k[len(prefix):]: v for k, v in plant.items() if k.startswith(prefix)}
    if "pitch_y" in fields and fields["pitch_y"] == 0.0:
        fields["pitch_y"] = "none"
    assert sample_from_spec(plant["sample"], **fields) == ps.sample
    plant_model = {"coefficients": ps.actuators.coefficients}
    assert xy["coefficients"] == plant["coefficients"] == ps.actuators.coefficients
    assert sd.component("z_controller").parameters == {
        "z_gain": ps.z_gain, **plant_model, "z_fix": ps.actuators.z_fix}
    assert sd.component("adapter").parameters["line_period"] == ps.pattern.line_period


def test_scenario_two_uses_the_papers_tuning(definitions: dict[str, ScenarioDef]) -> None:
    adapter = definitions["scenario2"].component("adapter").parameters
    assert (adapter["omega"], adapter["delta"], adapter["a"]) == (200.0, 0.5, 0.001)
    one = definitions["scenario1"].component("adapter").parameters
    assert (one["omega"], one["delta"], one["tau_phi"], one["e_z_star"]) == (210.0, 2.0,
                                                                              6e-3, 4.0)
    assert one["p"] == 0.0  # p = inf in the FMU's encoding


def test_adapter_parameters_use_the_fmu_encodings() -> None:
    from es_controller_fmu import ExtremumSeekingParams

    values = adapter_parameters(ExtremumSeekingParams(performance="setpoint_speed",
                                                      performance_params={"w": 5.0}))
    assert values["p"] == 0.0 and values["rate_max"] == 0.0
    assert values["optimiser_start"] == -1.0 and values["performance_params"] == "w=5.0"


@pytest.mark.slow
@pytest.mark.parametrize(("fixed", "adaptive"), [
    ("scenario1", "scenario1"), ("scenario2", "scenario2"), ("raster", "raster_es")])
def test_fixed_rates_are_the_mean_adaptive_rates(definitions: dict[str, ScenarioDef],
                                                 fixed: str, adaptive: str) -> None:
    from es_controller_fmu import ExtremumSeekingParams

    sd = definitions[adaptive]
    params = ExtremumSeekingParams(**{
        k: (math.inf if k in ("p", "rate_max") and v == 0.0 else
            None if k == "optimiser_start" and v < 0 else v)
        for k, v in sd.component("adapter").parameters.items()})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnstableModelWarning)
        run = ReferenceSimulator(sd.scene, ExtremumSeekingAdapter(params)).run(
            record_every=1000)
    assert run.complete
    assert FIXED_RATES[fixed] == pytest.approx(run.tau_end / run.t_end, rel=2e-3)
