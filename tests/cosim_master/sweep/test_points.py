"""Point identity: the key changes with what changes a scan, and only with that."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from cosim_master.sweep.points import Point, expand, file_digest, format_value
from cosim_master.sweep.spec import RunSettings, spec_from_mapping


@pytest.fixture()
def ssp(tmp_path: Path) -> Path:
    path = tmp_path / "scene.ssp"
    path.write_bytes(b"first build")
    return path


def point(ssp: Path, *overrides: tuple[str, object], **run: object) -> Point:
    return Point(ssp=ssp, overrides=tuple(overrides), run=RunSettings(**run))


@pytest.mark.parametrize(("value", "text"), [
    (True, "true"), (False, "false"), (20, "20"), (0.039, "0.039"), (1e-4, "0.0001"),
    (0.1 + 0.2, "0.30000000000000004"), ("raster", "raster")],
    ids=["true", "false", "int", "float", "small", "exact", "str"])
def test_format_value_is_exact(value: object, text: str) -> None:
    assert format_value(value) == text
    if isinstance(value, float):
        assert float(text) == value  # round trip


def test_key_ignores_order_label_and_meta_but_not_values(ssp: Path) -> None:
    a = point(ssp, ("n_lines", 20), ("adapter.eps_max", 0.039))
    b = dataclasses.replace(point(ssp, ("adapter.eps_max", 0.039), ("n_lines", 20)),
                            label="other", meta={"cost": 3})
    assert a.key == b.key and len(a.key) == 16
    assert point(ssp, ("n_lines", 21), ("adapter.eps_max", 0.039)).key != a.key
    assert point(ssp, ("n_lines", 20), ("adapter.eps_max", 0.039), scans=2).key != a.key
    assert point(ssp, ("n_lines", 20)).key != a.key


def test_key_follows_the_scenario_content(ssp: Path, tmp_path: Path) -> None:
    before = point(ssp, ("n_lines", 20)).key
    assert point(ssp, ("n_lines", 20)).key == before  # stable across calls
    ssp.write_bytes(b"rebuilt with other models")
    assert point(ssp, ("n_lines", 20)).key != before
    copy = tmp_path / "elsewhere"
    copy.mkdir()
    (copy / "scene.ssp").write_bytes(b"rebuilt with other models")
    # Same name and content in another folder: same scan, same key.
    assert point(copy / "scene.ssp", ("n_lines", 20)).key == point(ssp, ("n_lines", 20)).key


def test_file_digest_of_folder_and_missing(tmp_path: Path) -> None:
    folder = tmp_path / "unpacked"
    (folder / "resources").mkdir(parents=True)
    (folder / "SystemStructure.ssd").write_text("<ssd/>")
    (folder / "resources" / "a.ssv").write_text("1")
    first = file_digest(folder)
    (folder / "resources" / "a.ssv").write_text("22")
    assert len(first) == 16 and file_digest(folder) != first
    assert file_digest(tmp_path / "none") == ""


def test_folder_name_is_safe_and_ends_with_the_key(ssp: Path) -> None:
    p = dataclasses.replace(point(ssp, ("n_lines", 20)), label="s1 start: eps_hat0=0.01/x")
    assert p.folder_name == f"s1_start_eps_hat0=0.01_x-{p.key}"
    assert point(ssp).folder_name == point(ssp).key


def test_expand_grid_and_list(ssp: Path) -> None:
    grid = spec_from_mapping({"ssp": str(ssp), "overrides": {"n_lines": 20},
                              "parameters": {"a": [1, 2, 3], "b": [10.0, 20.0]}})
    points = expand(grid)
    assert len(points) == 6 == grid.n_points
    # The last parameter varies fastest; base overrides come first.
    assert [p.values for p in points[:2]] == [(("a", 1), ("b", 10.0)), (("a", 1), ("b", 20.0))]
    assert points[0].override_args == ["n_lines=20", "a=1", "b=10.0"]
    assert len({p.key for p in points}) == 6
    paired = expand(spec_from_mapping({"ssp": str(ssp), "mode": "list",
                                       "parameters": {"a": [1, 2], "b": [10.0, 20.0]}}))
    assert [p.values for p in paired] == [(("a", 1), ("b", 10.0)), (("a", 2), ("b", 20.0))]
