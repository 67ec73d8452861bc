"""SummaryObserver: streaming statistics equal numpy's, scan timing, failures, strict JSON."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cosim_master.observers import RunningStats, SummaryObserver

from .support import feed, make_info, raster_rows, status_for


def surface(x, y):
    return -(15.0 * y + 70.0) * x


def reference(values: np.ndarray) -> dict:
    return {"count": len(values), "mean": values.mean(), "std": values.std(),
            "min": values.min(), "max": values.max()}


def assert_stats(got: dict, values: np.ndarray) -> None:
    want = reference(values)
    assert got["count"] == want["count"]
    for key in ("mean", "std", "min", "max"):
        assert got[key] == pytest.approx(want[key], rel=1e-12, abs=1e-15), key


def load(tmp_path) -> dict:
    def strict(name):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads((tmp_path / "summary.json").read_text(), parse_constant=strict)


@pytest.mark.parametrize("block_size", [1, 777, 4096, 100_000], ids=lambda b: f"block{b}")
def test_statistics_equal_numpy_on_the_concatenated_rows(tmp_path, block_size):
    info = make_info(tmp_path, n_lines=10, extra={"omega": 210.0})
    rows = raster_rows(info, surface, d_tau=1e-4 if block_size == 1 else 2e-5)
    feed(SummaryObserver(), info, rows, block_size=block_size)
    summary = load(tmp_path)
    tau = rows[:, 1]
    start = info.line_period + 2 * np.pi / 210.0
    windows = {
        "scan": tau <= info.tau_end,
        "second_half": (tau >= info.tau_end / 2) & (tau <= info.tau_end),
        "steady_state": (tau >= start) & (tau <= info.tau_end),
    }
    assert summary["windows"]["steady_state"]["tau_from"] == pytest.approx(start)
    for column, index in (("L_e", 5), ("eps", 2)):
        for window, mask in windows.items():
            assert_stats(summary["statistics"][column][window], rows[mask, index])


def test_scan_duration_is_interpolated_at_the_crossing(tmp_path):
    info = make_info(tmp_path, n_lines=10)
    eps = 0.02
    rows = raster_rows(info, surface, eps=eps, d_tau=3e-5)  # tau = eps t exactly
    assert rows[-2, 1] < info.tau_end < rows[-1, 1]
    feed(SummaryObserver(), info, rows, block_size=1000, status=status_for(rows, wall_time_s=0.5))
    summary = load(tmp_path)
    assert summary["scan_complete"] is True
    assert summary["scan_duration_s"] == pytest.approx(info.tau_end / eps, rel=1e-12)
    assert summary["real_time_factor"] == pytest.approx(info.tau_end / eps / 0.5, rel=1e-12)
    assert summary["t_end"] == rows[-1, 0] and summary["steps"] == len(rows)
    # The row that overshoots tau_end is not part of the scan's statistics.
    assert summary["statistics"]["eps"]["scan"]["count"] == len(rows) - 1


def test_crossing_between_two_blocks(tmp_path):
    info = make_info(tmp_path, n_lines=10)
    rows = raster_rows(info, surface, d_tau=3e-5)
    block = len(rows) - 1  # the crossing row opens the second block
    feed(SummaryObserver(), info, rows, block_size=block)
    assert load(tmp_path)["scan_duration_s"] == pytest.approx(info.tau_end / 0.02, rel=1e-12)


def test_each_scan_has_its_duration_and_statistics(tmp_path):
    info = make_info(tmp_path, n_lines=10, scans=3)
    rows = raster_rows(info, surface, d_tau=3e-5)
    # Scan rate doubles after the first scan: the later scans take half as long.
    t = np.where(rows[:, 1] < info.tau_per_scan, rows[:, 1] / 0.02,
                 info.tau_per_scan / 0.02 + (rows[:, 1] - info.tau_per_scan) / 0.04)
    rows[:, 0] = t
    feed(SummaryObserver(), info, rows, block_size=500)
    scans = load(tmp_path)["scans"]
    one = info.tau_per_scan / 0.02
    assert [s["scan"] for s in scans] == [1, 2, 3]
    assert [s["complete"] for s in scans] == [True, True, True]
    # Interpolating across the change of rate errs by less than one row's time step.
    row_dt = 3e-5 / 0.02
    durations = [s["scan_duration_s"] for s in scans]
    assert durations == pytest.approx([one, one / 2, one / 2], abs=row_dt)
    assert scans[2]["t_end"] == pytest.approx(2 * one, abs=row_dt)
    assert load(tmp_path)["scan_duration_s"] == scans[2]["t_end"]
    assert scans[1]["t_start"] == scans[0]["t_end"]
    for k, scan in enumerate(scans):
        low, high = k * info.tau_per_scan, (k + 1) * info.tau_per_scan
        mask = (rows[:, 1] >= low) & ((rows[:, 1] < high) | (k == 2)) & (rows[:, 1] <= info.tau_end)
        assert_stats(scan["statistics"]["L_e"], rows[mask, 5])


def test_failure_writes_ok_false_with_the_error(tmp_path):
    info = make_info(tmp_path, n_lines=10, scans=2, extra={"seed": np.int64(3),
                                                            "gains": np.array([1.0, 2.0])})
    rows = raster_rows(info, surface)
    rows = rows[rows[:, 1] < 0.7 * info.tau_per_scan]  # died during the first scan
    error = {"component": "plant", "variable": "e_z", "t": float(rows[-1, 0]),
             "tau": float(rows[-1, 1]), "message": "e_z is NaN"}
    status = status_for(rows, ok=False, reason="plant: e_z is NaN", error=error)
    feed(SummaryObserver(), info, rows, status=status)
    summary = load(tmp_path)
    assert summary["ok"] is False
    assert summary["reason"] == "plant: e_z is NaN"
    assert summary["error"] == error
    assert summary["scan_complete"] is False
    assert summary["scan_duration_s"] == rows[-1, 0]  # t_end, since tau_end was not reached
    assert summary["scans"][0]["complete"] is False
    assert summary["scans"][0]["t_end"] == rows[-1, 0]
    assert summary["scans"][1]["t_start"] is None and summary["scans"][1]["scan_duration_s"] is None
    assert summary["extra"] == {"seed": 3, "gains": [1.0, 2.0]}


def test_failure_before_any_row(tmp_path):
    info = make_info(tmp_path)
    empty = np.empty((0, len(info.names)))
    status = status_for(empty, ok=False, reason="instantiate failed",
                        error={"component": "plant", "message": "instantiate failed"})
    feed(SummaryObserver(), info, empty, status=status)
    summary = load(tmp_path)
    assert summary["ok"] is False and summary["rows"] == 0
    assert summary["statistics"]["L_e"]["scan"] == {
        "count": 0, "nonfinite": 0, "mean": None, "std": None, "min": None, "max": None}


def test_nonfinite_values_are_counted_not_averaged_and_json_stays_strict(tmp_path):
    info = make_info(tmp_path, n_lines=10)
    rows = raster_rows(info, surface)
    rows[10:15, 5] = np.nan
    rows[20, 5] = np.inf
    feed(SummaryObserver(), info, rows)
    stats = load(tmp_path)["statistics"]["L_e"]["scan"]
    in_scan = rows[:, 1] <= info.tau_end
    clean = np.delete(rows[in_scan, 5], [10, 11, 12, 13, 14, 20])
    assert stats["nonfinite"] == 6
    assert_stats(stats, clean)


def test_steady_state_start_can_be_given_or_missing(tmp_path):
    info = make_info(tmp_path, n_lines=10)
    rows = raster_rows(info, surface)
    feed(SummaryObserver(), info, rows)
    assert load(tmp_path)["windows"]["steady_state"]["tau_from"] == 2 * info.line_period
    feed(SummaryObserver(steady_state_tau=0.05), info, rows)
    summary = load(tmp_path)
    assert summary["windows"]["steady_state"]["tau_from"] == 0.05
    assert_stats(summary["statistics"]["eps"]["steady_state"],
                 rows[(rows[:, 1] >= 0.05) & (rows[:, 1] <= info.tau_end), 2])


def test_running_stats_is_stable_for_a_large_offset():
    # A naive sum of squares loses all digits here; the merged form does not.
    rng = np.random.default_rng(1)
    values = 1e9 + rng.standard_normal(10_000)
    stats = RunningStats()
    for chunk in np.array_split(values, 37):
        stats.add(chunk)
    assert stats.as_dict()["std"] == pytest.approx(values.std(), rel=1e-9)
    assert math.isclose(stats.as_dict()["mean"], values.mean(), rel_tol=1e-15)


def test_unknown_tau_end_summarises_every_row(tmp_path):
    known = make_info(tmp_path, n_lines=10)
    rows = raster_rows(known, surface)
    rows[:3, 1] = np.nan  # before the adapter had a tau
    info = make_info(tmp_path, n_lines=10, tau_end=float("nan"), scans=1)
    status = status_for(rows, reason="stop time reached")
    feed(SummaryObserver(), info, rows, status=status)
    summary = load(tmp_path)
    assert summary["scan_complete"] is False
    assert summary["scan_duration_s"] == rows[-1, 0]
    assert_stats(summary["statistics"]["L_e"]["scan"], rows[:, 5])
    assert summary["statistics"]["L_e"]["second_half"]["count"] == 0
    assert_stats(summary["statistics"]["eps"]["steady_state"],
                 rows[rows[:, 1] >= 2 * info.line_period, 2])
    assert len(summary["scans"]) == 1
    assert summary["scans"][0]["tau_from"] is None  # -inf is not JSON
    assert summary["run"]["tau_end"] is None


def test_durations_count_from_the_first_row(tmp_path):
    info = make_info(tmp_path, n_lines=10, scans=2)
    rows = raster_rows(info, surface, d_tau=3e-5)
    rows[:, 0] += 100.0  # the experiment starts at t0 = 100 s
    feed(SummaryObserver(), info, rows)
    summary = load(tmp_path)
    assert summary["t_start"] == 100.0
    assert summary["scan_duration_s"] == pytest.approx(info.tau_end / 0.02, rel=1e-12)
    assert summary["scans"][0]["t_start"] == 100.0
    assert summary["scans"][0]["scan_duration_s"] == pytest.approx(info.tau_per_scan / 0.02)


def test_a_row_on_a_scan_boundary_belongs_to_the_next_scan_only(tmp_path):
    info = make_info(tmp_path, scans=2, tau_end=2.0, names=("time", "tau", "eps"),
                     units=("s", "s", "1"))
    rows = np.array([[t, t / 2, float(k)] for k, t in enumerate([0.0, 1.0, 2.0, 3.0, 4.0])])
    feed(SummaryObserver(columns=("eps",)), info, rows)
    scans = load(tmp_path)["scans"]
    assert scans[0]["statistics"]["eps"]["count"] == 2  # tau 0, 0.5
    assert scans[1]["statistics"]["eps"]["count"] == 3  # tau 1 (the boundary), 1.5, 2
    assert [s["scan_duration_s"] for s in scans] == [2.0, 2.0]  # exact rows, no interpolation
