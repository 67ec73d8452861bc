"""The line metric L_e (moving L_p norm in tau), the delayed rate L_s and q."""

from __future__ import annotations

import math
import random

import pytest

from es_controller_fmu.adapter import ParameterError
from es_controller_fmu.line_metric import LineMetric
from es_controller_fmu.params import LineMetricParams

T_L = 0.01


def _feed(metric: LineMetric, signal, eps: float = 0.02, n: int = 40000,
          seed: int = 0) -> tuple[float, float, float]:
    """Push ``signal(tau)`` at random non-uniform tau over four lines."""
    rng = random.Random(seed)
    tau, out = 0.0, (0.0, 0.0, 0.0)
    for _ in range(n):
        out = metric.push(tau, signal(tau), eps)
        tau += rng.uniform(0.2, 1.8) * (4 * T_L / n)
    return out


@pytest.mark.parametrize("p", [1.0, 2.0, 3.5, math.inf], ids=["p1", "p2", "p3.5", "pinf"])
def test_constant_error_has_its_own_norm(p: float) -> None:
    metric = LineMetric(LineMetricParams(p=p, line_period=T_L))
    L_e, _, q = _feed(metric, lambda tau: -3.0)
    assert L_e == pytest.approx(3.0, rel=1e-9)
    assert q == pytest.approx(-(3.0 - 4.0) ** 2, rel=1e-9)


@pytest.mark.parametrize(("p", "expected"), [
    (1.0, 2.0 / math.pi),          # mean of |sin| over a period
    (2.0, 1.0 / math.sqrt(2.0)),   # rms of sin
    (math.inf, 1.0),               # max of |sin|
], ids=["mean", "rms", "max"])
def test_sinusoid_over_a_line(p: float, expected: float) -> None:
    metric = LineMetric(LineMetricParams(p=p, line_period=T_L))
    L_e, _, _ = _feed(metric, lambda tau: math.sin(2 * math.pi * tau / T_L))
    assert L_e == pytest.approx(expected, rel=1e-4)


def test_missing_history_counts_as_zero_error() -> None:
    # Half a line of |e| = 2 with p = 1: (1/T_l) * 2 * T_l/2 = 1.
    metric = LineMetric(LineMetricParams(p=1.0, line_period=T_L))
    tau = 0.0
    while tau <= T_L / 2:
        L_e, _, _ = metric.push(tau, 2.0, 0.02)
        tau += 1e-5
    assert L_e == pytest.approx(1.0, rel=1e-3)


def test_delayed_rate_is_eps_at_tau_minus_tau_phi() -> None:
    metric = LineMetric(LineMetricParams(tau_phi=0.006, performance="setpoint_speed",
                                         performance_params={"w": 1.0}))
    rng = random.Random(5)
    tau = 0.0
    while tau < 0.05:
        eps = 0.01 + 0.5 * tau       # a ramp in tau
        _, L_s, q = metric.push(tau, 4.0, eps)
        want = 0.01 + 0.5 * max(tau - 0.006, 0.0)
        assert L_s == pytest.approx(want, rel=1e-12, abs=1e-15)
        assert q == pytest.approx(L_s, abs=1e-12)   # -(4 - 4)^2 + 1 * L_s
        tau += rng.uniform(1e-6, 5e-4)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"line_period": 0.0}, r"LineMetricParams.line_period must be a finite real number > 0 "
                           r"\(s\), got 0.0"),
    ({"p": 0.5}, r"LineMetricParams.p must be a real number >= 1, got 0.5"),
    ({"p": math.nan}, "LineMetricParams.p must be a real number >= 1"),
    ({"tau_phi": 0.02}, r"LineMetricParams.tau_phi must be a finite real number >= 0 and "
                        r"<= 0.01 \(line_period\) \(s\), got 0.02"),
    ({"e_z_star": -1.0}, "LineMetricParams.e_z_star must be a finite real number >= 0"),
    ({"e_z_star": "4"}, "LineMetricParams.e_z_star must be a finite real number"),
    ({"performance": "nope"}, "unknown performance function 'nope'"),
], ids=["line-period", "p-small", "p-nan", "tau-phi", "e-star", "e-star-str", "performance"])
def test_bad_metric_params(kwargs: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        LineMetricParams(**kwargs)


def test_a_non_finite_q_is_refused_naming_the_performance_function() -> None:
    # |e_z| = 1e160 nm: -(L_e - 4)^2 overflows to -inf, which would poison the MOPP window.
    metric = LineMetric(LineMetricParams(line_period=T_L))
    metric.push(0.0, 1.0, 0.02)
    with pytest.raises(ValueError, match=r"performance function 'setpoint' returned "
                                         r"q = -inf for L_e = 1e\+160 nm"):
        metric.push(1e-4, 1e160, 0.02)


def test_an_overflowing_lp_power_is_refused_naming_e_z() -> None:
    metric = LineMetric(LineMetricParams(p=3.0, line_period=T_L))
    with pytest.raises(ValueError, match=r"\|e_z\|\^p overflows: e_z = 1e\+200 nm with p = 3"):
        metric.push(0.0, 1e200, 0.02)
