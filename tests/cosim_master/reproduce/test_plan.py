"""The run plan: every scan is safe (eps_max below the XY limit), studies share their runs."""

from __future__ import annotations

from pathlib import Path

import pytest

from cosim_master.reproduce.plan import (
    FIGURES,
    ReproduceConfig,
    eps_max_for,
    make_plan,
)
from cosim_master.sweep.executor import FollowUpError
from cosim_master.sweep.task import PointResult
from plant_models.scan_patterns import SinusoidalRaster, Spiral, TriangularRaster
from plant_models.stability import xy_stability_limit

PATTERNS = {"scenario1": SinusoidalRaster, "raster_es": TriangularRaster,
            "raster_ren": TriangularRaster, "scenario2": Spiral}
BUILD = Path("/nonexistent/build")  # the plan only names the files


@pytest.mark.parametrize("config", [ReproduceConfig.full(), ReproduceConfig.quick()],
                         ids=["full", "quick"])
def test_every_adaptive_scan_stays_below_the_xy_limit(config: ReproduceConfig) -> None:
    plan = make_plan(config, BUILD)
    assert plan.points
    for point in plan.points:
        overrides = dict(point.overrides)
        assert "n_lines" in overrides, point.label
        stem = point.ssp.stem
        if stem in PATTERNS:  # the adapters that move eps
            bar = xy_stability_limit(PATTERNS[stem](n_lines=overrides["n_lines"]),
                                     h=1e-4).eps_bar
            assert 0.85 * bar < overrides["adapter.eps_max"] < 0.9 * bar, point.label
        if "adapter.eps_hat0" in overrides:
            assert 0 < overrides["adapter.eps_hat0"] < overrides["adapter.eps_max"]


def test_full_plan_is_the_papers_study() -> None:
    plan = make_plan(ReproduceConfig.full(), BUILD)
    families: dict[str, list] = {}
    for point in plan.points:
        families.setdefault(point.meta["family"], []).append(point)
    assert sorted(families) == sorted(["s1_start", "s1_lines", "raster_es", "raster_ren",
                                       "raster_fixed", "s2_start", "s2_lines", "basin_s1"])
    # robust_basin: Scenario One at N = 20 from 0.005, once per law, nothing else changed.
    basin = {dict(p.values)["adapter.law"]: dict(p.overrides) for p in families["basin_s1"]}
    assert sorted(basin) == ["paper", "robust"]
    assert all(o["n_lines"] == 20 and o["adapter.eps_hat0"] == 0.005 for o in basin.values())
    assert basin["paper"].keys() == basin["robust"].keys()
    assert sorted(dict(p.values)["adapter.eps_hat0"] for p in families["s1_start"]) == [
        0.01, 0.02, 0.04]
    assert all(dict(p.overrides)["n_lines"] == 100 for p in families["s1_start"])
    assert sorted(dict(p.values)["n_lines"] for p in families["s1_lines"]) == [50, 100, 200]
    assert all(p.run.scans == 2 for p in families["s1_lines"] + families["s2_lines"])
    # sim3_1's runs are points of the sim3_2 sweeps, not extra scans.
    assert [dict(p.values)["adapter.e_z_star"] for p in families["raster_es"]].count(4.0) == 1
    assert [dict(p.values)["adapter.xdot_star"] for p in families["raster_ren"]].count(
        10.0) == 1
    assert len({p.key for p in plan.points}) == len(plan.points)
    # Longest first.
    costs = [p.meta["cost"] for p in plan.points]
    assert costs == sorted(costs, reverse=True)


def test_a_figure_subset_plans_only_its_runs() -> None:
    plan = make_plan(ReproduceConfig.full(), BUILD, ["sim3_1"])
    assert {p.meta["family"] for p in plan.points} == {"raster_es", "raster_ren"}
    assert plan.figures == ("sim3_1",)
    with pytest.raises(ValueError, match="unknown figure"):
        make_plan(ReproduceConfig.full(), BUILD, ["sim9_9"])
    assert set(make_plan(ReproduceConfig.full(), BUILD).figures) == set(FIGURES)


