"""``-p`` assignments: parsing, and the dotted-name fallback of apply_overrides."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from cosim_master import overrides
from cosim_master.component import VariableInfo
from cosim_master.errors import ScenarioError
from cosim_master.overrides import apply_overrides, parse_assignment
from cosim_master.scenario import ComponentSpec, ExperimentSpec, Scenario


@pytest.mark.parametrize(("text", "parsed"), [
    ("adapter.eps_max=0.1", ("adapter", "eps_max", "0.1")),
    ("n_lines=50", (None, "n_lines", "50")),
    (" adapter.eps_max = 0.1 ", ("adapter", "eps_max", "0.1")),
    ("a.b.c=1", ("a", "b.c", "1")),  # the first dot separates the component
    ("sample=height_map", (None, "sample", "height_map")),
    ("path=/x/y=z.npy", (None, "path", "/x/y=z.npy")),  # only the first '=' splits
    ("x=", (None, "x", "")),
])
def test_parse_assignment(text: str, parsed: tuple) -> None:
    assert parse_assignment(text) == parsed


@pytest.mark.parametrize("text", ["no_equals", "=1", " =1", ""])
def test_parse_assignment_refuses_a_missing_name_or_equals(text: str) -> None:
    with pytest.raises(ScenarioError, match=r"expected component\.variable=value"):
        parse_assignment(text)


def _scenario(monkeypatch) -> Scenario:
    tables = {
        "gen": {"n_lines": VariableInfo("n_lines", 0, "Integer", "parameter", "fixed"),
                "axis.x.gain": VariableInfo("axis.x.gain", 1, "Real", "parameter", "fixed",
                                            "1"),
                "r": VariableInfo("r", 2, "Real", "output", "continuous")},
        "ctl": {"n_lines": VariableInfo("n_lines", 0, "Integer", "parameter", "fixed")},
    }
    monkeypatch.setattr(overrides, "component_variables", lambda fmu: tables[Path(fmu).name])
    return Scenario("s", Path("s.ssp"), (ComponentSpec("gen", Path("gen")),
                                         ComponentSpec("ctl", Path("ctl"))), (),
                    ExperimentSpec(), {})


def test_a_name_without_component_sets_every_component_that_has_it(monkeypatch) -> None:
    sc = apply_overrides(_scenario(monkeypatch), ["n_lines=50"])
    assert sc.component("gen").parameters["n_lines"].value == 50
    assert sc.component("ctl").parameters["n_lines"].value == 50
    assert sc.component("ctl").parameters["n_lines"].origin == "command line"


def test_a_dotted_name_that_is_no_component_is_a_structured_variable(monkeypatch) -> None:
    sc = apply_overrides(_scenario(monkeypatch), ["axis.x.gain=2.5"])
    assert sc.component("gen").parameters["axis.x.gain"].value == 2.5
    assert "axis.x.gain" not in sc.component("ctl").parameters


@pytest.mark.parametrize(("text", "words"), [
    ("nope.x=1", "no component has a parameter 'nope.x'"),
    ("gen.nope=1", "component 'gen' has no variable 'nope'"),
    ("gen.r=1", "gen.r is an output and cannot be set"),
    ("gen.n_lines=1.5", "'1.5' is not a valid Integer value"),
])
def test_bad_assignments_are_refused_with_their_text(monkeypatch, text: str,
                                                     words: str) -> None:
    with pytest.raises(ScenarioError, match=re.escape(words)) as info:
        apply_overrides(_scenario(monkeypatch), [text])
    assert f"-p {text}" in str(info.value)
