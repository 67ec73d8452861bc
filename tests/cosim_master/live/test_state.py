"""The frame the page gets: progress, forward and backward images, profile, traces, HIL."""

from __future__ import annotations

import json
import math

import numpy as np

from cosim_master.live.state import LiveState, run_info_to_json

from .synthetic import rows, run_info
from .test_grid import decode


def _state(info, hil=None) -> LiveState:
    probes = ["wall"] if hil is None else ["wall", "paced_steps", "late_steps",
                                           "skipped_periods", "deadline_misses",
                                           "consecutive_misses"]
    return LiveState({"info": run_info_to_json(info), "probes": probes, "hil": hil,
                      "wall0": 100.0})


def test_progress_and_time_left_from_the_last_row() -> None:
    info = run_info()
    state = _state(info)
    tau = np.linspace(0, info.tau_end / 4, 5000)
    state.ingest(rows(info, tau), np.array([110.0]))
    p = json.loads(json.dumps(state.frame(now=110.0), allow_nan=False))["progress"]
    assert p["fraction"] == tau[-1] / info.tau_end == 0.25
    assert p["elapsed_s"] == 10.0 and p["left_s"] == 30.0  # 10 s for a quarter
    assert p["line"] == math.floor(tau[-1] / info.line_period)
    assert p["lines"] == info.tau_end / info.line_period and p["scan"] == 1


def test_the_forward_and_backward_scan_images_side_by_side() -> None:
    info = run_info(scans=4)
    state = _state(info)
    per_scan = info.tau_per_scan
    state.ingest(rows(info, np.linspace(0, 1.5 * per_scan, 20000)), np.array([101.0]))
    images = state.frame()["images"]
    assert [s["scan"] for s in images["scans"]] == [1, 2]
    assert [s["direction"] for s in images["scans"]] == ["forward", "backward"]
    first, second = (decode(s["topography"]) for s in images["scans"])
    assert np.isfinite(first).sum() > np.isfinite(second).sum() > 0
    assert images["current_scan"] == 2 and images["pixels"] == info.n_lines
    # In the third scan the page shows the third and fourth.
    state.ingest(rows(info, np.linspace(1.5 * per_scan, 2.2 * per_scan, 10000)),
                 np.array([102.0]))
    images = state.frame()["images"]
    assert [s["scan"] for s in images["scans"]] == [3, 4]
    assert np.isfinite(decode(images["scans"][1]["topography"])).sum() == 0


def test_traces_profile_and_the_set_point() -> None:
    info = run_info()
    state = _state(info)
    tau = np.linspace(0, info.tau_end / 2, 40000)
    data = rows(info, tau)
    state.ingest(data, np.array([101.0]))
    frame = state.frame()
    traces = frame["traces"]
    assert traces["e_z_star"] == 4.0 and traces["points"] <= 4000
    t = decode(traces["series"]["tau"])
    assert 1000 < len(t) <= 2001 and t[0] == 0
    np.testing.assert_allclose(decode(traces["series"]["eps"]),
                               np.interp(t, tau, data[:, 2]), atol=1e-4)
    assert frame["profile"]["line"] == math.floor(tau[-1] / info.line_period) - 1
    assert frame["hil"] is None and frame["state"] == "running"


def test_hil_timing_from_the_probes_and_the_lateness_column() -> None:
    names = (*run_info().names, "plant.lateness")
    info = run_info(names=names, units=(*run_info().units, "s"))
    state = _state(info, hil={"target_rate_hz": 10000.0, "deadline_s": 1e-4,
                              "policy": "continue", "lateness_column": "plant.lateness",
                              "daq": {"backend": "sim"}})
    tau = np.linspace(0, 0.01, 2000)
    for k, wall in enumerate((200.0, 200.5, 201.0, 201.5)):
        block = rows(info, tau + 0.01 * k)
        block[:, -1] = 5e-6
        if k == 2:
            block[7, -1] = 3e-3
        # 9000 steps a second held: 4500 per half second.
        state.ingest(block, np.array([wall, 4500 * k, 3 * k, 0, 2 * k, 1]))
    hil = state.frame()["hil"]
    assert hil["rate_hz"] == 9000.0 and hil["target_rate_hz"] == 10000.0
    assert hil["deadline_misses"] == 6 and hil["late_steps"] == 9
    assert hil["lateness_s"]["max"] == 3e-3 and hil["lateness_s"]["count"] == 8000
    assert 5e-6 <= hil["lateness_s"]["p50"] <= 5e-6 * 1.13
    assert hil["daq_state"] == "running" and hil["safe_state"] is None
    state.finish({"ok": False, "reason": "stopped from the live view", "steps": 8000,
                  "hil": {"safe_state": {"reached": True, "outputs": {"u_z": -5000.0}},
                          "deadline_misses": 7}})
    hil = state.frame()["hil"]
    assert hil["daq_state"] == "ended" and hil["safe_state"]["reached"]
    assert hil["deadline_misses"] == 7
