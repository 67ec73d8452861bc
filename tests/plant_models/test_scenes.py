"""The scenario bundles match the paper's Section IV set-ups."""

from __future__ import annotations

import importlib
import warnings

import pytest

import plant_models
from plant_models.actuators import UnstableModelWarning
from plant_models.samples import BentPlane, SigmoidGrating
from plant_models.scan_patterns import SinusoidalRaster, Spiral, TriangularRaster
from plant_models.scenes import (
    ActuatorOptions,
    Scene,
    raster_comparison,
    scenario_one,
    scenario_two,
)
from plant_models.stability import EpsRangeError


@pytest.mark.parametrize(("factory", "pattern", "sample"), [
    (scenario_one, SinusoidalRaster(4.0, 0.01, 100), BentPlane(15.0, 70.0)),
    (scenario_two, Spiral(4.0, 0.01, 100), SigmoidGrating()),
    (raster_comparison, TriangularRaster(4.0, 0.01, 100), BentPlane(15.0, 70.0)),
], ids=["one", "two", "comparison"])
def test_scenarios(factory, pattern, sample):
    sc = factory()
    assert isinstance(sc, Scene)
    assert sc.pattern == pattern
    assert sc.sample == sample
    assert (sc.xy_gain, sc.z_gain, sc.h) == (667.0, 7.14e3, 1e-4)
    assert sc.actuators == ActuatorOptions("published", "reflect")
    cx, cy = sc.xy_controllers()
    assert cx.h == cy.h == 1e-4
    assert sc.z_controller().gain == 7.14e3
    with pytest.warns(UnstableModelWarning):
        assert sc.z_actuator().is_stable()


def test_n_lines_and_frozen():
    sc = scenario_one(n_lines=256)
    assert sc.pattern.n_lines == 256
    with pytest.raises(AttributeError):
        sc.h = 1e-3  # type: ignore[misc]


def test_check_refuses_before_a_simulation():
    sc = scenario_one()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnstableModelWarning)
        assert sc.check(0.1).eps_bar > 0.2
        with pytest.raises(EpsRangeError, match="unstable above eps_bar"):
            sc.check(0.23)  # below the continuous 0.239, above the sampled 0.222
    assert sc.stability_limit().eps_bar > sc.stability_limit(sampled=True).eps_bar


def test_public_names_are_exported():
    for name in plant_models.__all__:
        assert hasattr(plant_models, name), name
    for module in ("lti", "actuators", "controllers", "scan_patterns", "samples",
                   "stability", "scenes"):
        mod = importlib.import_module(f"plant_models.{module}")
        assert mod.__doc__
        for name in mod.__all__:
            assert hasattr(mod, name), (module, name)
