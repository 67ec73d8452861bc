"""The paper's closed forms, checked against numbers worked out by hand from Section IV."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim_master.reproduce import theory


def test_eps_star_at_the_ends_of_a_scenario_one_scan() -> None:
    # y = -A_l at tau = 0: A = (15 (-2) + 70) 2 = 80 nm; at tau_end y = +A_l: A = 200 nm.
    # eps* = 4 / (A 2.95e-3 (2 pi / 0.01)), "roughly 0.011 to 0.027" (paper / NOTES).
    tau_end = theory.tau_end("raster", 100)
    assert tau_end == pytest.approx(0.995)
    start, end = theory.eps_star(100, [0.0, tau_end])
    assert start == pytest.approx(4.0 / (80 * 2.95e-3 * 200 * math.pi))
    assert end == pytest.approx(4.0 / (200 * 2.95e-3 * 200 * math.pi))
    assert 0.026 < start < 0.028 and 0.010 < end < 0.011


def test_eps_star_runs_back_in_the_second_scan_and_scales_with_the_set_point() -> None:
    tau_end = theory.tau_end("raster", 50)
    tau = np.linspace(0.0, tau_end, 7)
    forward = theory.eps_star(50, tau)
    back = theory.eps_star(50, 2 * tau_end - tau)  # the back scan retraces y
    np.testing.assert_allclose(back, forward, rtol=1e-12)
    np.testing.assert_allclose(theory.eps_star(50, tau, e_z_star=8.0), 2 * forward)


def test_spiral_geometry() -> None:
    n = 100
    assert theory.tau_end("spiral", n) == pytest.approx(1.0)
    r = theory.spiral_radius(n, [0.0, 0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(r, [0.0, 2.0 * math.sin(math.pi / 4), 2.0,
                                   2.0 * math.sin(math.pi / 4), 0.0], atol=1e-12)
    assert theory.tau_end("triangular_raster", 20) == pytest.approx(0.195)
    with pytest.raises(ValueError, match="lissajous"):
        theory.tau_end("lissajous", 10)


def test_optimiser_start() -> None:
    # Scenario One: T_l + 2 pi / 210 = 0.0399 s of tau (the summary's steady-state start).
    assert theory.optimiser_start(210.0) == pytest.approx(0.01 + 2 * math.pi / 210)
