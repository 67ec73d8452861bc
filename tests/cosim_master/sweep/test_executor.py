"""Finding finished points without a cluster: by key, whatever the folder's label says."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from cosim_master.sweep.executor import FollowUpError, find_finished, run_points
from cosim_master.sweep.points import Point
from cosim_master.sweep.task import PointResult, write_point_file


def finished(root: Path, point: Point, status: str = "ok") -> Path:
    folder = root / point.folder_name
    folder.mkdir(parents=True)
    (folder / "summary.json").write_text(json.dumps({"ok": status == "ok"}))
    write_point_file(point, PointResult(point.key, status, "scan complete", "", folder, 2.0))
    return folder


def test_a_relabelled_point_is_found_by_its_key(tmp_path: Path) -> None:
    old = Point(ssp=tmp_path / "s.ssp", overrides=(("a", 1),), label="old name")
    folder = finished(tmp_path, old)
    new = dataclasses.replace(old, label="new name")
    assert new.folder_name != old.folder_name
    found = find_finished(new, tmp_path)
    assert found is not None and found.folder == folder and found.skipped
    # No client needed when everything is finished; follow-ups see the old result.
    seen = []
    done = run_points([new], tmp_path, None, follow_up=lambda p, r: seen.append(r) or [])
    assert done[new.key][1].folder == folder and seen == [found]


def test_unfinished_and_lost_points_need_a_client(tmp_path: Path) -> None:
    lost = Point(ssp=tmp_path / "s.ssp", overrides=(("a", 2),))
    finished(tmp_path, lost, status="error")  # the task never reported: run again
    failed = Point(ssp=tmp_path / "s.ssp", overrides=(("a", 3),))
    finished(tmp_path, failed, status="failed")
    assert find_finished(lost, tmp_path) is None
    assert find_finished(failed, tmp_path) is not None
    assert find_finished(failed, tmp_path, retry_failed=True) is None
    with pytest.raises(ValueError, match="no client"):
        run_points([lost], tmp_path, None)
    # Another point's folder is never taken for this one.
    other = Point(ssp=tmp_path / "s.ssp", overrides=(("a", 4),))
    assert find_finished(other, tmp_path) is None


def test_a_failing_follow_up_is_recorded_and_the_others_still_run(tmp_path: Path) -> None:
    a = Point(ssp=tmp_path / "s.ssp", overrides=(("a", 5),), label="a", meta={"family": "f"})
    b = Point(ssp=tmp_path / "s.ssp", overrides=(("a", 6),), label="b", meta={"family": "f"})
    finished(tmp_path, a)
    finished(tmp_path, b)

    def follow_up(point: Point, result: PointResult) -> list[Point]:
        if point.label == "a":
            raise FollowUpError("no usable duration", {"family": "g"})
        return []

    lines: list[str] = []
    done = run_points([a, b], tmp_path, None, follow_up=follow_up, log=lines.append)
    assert done[a.key][1].ok and done[b.key][1].ok  # b's follow-up still ran
    point, failed = done[f"{a.key}-follow-up"]
    assert failed.status == "error" and not failed.ok
    assert failed.error == "FollowUpError: no usable duration"
    assert point.label == "follow-up of a" and point.meta["family"] == "g"
    assert any("follow-up of a: follow-up failed" in line for line in lines)
