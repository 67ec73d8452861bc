"""Fixtures of the FMU tests: one build of every FMU and scenario per session."""

from __future__ import annotations

from pathlib import Path

import pytest

from es_controller_fmu import scenario_one_es_params, scenario_two_es_params
from plant_models.closed_loop import SimulationResult
from plant_models.scenes import Scene, scenario_one, scenario_two
from tests.fmus.support import reference_run


@pytest.fixture(scope="session")
def fmu_paths(build_dir: Path) -> dict[str, Path]:
    """The built FMUs by model identifier (``AfmPlantFmu``, ...)."""
    return {p.stem: p for p in build_dir.glob("*.fmu")}


# Short closed-loop runs of the reference simulator whose signals the component FMUs
# replay (0.3 s: 3001 communication points, through the start transient).
_RECORD_T_END = 0.3


@pytest.fixture(scope="session", params=["one", "two"], ids=["scenario1", "scenario2"])
def recorded(request: pytest.FixtureRequest) -> tuple[Scene, SimulationResult]:
    """A plant scenario and a reference run of it (every communication point)."""
    if request.param == "one":
        ps, params = scenario_one(), scenario_one_es_params(eps_max=0.2)
    else:
        ps, params = scenario_two(), scenario_two_es_params(eps_max=0.2)
    return ps, reference_run(ps, params, _RECORD_T_END)