def test_quick_plan_fits_the_ci_budget() -> None:
    # About 10 minutes on 2 cores at ~6000 steps/s per worker: ~7e6 steps, i.e. 700 s of
    # physical time at 10 kHz, fixed-rate follow-ups (~2 x 40 s) included; robust_basin's
    # two scans at N = 20 add 39 s to the estimate (about 60 s in fact: the paper's law
    # crawls at eps_min for part of its scan).
    plan = make_plan(ReproduceConfig.quick(), BUILD)
    assert sum(p.meta["cost"] for p in plan.points) < 640.0


def test_follow_up_is_the_fixed_rate_scan_of_equal_duration(tmp_path: Path) -> None:
    config = ReproduceConfig.full()
    plan = make_plan(config, BUILD, ["sim1_4", "sim2_4"])
    by_label = {p.label: p for p in plan.points}
    nominal = by_label["s1_start:eps_hat0=0.02"]
    summary = {"scan_complete": True, "scan_duration_s": 65.39, "run": {"tau_end": 0.995}}
    ok = PointResult(nominal.key, "ok", "scan complete", "", tmp_path, 1.0, summary)
    (fixed,) = plan.follow_up(nominal, ok)
    assert fixed.ssp == BUILD / "scenario1_fixed.ssp"
    assert dict(fixed.overrides) == {"n_lines": 100, "adapter.eps_fixed": 0.0152164}
    assert fixed.meta["family"] == "s1_fixed"
    # Same result, same follow-up (a re-run finds it finished).
    assert plan.follow_up(nominal, ok)[0].key == fixed.key
    failed = PointResult(nominal.key, "failed", "diverged", "x", tmp_path, 1.0, None)
    assert plan.follow_up(nominal, failed) == []
    other = by_label["s1_start:eps_hat0=0.01"]
    assert plan.follow_up(other, ok) == []
    spiral = by_label["s2_start:eps_hat0=0.02"]
    (fixed2,) = plan.follow_up(spiral, PointResult(spiral.key, "ok", "", "", tmp_path, 1.0,
                                                   {"scan_complete": True,
                                                    "scan_duration_s": 43.09,
                                                    "run": {"tau_end": 1.0}}))
    assert dict(fixed2.overrides)["adapter.eps_fixed"] == pytest.approx(1.0 / 43.09, rel=1e-5)


@pytest.mark.parametrize(("summary", "match"), [
    ({"scan_complete": False, "scan_duration_s": 40.0, "run": {"tau_end": 0.995}},
     "its scan did not complete"),
    ({"scan_complete": True, "scan_duration_s": None, "run": {"tau_end": 0.995}},
     "its summary lacks a positive scan_duration_s and run.tau_end"),
    ({"scan_complete": True, "scan_duration_s": 65.39, "run": {}},
     "its summary lacks a positive scan_duration_s and run.tau_end"),
    ({"scan_complete": True, "scan_duration_s": 1.0, "run": {"tau_end": 0.995}},
     "eps_fixed = 0.995 is at or above eps_bar"),
], ids=["incomplete", "no duration", "no tau_end", "unsafe rate"])
def test_a_follow_up_that_cannot_be_made_says_why_and_where_it_belongs(
        tmp_path: Path, summary: dict, match: str) -> None:
    plan = make_plan(ReproduceConfig.full(), BUILD, ["sim1_4"])
    nominal = {p.label: p for p in plan.points}["s1_start:eps_hat0=0.02"]
    ok = PointResult(nominal.key, "ok", "stop time", "", tmp_path, 1.0, summary)
    with pytest.raises(FollowUpError, match=r"^s1_fixed: no fixed-rate scan of equal "
                       r"duration to s1_start:eps_hat0=0\.02: " + match) as caught:
        plan.follow_up(nominal, ok)
    assert caught.value.meta == {"family": "s1_fixed"}


def test_eps_max_is_ninety_percent_rounded_down() -> None:
    bar = xy_stability_limit(SinusoidalRaster(n_lines=20), h=1e-4).eps_bar
    assert eps_max_for("raster", 20) <= 0.9 * bar < eps_max_for("raster", 20) + 1e-4
    assert eps_max_for("raster", 100) == 0.2  # what scenario1.ssp carries


def test_initial_value_above_eps_max_is_refused() -> None:
    config = ReproduceConfig(name="bad", n_one=20, starts_one=(0.01, 0.02, 0.05))
    with pytest.raises(ValueError, match=r"eps_hat\(0\) = 0.05 is not in"):
        make_plan(config, BUILD)
