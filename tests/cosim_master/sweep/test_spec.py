"""SPEC files: what a good one becomes, and what a bad one is told (file, key, expectation)."""

from __future__ import annotations

import importlib.util
import textwrap
from pathlib import Path

import pytest

from cosim_master.sweep.spec import (
    DEFAULT_COLLECT,
    RunSettings,
    SweepSpecError,
    load_spec,
    spec_from_mapping,
)


@pytest.fixture()
def ssp(tmp_path: Path) -> Path:
    """A stand-in scenario file (the spec only checks that it exists)."""
    path = tmp_path / "scene.ssp"
    path.write_bytes(b"PK")
    return path


def write(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def test_a_full_spec_reads_into_values(tmp_path: Path, ssp: Path) -> None:
    path = write(tmp_path, """
        name = "set_points"
        ssp = "scene.ssp"
        mode = "grid"
        collect = ["scan_duration_s", "statistics.L_e.second_half.max", "scans.1.t_end"]

        [overrides]
        n_lines = 20
        adapter.eps_max = 0.039

        [parameters]
        "adapter.e_z_star" = [3.0, 4.0]
        adapter.eps_hat0 = {start = 0.01, stop = 0.03, num = 3}

        [run]
        scans = 2
        stop_time = 5
        record_every = 20
        images = true
    """)
    spec = load_spec(path)
    assert spec.name == "set_points"
    assert spec.ssp == ssp  # relative to the SPEC file's folder
    assert spec.overrides == (("n_lines", 20), ("adapter.eps_max", 0.039))
    assert spec.parameters == (("adapter.e_z_star", (3.0, 4.0)),
                               ("adapter.eps_hat0", (0.01, 0.02, 0.03)))
    assert spec.n_points == 6
    assert spec.collect == ("scan_duration_s", "statistics.L_e.second_half.max",
                            "scans.1.t_end")
    assert spec.run == RunSettings(scans=2, stop_time=5.0, record_every=20, images=True)
    assert spec.source == str(path)


def test_defaults(tmp_path: Path, ssp: Path) -> None:
    spec = load_spec(write(tmp_path, 'ssp = "scene.ssp"\n', name="plain.toml"))
    assert spec.name == "plain"
    assert spec.mode == "grid" and spec.n_points == 1 and spec.parameters == ()
    assert spec.collect == DEFAULT_COLLECT
    assert spec.run == RunSettings()


@pytest.mark.parametrize(("table", "values"), [
    ({"start": 1, "stop": 4, "step": 1}, (1, 2, 3, 4)),
    ({"start": 0.1, "stop": 0.3, "step": 0.1}, (0.1, 0.2, 0.3)),  # rounded, not 0.30000000000000004
    ({"start": 0.5, "stop": 0.0, "step": -0.25}, (0.5, 0.25, 0.0)),
    ({"start": 1.0, "stop": 100.0, "num": 3, "scale": "log"}, (1.0, 10.0, 100.0)),
    ({"start": 2.0, "stop": 2.0, "num": 1}, (2.0,)),
], ids=["int-step", "float-step", "descending", "log", "single"])
def test_ranges(ssp: Path, table: dict, values: tuple) -> None:
    spec = spec_from_mapping({"ssp": str(ssp), "parameters": {"adapter.a": table}})
    assert spec.parameters == (("adapter.a", values),)
    assert all(type(v) is type(values[0]) for v in spec.parameters[0][1])


def test_list_mode_pairs_values(ssp: Path) -> None:
    spec = spec_from_mapping({"ssp": str(ssp), "mode": "list",
                              "parameters": {"n_lines": [20, 50], "adapter": {
                                  "eps_max": [0.039, 0.099]}}})
    assert spec.n_points == 2
    assert spec.parameters[1] == ("adapter.eps_max", (0.039, 0.099))


@pytest.mark.skipif(importlib.util.find_spec("yaml") is None, reason="PyYAML not installed")
def test_yaml_gives_the_same_spec(tmp_path: Path, ssp: Path) -> None:
    toml = load_spec(write(tmp_path, """
        ssp = "scene.ssp"
        [parameters]
        adapter.e_z_star = [3.0, 4.0]
    """, name="s.toml"))
    yaml = load_spec(write(tmp_path, """
        ssp: scene.ssp
        parameters:
          adapter.e_z_star: [3.0, 4.0]
    """, name="s.yaml"))
    assert (yaml.ssp, yaml.parameters, yaml.run) == (toml.ssp, toml.parameters, toml.run)


# (file body, the key the message must name, a phrase of what was expected)
BAD = [
    ('name = "x"\n', "ssp", "the key is missing"),
    ('ssp = "missing.ssp"\n', "ssp", "an existing .ssp file"),
    ('ssp = 3\n', "ssp", "as a string"),
    ('ssp = "scene.ssp"\nmode = "zip"\n', "mode", '"grid" or "list"'),
    ('ssp = "scene.ssp"\nsweep = 1\n', "sweep", "unknown key"),
    ('ssp = "scene.ssp"\n[parameters]\n"adapter.e_z_star" = 4.0\n', "parameters.adapter.e_z_star",
     "a list of values or a table"),
    ('ssp = "scene.ssp"\n[parameters]\n"adapter.a" = []\n', "parameters.adapter.a",
     "a non-empty list"),
    ('ssp = "scene.ssp"\n[parameters]\n"adapter.a" = [1, [2]]\n', "parameters.adapter.a[1]",
     "a number, a boolean or a string"),
    ('ssp = "scene.ssp"\n[parameters]\n"adapter.a" = {start = 1, stop = 2}\n',
     "parameters.adapter.a", "exactly one of num and step"),
    ('ssp = "scene.ssp"\n[parameters]\n"adapter.a" = {start = 1, stop = 2, num = 0}\n',
     "parameters.adapter.a.num", "an integer from 1 to 100000"),
    ('ssp = "scene.ssp"\n[parameters]\n"adapter.a" = {start = 1, stop = 2, num = 1000000}\n',
     "parameters.adapter.a.num", "an integer from 1 to 100000"),
    ('ssp = "scene.ssp"\n[parameters]\n"adapter.a" = {start = 1, stop = 2, step = -1}\n',
     "parameters.adapter.a.step", "goes from start towards stop"),
    ('ssp = "scene.ssp"\n[parameters]\n"adapter.a" = {start = 0, stop = 2, num = 3, '
     'scale = "log"}\n', "parameters.adapter.a", "start > 0"),
    ('ssp = "scene.ssp"\n[parameters]\n"adapter.a" = {start = 1, stop = 2, nm = 3}\n',
     "parameters.adapter.a.nm", "unknown key"),
    ('ssp = "scene.ssp"\nmode = "list"\n[parameters]\na = [1, 2]\nb = [1]\n', "parameters",
     "equal length"),
    ('ssp = "scene.ssp"\n[overrides]\na = 1\n[parameters]\na = [1, 2]\n', "parameters.a",
     "each variable set once (it is also set by overrides.a)"),
    # A quoted "c.a" and a dotted c.a are one variable once flattened.
    ('ssp = "scene.ssp"\n[parameters]\n"c.a" = [1, 2]\nc.a = [3, 4]\n', "parameters.c.a",
     "each variable set once (it is also set by parameters.c.a)"),
    # A bare a sets every component's a, c.a among them.
    ('ssp = "scene.ssp"\n[overrides]\na = 1\n[parameters]\nc.a = [1, 2]\n', "parameters.c.a",
     "each variable set once (it is also set by overrides.a)"),
    ('ssp = "scene.ssp"\n[overrides]\nc.a = 1\n[parameters]\na = [1, 2]\n', "parameters.a",
     "each variable set once (it is also set by overrides.c.a)"),
    ('ssp = "scene.ssp"\n[overrides]\n"adapter.a" = [1]\n', "overrides.adapter.a",
     "a number, a boolean or a string"),
    ('ssp = "scene.ssp"\ncollect = []\n', "collect", "a non-empty list"),
    ('ssp = "scene.ssp"\ncollect = ["scan_duraton_s"]\n', "collect[0]",
     "a path starting with one of"),
    ('ssp = "scene.ssp"\ncollect = ["statistics.L_e.steady.max"]\n', "collect[0]",
     "statistics.<column>.<window>.<statistic>"),
    ('ssp = "scene.ssp"\n[run]\nscans = -1\n', "run.scans", "an integer >= 0"),
    ('ssp = "scene.ssp"\n[run]\nscans = 0\n', "run.stop_time", "would never end"),
    ('ssp = "scene.ssp"\n[run]\nstop_time = "1 s"\n', "run.stop_time", "a positive number"),
    ('ssp = "scene.ssp"\n[run]\nimages = "yes"\n', "run.images", "true or false"),
    ('ssp = "scene.ssp"\n[run]\nrecord = 1\n', "run.record", "unknown key"),
    ('ssp = "scene.ssp\n', "<file>", "valid TOML"),
]


@pytest.mark.parametrize(("body", "key", "expected"), BAD,
                         ids=[f"{i}-{key}" for i, (_, key, _) in enumerate(BAD)])
def test_bad_spec_names_file_key_and_expectation(tmp_path: Path, ssp: Path, body: str,
                                                 key: str, expected: str) -> None:
    path = write(tmp_path, body)
    with pytest.raises(SweepSpecError) as info:
        load_spec(path)
    message = str(info.value)
    assert message.startswith(f"{path}: key {key!r}: expected ")
    assert expected in message
    assert info.value.key == key and info.value.source == str(path)


def test_missing_file_and_wrong_suffix(tmp_path: Path) -> None:
    with pytest.raises(SweepSpecError, match=r"nothere\.toml: key '<file>': expected an "
                       r"existing SPEC file"):
        load_spec(tmp_path / "nothere.toml")
    other = tmp_path / "spec.json"
    other.write_text("{}")
    with pytest.raises(SweepSpecError, match=r"spec\.json: key '<file>': expected a file "
                       r"ending in \.toml"):
        load_spec(other)


def test_a_file_that_is_not_utf8_text_is_named(tmp_path: Path) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes('name = "caf\u00e9"\n'.encode("latin-1"))
    with pytest.raises(SweepSpecError, match=r"latin1\.toml: key '<file>': expected a "
                       r"readable UTF-8 text file, got .UnicodeDecodeError: 'utf-8' codec"):
        load_spec(path)


def test_components_may_each_set_their_own_variable(tmp_path: Path, ssp: Path) -> None:
    spec = load_spec(write(tmp_path, 'ssp = "scene.ssp"\n[overrides]\nb.a = 1\n'
                                     '[parameters]\nc.a = [1, 2]\n'))
    assert spec.overrides == (("b.a", 1),) and spec.parameters == (("c.a", (1, 2)),)
