"""Whole scans of Scenarios One and Two with both laws (issue 13), on the reference simulator.

One run of :func:`cosim_master.reproduce.robust_study.study` (about 8 minutes on 2 idle
cores) serves every test. The truths are the paper's ``eps*(N, tau)`` (Scenario One), the
optimum estimated from a fixed-rate scan (Scenario Two) and the set point ``e_z*``; the
thresholds of "converged" are the reproduction's own (sim1_1, sim2_2).

Measured (the README's table): the robust law converges in all 28 scans, the paper's in
12 of 22; where the paper's converges, the robust law holds ``L_e`` nearer ``e_z*`` and with no
more spread (to 0.5 %: 0.206 against 0.205 nm at N = 200), and with ``robust_target =
centre`` its ``eps_hat`` is nearer the paper's ``eps*`` too (Scenario One 0.45-1.13 %
against 1.00-1.69 %). With the default target, ``mean``, ``eps_hat`` sits the dither's
share below ``eps*`` (2.1-2.7 % against 1.0-1.7 %): the price of holding the measured
error at the set point (README, "the dither's share").
"""

from __future__ import annotations

import pytest

from cosim_master.reproduce.robust_study import CaseResult, all_cases, study

pytestmark = pytest.mark.slow

E_Z_STAR = 4.0


@pytest.fixture(scope="module")
def results() -> dict[tuple, CaseResult]:
    done = study(all_cases(), workers=2)
    return {(r.case.scenario, r.case.n_lines, r.case.start, r.case.law, r.case.target): r
            for r in done}


def _pairs(results: dict[tuple, CaseResult]) -> list[tuple[CaseResult, CaseResult]]:
    """(paper, robust) at every scenario, N and start where the paper's law converges."""
    return [(r, results[(s, n, start, "robust", "mean")])
            for (s, n, start, law, _), r in results.items() if law == "paper" and r.converged]


def test_the_robust_law_converges_in_every_case(results: dict) -> None:
    robust = [r for key, r in results.items() if key[3] == "robust"]
    assert len(robust) == 16 + 6 + 4 + 2
    assert all(r.converged for r in robust), [r.case.label for r in robust if not r.converged]


def test_the_paper_law_does_not(results: dict) -> None:
    # Pinned (issue 13): from far below the optimum at small N it cycles between its limits.
    paper = {key[:3]: r for key, r in results.items() if key[3] == "paper"}
    assert not paper[("one", 20, 0.005)].converged
    assert not paper[("one", 50, 0.01)].converged
    assert not paper[("two", 50, 0.04)].converged
    assert 8 <= sum(r.converged for r in paper.values()) <= 14


def test_every_start_ends_on_the_same_second_half(results: dict) -> None:
    # Start-independence is what lets the study run robust_target = centre from one start.
    for scenario, n in {(k[0], k[1]) for k in results}:
        if n == 20:  # the start transient reaches into the short scan's second half
            continue
        runs = [r for k, r in results.items()
                if k[:2] == (scenario, n) and k[3:] == ("robust", "mean")]
        deviations = [r.deviation for r in runs]
        assert max(deviations) - min(deviations) < 0.003, (scenario, n, deviations)


def test_where_the_paper_law_converges_the_robust_one_holds_the_set_point_better(
        results: dict) -> None:
    pairs = _pairs(results)
    assert len(pairs) >= 8
    for paper, robust in pairs:
        label = paper.case.label
        assert abs(robust.L_e_mean - E_Z_STAR) < abs(paper.L_e_mean - E_Z_STAR), label
        # The spread of L_e: no worse, to 1 % (the dither's ripple dominates both).
        assert robust.L_e_std <= 1.01 * paper.L_e_std, label


def test_with_the_centre_target_its_rate_is_nearer_the_optimum(results: dict) -> None:
    for paper, _ in _pairs(results):
        scenario, n = paper.case.scenario, paper.case.n_lines
        centre = results[(scenario, n, 0.02, "robust", "centre")]
        assert centre.converged, centre.case.label
        assert centre.L_e_std <= paper.L_e_std, paper.case.label
        if scenario == "one":
            assert centre.deviation < paper.deviation, paper.case.label
        else:  # an estimated optimum: 6.74 % against 6.58 % at N = 50, 6.41 against 8.40
            assert centre.deviation < paper.deviation + 0.005, paper.case.label


def test_the_default_target_pays_the_dither_in_speed(results: dict) -> None:
    # eps_hat below the optimum of the undithered scan, L_e at the set point: Scenario One
    # within 2.5 % of e_z* from N = 50 on.
    for (scenario, n, _, law, target), r in results.items():
        if law == "robust" and target == "mean" and scenario == "one" and n >= 50:
            assert r.L_e_mean == pytest.approx(E_Z_STAR, rel=0.025), r.case.label
            assert r.deviation > results[(scenario, n, 0.02, "robust", "centre")].deviation
