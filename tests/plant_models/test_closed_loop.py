"""The monolithic reference simulator against the paper's closed-form approximation."""

from __future__ import annotations

import dataclasses
import math
import tracemalloc

import numpy as np
import pytest

from es_controller_fmu.fixed_rate import FixedRateAdapter, FixedRateParams
from plant_models import EpsRangeError, scenario_one
from plant_models.closed_loop import COLUMNS, ReferenceSimulator, SimulationDivergedError

K_SZ = 2.95e-3  # the paper's identified slope of |S_z(jw)|


def paper_line_error(tau: float, eps: float, n_lines: int = 100) -> float:
    """A(N, tau) k_Sz omega_l eps: the paper's approximation of max |e_z| over a line."""
    a_l, t_l = 2.0, 0.01
    omega_l = 2 * math.pi / t_l
    omega_fr = 2 * math.pi / ((2 * n_lines - 1) * t_l)
    amplitude = (15 * a_l * math.sin(omega_fr * tau - math.pi / 2) + 70) * a_l
    return amplitude * K_SZ * omega_l * eps


def fixed(eps: float) -> FixedRateAdapter:
    return FixedRateAdapter(FixedRateParams(eps_fixed=eps))


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("eps", [0.01, 0.02], ids=["eps0.01", "eps0.02"])
def test_max_line_error_matches_the_paper_approximation_mid_scan(eps: float) -> None:
    sc = scenario_one()
    tau_lo, tau_hi = 0.40, 0.60  # the middle of the scan (tau_end = 0.995 s)
    sim = ReferenceSimulator(sc, fixed(eps), eps_max=0.2)
    result = sim.run(t_end=tau_hi / eps, record_every=1)
    tau, e_z = result.column("tau"), result.column("e_z")
    t_l = sc.pattern.line_period
    edges = np.arange(tau_lo, tau_hi - t_l / 2, t_l)
    ratios = []
    for start in edges:
        line = (tau >= start) & (tau < start + t_l)
        ratios.append(np.abs(e_z[line]).max() / paper_line_error(start + t_l / 2, eps))
    ratios = np.array(ratios)
    assert len(ratios) >= 19
    # README: within 10 % on every line; measured 1.0025-1.0037 (eps = 0.01, 0.02).
    assert np.all(np.abs(ratios - 1.0) < 0.005), ratios


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_fixed_rate_run_ends_at_the_scan_end_with_tau_equal_eps_t() -> None:
    sc = scenario_one(n_lines=4)  # a short scan: tau_end = 3.5 T_l; eps_bar = 0.0078 at N = 4
    result = ReferenceSimulator(sc, fixed(0.006)).run(record_every=10)
    assert result.complete
    assert result.tau_end >= sc.pattern.tau_end
    t, tau = result.column("time"), result.column("tau")
    np.testing.assert_allclose(tau, 0.006 * t, rtol=1e-12, atol=1e-15)
    assert result.data.shape[1] == len(COLUMNS)
    # Below the limit the loop stays bounded (above it, at eps = 0.05, e_z reached 1e184):
    # the start transient peaks at 44 nm, then every line is within the paper's bound.
    e_z = result.column("e_z")
    assert np.isfinite(e_z).all()
    assert np.abs(e_z).max() < 60.0
    worst = paper_line_error(sc.pattern.tau_end, 0.006, n_lines=4)  # 2.2 nm, at y = +A_l
    assert np.abs(e_z[t > 1.0]).max() < 1.1 * worst


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_a_commanded_eps_at_the_xy_limit_stops_the_run_with_t_and_tau() -> None:
    """An adapter without eps_max that commands eps >= eps_bar is stopped, not simulated."""
    sc = scenario_one(n_lines=4)
    with pytest.raises(EpsRangeError, match=r"eps = 0\.05 >= eps_bar = 0\.0078.*t = 0 s"):
        ReferenceSimulator(sc, fixed(0.05)).run()


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_a_non_finite_signal_stops_the_run_naming_t_and_tau() -> None:
    class HoleySample:  # height undefined beyond x = 0.5 um
        def height_and_gradient(self, x: float, y: float) -> tuple[float, float, float]:
            return (math.nan if x > 0.5 else 0.0), 0.0, 0.0

    sc = dataclasses.replace(scenario_one(), sample=HoleySample())
    with pytest.raises(SimulationDivergedError, match=r"non-finite.*t = 0\.\d+ s, tau = "):
        ReferenceSimulator(sc, fixed(0.02)).run(t_end=1.0)


@pytest.mark.parametrize(("kwargs", "what"), [({"record_every": 0}, "record_every"),
                                              ({"block_rows": 0}, "block_rows"),
                                              ({"t_end": math.nan}, "t_end")])
@pytest.mark.filterwarnings("ignore::UserWarning")
def test_bad_run_arguments_are_named(kwargs: dict, what: str) -> None:
    with pytest.raises(ValueError, match=what):
        ReferenceSimulator(scenario_one(), fixed(0.02)).run(**kwargs)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_memory_stays_flat_when_blocks_are_streamed() -> None:
    """Peak memory of a run that streams its rows does not grow with the number of steps."""
    sc = scenario_one()

    def peak(t_end: float) -> int:
        seen = []
        tracemalloc.start()
        ReferenceSimulator(sc, fixed(0.02)).run(t_end=t_end, block_rows=1024,
                                                on_block=lambda b: seen.append(b.shape[0]))
        _, top = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert sum(seen) == round(t_end / sc.h) + 1
        return top

    short, long = peak(0.5), peak(5.0)  # 5k and 50k steps
    assert long < short * 1.5 + 200_000, (short, long)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_eps_max_above_the_sampled_xy_limit_is_refused_before_running() -> None:
    with pytest.raises(EpsRangeError, match="eps"):
        ReferenceSimulator(scenario_one(), fixed(0.02), eps_max=0.23)


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::UserWarning")
def test_full_forward_scan_of_scenario_one_at_fixed_rate() -> None:
    """N = 100, 10 kHz, a whole forward scan: ends at tau_end, e_z bounded by the approximation."""
    sc = scenario_one()
    eps = 0.02
    result = ReferenceSimulator(sc, fixed(eps), eps_max=0.2).run(record_every=100)
    assert result.complete
    assert result.steps == pytest.approx(sc.pattern.tau_end / (eps * sc.h), abs=2)
    worst = paper_line_error(sc.pattern.tau_end, eps)  # the largest gradient, at y = +A_l
    assert np.abs(result.column("e_z")).max() < 1.1 * worst
