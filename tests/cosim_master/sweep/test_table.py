"""The table: one row per point, failed points included, fields by dotted path."""

from __future__ import annotations

import csv
from pathlib import Path

from cosim_master.sweep.points import Point
from cosim_master.sweep.spec import RunSettings
from cosim_master.sweep.table import summary_field, table_rows, write_table
from cosim_master.sweep.task import PointResult

SUMMARY = {"scan_duration_s": 12.5, "ok": True,
           "statistics": {"L_e": {"second_half": {"max": 4.25}}},
           "scans": [{"scan_duration_s": 6.0}, {"scan_duration_s": 6.5}]}


def test_summary_field_paths() -> None:
    assert summary_field(SUMMARY, "scan_duration_s") == 12.5
    assert summary_field(SUMMARY, "statistics.L_e.second_half.max") == 4.25
    assert summary_field(SUMMARY, "scans.1.scan_duration_s") == 6.5
    assert summary_field(SUMMARY, "scans.2.scan_duration_s") is None
    assert summary_field(SUMMARY, "statistics.eps.scan.mean") is None
    assert summary_field(None, "ok") is None


def test_rows_keep_failed_points_and_write_csv(tmp_path: Path) -> None:
    ssp = tmp_path / "s.ssp"
    good = Point(ssp=ssp, overrides=(("a", 1),), values=(("a", 1),), run=RunSettings())
    bad = Point(ssp=ssp, overrides=(("a", 2),), values=(("a", 2),), run=RunSettings())
    results = [
        (good, PointResult(good.key, "ok", "scan complete", "", tmp_path / "g", 1.5, SUMMARY)),
        (bad, PointResult(bad.key, "failed", "diverged", "plant.e_z: output is nan",
                          tmp_path / "b", 0.5, None)),
    ]
    columns, rows = table_rows(results, ["scan_duration_s", "statistics.L_e.second_half.max"])
    assert columns[:6] == ["key", "label", "status", "reason", "error", "a"]
    assert columns[-2:] == ["task_wall_time_s", "folder"]
    path = tmp_path / "t.csv"
    assert write_table(columns, rows, path)[0] == path
    with path.open() as f:
        read = list(csv.DictReader(f))
    assert [r["status"] for r in read] == ["ok", "failed"]
    assert read[0]["scan_duration_s"] == "12.5" and read[1]["scan_duration_s"] == ""
    assert read[1]["error"] == "plant.e_z: output is nan"
    assert read[0]["a"] == "1" and read[1]["a"] == "2"
