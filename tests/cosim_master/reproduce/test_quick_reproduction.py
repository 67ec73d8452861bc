"""``cosim reproduce --quick`` end to end, and the paper's claims checked on its numbers.

One quick reproduction (under a minute on 2 cores) serves every test of this module.
The checks recompute what they assert from the runs' own files, with the paper's
formulas typed in here, rather than trusting the figure code's verdicts. The README's
numbers are those of the full run (``test_full_reproduction.py``); of the quick run it says
that the claims tested here hold, and that its spiral is too short for sim2_1 and sim2_4
(the three starts end 10 % apart, 0.0072-0.0075; L_e over the outer ring 4.66 +- 0.58 nm).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import spearmanr

from cosim_master.observers import read_timeseries
from cosim_master.reproduce import FIGURES, ReproduceConfig, add_reproduce_command, reproduce
from tests.claims import assert_printed

pytestmark = [pytest.mark.slow, pytest.mark.fmu]

QUICK = ReproduceConfig.quick()
E_Z_STAR = 4.0
K_SZ, A_L, T_L = 2.95e-3, 2.0, 0.01


def eps_star(n: int, tau: np.ndarray) -> np.ndarray:
    """Section IV-A: e_z* / (A(N, tau) k_Sz omega_l), A = (15 A_l sin(w_fr tau - pi/2) + 70) A_l."""
    w_fr = 2 * math.pi / ((2 * n - 1) * T_L)
    amplitude = (15 * A_L * np.sin(w_fr * tau - math.pi / 2) + 70) * A_L
    return E_Z_STAR / (amplitude * K_SZ * 2 * math.pi / T_L)


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The output folder of one ``cosim reproduce --quick --workers 2``."""
    out = tmp_path_factory.mktemp("reproduce_quick")
    parser = argparse.ArgumentParser(prog="cosim")
    add_reproduce_command(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["reproduce", "--quick", "--workers", "2", "--output-dir",
                              str(out), "--quiet"])
    assert args.func(args) == 0
    return out


@pytest.fixture(scope="module")
def runs(quick: Path) -> dict[str, dict[str, str]]:
    """runs.csv by label."""
    with (quick / "runs.csv").open() as f:
        return {row["label"]: row for row in csv.DictReader(f)}


def series(row: dict[str, str]) -> dict[str, np.ndarray]:
    names, _, data = read_timeseries(Path(row["folder"]))
    return {name: data[:, i] for i, name in enumerate(names)}


def test_every_figure_and_the_report_are_written(quick: Path, runs: dict) -> None:
    for figure in FIGURES:
        png = quick / f"{figure}.png"
        assert png.stat().st_size > 10_000, figure
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (quick / "sim3_2.csv").exists()
    text = (quick / "results.md").read_text()
    data = json.loads((quick / "results.json").read_text())
    for figure in FIGURES:
        claims = data["figures"][figure]["claims"]
        assert claims, figure
        assert all(c["holds"] is not None for c in claims), figure  # every claim measured
        assert f"| {figure} |" in text
    assert all(row["status"] == "ok" for row in runs.values())


def test_all_initial_values_converge_to_the_same_trajectory(runs: dict) -> None:
    """sim1_1: second half within 5 % of eps*(N, tau), and within 2 % of each other."""
    n = QUICK.n_one
    tau_end = (2 * n - 1) * T_L / 2
    grid = np.linspace(tau_end / 2, tau_end, 300)
    on_grid = []
    for start in QUICK.starts_one:
        s = series(runs[f"s1_start:eps_hat0={start}"])
        half = s["tau"] >= tau_end / 2
        deviation = s["eps_hat"][half] / eps_star(n, s["tau"][half]) - 1
        assert np.mean(np.abs(deviation)) < 0.05, start
        on_grid.append(np.interp(grid, s["tau"], s["eps_hat"]))
    stack = np.vstack(on_grid)
    assert np.max((stack.max(0) - stack.min(0)) / stack.mean(0)) < 0.02


def test_adaptive_error_spread_is_well_below_the_fixed_rate_one(runs: dict) -> None:
    """sim1_4: same duration, the fixed rate's L_e spread more than 3x the adaptive one
    (README, measured results; 3.7x in the quick run, 4.4x in the full one)."""
    adaptive = runs[f"s1_start:eps_hat0={QUICK.nominal_start}"]
    (fixed,) = [row for label, row in runs.items() if label.startswith("s1_fixed:")]
    duration = float(adaptive["scan_duration_s"])
    # A sanity check of the plan, not a claim: eps_fixed = tau_end / duration makes the
    # durations equal by construction (it catches a fixed-rate run of the wrong point).
    assert float(fixed["scan_duration_s"]) == pytest.approx(duration, rel=0.01)
    start = T_L + 2 * math.pi / 210  # where the optimiser switches on
    spread = {}
    for name, row in (("adaptive", adaptive), ("fixed", fixed)):
        s = series(row)
        spread[name] = float(np.std(s["L_e"][s["tau"] >= start]))
        if name == "adaptive":
            assert np.mean(s["L_e"][s["tau"] >= start]) == pytest.approx(E_Z_STAR, rel=0.1)
    assert spread["fixed"] > 3 * spread["adaptive"], spread


