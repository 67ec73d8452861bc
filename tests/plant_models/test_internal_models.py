"""Internal models: checked on construction, and below both patterns and controllers."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import plant_models
from plant_models.internal_models import InternalModel

PACKAGE = Path(plant_models.__file__).parent


def _imported(module: str) -> set[str]:
    tree = ast.parse((PACKAGE / f"{module}.py").read_text())
    return {node.module.rpartition(".")[2] for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom) and node.module
            and node.module.startswith("plant_models.")}


@pytest.mark.parametrize(("module", "never"), [
    ("internal_models", {"controllers", "scan_patterns"}),
    ("scan_patterns", {"controllers"}),
], ids=["internal models import neither", "patterns do not import controllers"])
def test_the_dependency_runs_one_way(module: str, never: set[str]) -> None:
    assert not _imported(module) & never


def test_the_public_names_stay_where_they_were() -> None:
    from plant_models.controllers import InternalModel as from_controllers

    assert plant_models.InternalModel is InternalModel is from_controllers


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"kind": "lead", "base_frequency": 1.0}, "kind must be one of"),
    ({"kind": "notch", "base_frequency": 0.0}, "base_frequency must be"),
    ({"kind": "notch", "base_frequency": 1.0, "zeta": -1.0}, "zeta"),
    ({"kind": "double_zero", "base_frequency": 1.0, "c": 0.0}, "c must be"),
], ids=["kind", "frequency", "zeta", "c"])
def test_bad_internal_models(kwargs, match):
    with pytest.raises(ValueError, match=match):
        InternalModel(**kwargs)
