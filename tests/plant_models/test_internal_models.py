"""The internal models sit below both scan patterns and controllers: no import cycle."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import plant_models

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
    from plant_models.internal_models import InternalModel

    assert plant_models.InternalModel is InternalModel is from_controllers