def test_es_is_on_a_better_duration_error_tradeoff_than_fixed_rate(quick: Path) -> None:
    """sim3_2: at its own duration, every ES point has less error than the fixed-rate curve."""
    with (quick / "sim3_2.csv").open() as f:
        rows = [r for r in csv.DictReader(f) if r["status"] == "ok"]
    def points(prefix: str) -> np.ndarray:
        return np.array(sorted((float(r["scan_duration_s"]),
                                float(r["statistics.L_e.second_half.max"]))
                               for r in rows if r["label"].startswith(prefix)))
    es, fixed = points("raster_es:"), points("raster_fixed:")
    assert len(es) >= 3 and len(fixed) >= 3
    # Fixed rate: error ~ eps and duration ~ 1/eps, a straight line in log-log.
    slope, offset = np.polyfit(np.log(fixed[:, 0]), np.log(fixed[:, 1]), 1)
    assert slope == pytest.approx(-1.0, abs=0.15)
    for duration, error in es:
        assert error < math.exp(offset) * duration**slope, (duration, error)


def test_scenario_two_rate_decreases_as_the_radius_grows(runs: dict) -> None:
    """sim2_1/sim2_2: starting at the edge optimum, eps_hat rises as the spiral closes in."""
    for n in QUICK.lines_two:
        (row,) = [r for label, r in runs.items()
                  if label.startswith(f"s2_lines:n_lines={n},")]
        s = series(row)
        scan = n * T_L
        radius = A_L * np.abs(np.sin(2 * math.pi / (4 * n * T_L) * s["tau"]))
        # At the end of the outward scan the line error is at the set point ...
        last = (s["tau"] > scan - T_L) & (s["tau"] <= scan)
        assert np.max(s["L_e"][last]) == pytest.approx(E_Z_STAR, rel=0.15), n
        # ... and on the way back in, the rate grows as the radius shrinks: monotonically
        # but for round-off (-1.00, -0.98, -1.00 in the quick run, -1.00 in the full one).
        inward = (s["tau"] >= scan) & (radius >= A_L / math.sqrt(2))
        assert spearmanr(radius[inward], s["eps_hat"][inward]).statistic < -0.95, n


def test_the_quick_spiral_is_too_short_for_sim2_1_and_sim2_4(runs: dict) -> None:
    """README: the three starts end 10 % apart (0.0072-0.0075); the adaptive L_e over the
    outer ring is 4.66 +- 0.58 nm (so those claims do not hold in the quick run)."""
    n = QUICK.n_two
    scan = n * T_L
    starts = [series(runs[f"s2_start:eps_hat0={start}"]) for start in QUICK.starts_two]
    ends = [float(np.interp(scan, s["tau"], s["eps_hat"])) for s in starts]
    assert_printed(min(ends), "0.0072", "quick sim2_1 lowest end")
    assert_printed(max(ends), "0.0075", "quick sim2_1 highest end")
    grid = np.linspace(0.9 * scan, scan, 100)
    stack = np.vstack([np.interp(grid, s["tau"], s["eps_hat"]) for s in starts])
    assert_printed(np.max((stack.max(0) - stack.min(0)) / stack.mean(0)), "0.10",
                   "quick sim2_1 spread over the last tenth")
    s = series(runs[f"s2_start:eps_hat0={QUICK.nominal_start}"])
    outer = A_L * np.abs(np.sin(2 * math.pi / (4 * n * T_L) * s["tau"])) >= A_L / math.sqrt(2)
    assert_printed(s["L_e"][outer].mean(), "4.66", "quick sim2_4 adaptive mean L_e")
    assert_printed(s["L_e"][outer].std(), "0.58", "quick sim2_4 adaptive std L_e")


def test_a_second_reproduction_reuses_every_scan(quick: Path) -> None:
    before = {p: p.stat().st_mtime_ns for p in (quick / "runs").glob("*/point.json")}
    result = reproduce(quick, config=QUICK, log=None)
    assert result.ran == 0 and result.skipped == result.runs > 0
    assert {p: p.stat().st_mtime_ns for p in (quick / "runs").glob("*/point.json")} == before
