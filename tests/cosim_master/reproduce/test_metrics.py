"""The measuring functions on inputs whose answer is known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim_master.reproduce import metrics


def test_rms_and_mean_in() -> None:
    assert metrics.rms([3.0, -3.0, np.nan]) == pytest.approx(3.0)
    assert math.isnan(metrics.rms([np.nan]))
    x = np.arange(10.0)
    assert metrics.mean_in(x, x**2, 2, 4) == pytest.approx((4 + 9 + 16) / 3)
    assert math.isnan(metrics.mean_in(x, x, 20, 30))


def test_relative_spread_on_its_own_grids() -> None:
    x1, x2 = np.linspace(0, 1, 11), np.linspace(0, 1, 7)
    same = metrics.relative_spread([(x1, 2 * x1 + 1), (x2, 2 * x2 + 1)], [0.25, 0.5])
    np.testing.assert_allclose(same, 0.0, atol=1e-12)
    apart = metrics.relative_spread([(x1, np.full(11, 1.0)), (x2, np.full(7, 3.0))], [0.5])
    assert apart[0] == pytest.approx(1.0)  # (3 - 1) / 2


def test_settling_tau() -> None:
    x = np.linspace(0.0, 1.0, 101)
    error = np.exp(-10 * x)  # below 0.05 from x = ln(20)/10 = 0.2996
    assert metrics.settling_tau(x, error, 0.05) == pytest.approx(0.30)
    assert metrics.settling_tau(x, 0.01 * np.ones_like(x), 0.05) == 0.0
    assert math.isnan(metrics.settling_tau(x, np.ones_like(x), 0.05))


def test_total_variation_of_a_dither() -> None:
    a, omega = 0.001, 210.0
    tau = np.linspace(0.0, 1.0, 200_001)
    rate = metrics.total_variation_rate(tau, 0.02 + a * np.sin(omega * tau))
    assert rate == pytest.approx(2 * a * omega / math.pi, rel=1e-2)
    assert metrics.total_variation_rate(tau, np.full_like(tau, 0.02)) == 0.0


def test_rank_correlation_sign() -> None:
    r = np.linspace(1.0, 2.0, 50)
    assert metrics.rank_correlation(r, 1.0 / r) == pytest.approx(-1.0)
    assert metrics.rank_correlation(r, r**3) == pytest.approx(1.0)
    assert math.isnan(metrics.rank_correlation([1.0, 2.0], [2.0, 1.0]))


def test_power_law_fit_recovers_its_law() -> None:
    t = np.array([30.0, 50.0, 80.0, 100.0])
    law = metrics.fit_power_law(t, 400.0 / t)  # a fixed rate: error ~ 1 / duration
    assert (law.c, law.b) == (pytest.approx(400.0), pytest.approx(-1.0))
    assert law(40.0) == pytest.approx(10.0)
    with pytest.raises(ValueError, match="two positive"):
        metrics.fit_power_law([1.0, -1.0], [1.0, 1.0])


def test_settled_after_counts_whole_periods() -> None:
    # Period P = 1, 10 samples each; the mean is 5 (off) in periods 0-2, 4 after, with a
    # flagged sample in period 4: settled from period 5 on.
    # Periods 0-7 whole; the one holding the last sample (8) counts as partial.
    x = np.arange(0.0, 9.0, 0.1)[:90] + 1e-9
    values = np.where(x < 3.0, 5.0, 4.0)
    hold = np.zeros(len(x), bool)
    hold[45] = True
    assert metrics.settled_after(x, values, 1.0, 4.0, 0.02, hold) == 5.0
    assert metrics.settled_after(x, values, 1.0, 4.0, 0.02) == 3.0
    assert metrics.settled_after(x, np.full(len(x), 4.05), 1.0, 4.0, 0.02) == 0.0
    # Off in the last whole period: never settled; off in the partial one: not counted.
    late = np.where((x >= 7.0) & (x < 8.0), 4.5, 4.0)
    assert metrics.settled_after(x, np.where(x >= 8.0, 4.5, 4.0), 1.0, 4.0, 0.02) == 0.0
    assert math.isnan(metrics.settled_after(x, late, 1.0, 4.0, 0.02))
    # The mean of a period counts, not its samples: 3.9 and 4.1 alternating are 4.0.
    wobble = np.where(np.arange(len(x)) % 2 == 0, 3.9, 4.1)
    assert metrics.settled_after(x, wobble, 1.0, 4.0, 0.02) == 0.0
