"""Moving windows against brute-force recomputation on random non-uniform samples."""

from __future__ import annotations

import bisect
import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from es_controller_fmu.windows import DelayLine, MovingArgMax, MovingIntegral, MovingMax

# Non-uniform spacings spanning two decades, values of both signs.
_spacing = st.floats(min_value=1e-3, max_value=0.3, allow_nan=False)
_value = st.floats(min_value=-100.0, max_value=100.0, allow_nan=False)
_samples = st.lists(st.tuples(_spacing, _value), min_size=1, max_size=120)
_width = st.floats(min_value=0.01, max_value=3.0, allow_nan=False)


def _abscissae(samples: list[tuple[float, float]]) -> tuple[list[float], list[float]]:
    taus, vals, tau = [], [], 0.0
    for dt, v in samples:
        tau += dt
        taus.append(tau)
        vals.append(v)
    return taus, vals


def _interp(taus: list[float], vals: list[float], x: float) -> float:
    """The piecewise-linear interpolant at ``x`` (``taus[0] <= x <= taus[-1]``)."""
    i = bisect.bisect_right(taus, x) - 1
    if i >= len(taus) - 1:
        return vals[-1]
    t0, t1 = taus[i], taus[i + 1]
    return vals[i] + (vals[i + 1] - vals[i]) * (x - t0) / (t1 - t0)


def _brute_max(taus: list[float], vals: list[float], lo: float, hi: float) -> float:
    inside = [v for t, v in zip(taus, vals, strict=True) if lo <= t <= hi]
    if lo > taus[0]:
        inside.append(_interp(taus, vals, lo))
    return max(inside)


def _brute_integral(taus: list[float], vals: list[float], lo: float, hi: float) -> float:
    """Exact integral of the interpolant over ``[lo, hi]``, segment by segment."""
    parts = []
    for i in range(len(taus) - 1):
        a, b = max(taus[i], lo), min(taus[i + 1], hi)
        if b > a:
            parts.append((b - a) * 0.5 * (_interp(taus, vals, a) + _interp(taus, vals, b)))
    return math.fsum(parts)


@settings(max_examples=150, deadline=None)
@given(samples=_samples, width=_width)
def test_moving_max_equals_brute_force(samples: list[tuple[float, float]],
                                       width: float) -> None:
    taus, vals = _abscissae(samples)
    window = MovingMax(width)
    for j in range(len(taus)):
        got = window.push(taus[j], vals[j])
        want = _brute_max(taus[:j + 1], vals[:j + 1], taus[j] - width, taus[j])
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)


@settings(max_examples=150, deadline=None)
@given(samples=_samples, width=_width)
def test_moving_arg_max_finds_the_maximum_and_its_payload(samples: list[tuple[float, float]],
                                                          width: float) -> None:
    # The payload is a known function of tau (3 tau - 1), so wherever the maximum lies,
    # sample or interpolated edge, the payload there is 3 tau_at - 1.
    taus, vals = _abscissae(samples)
    window, plain = MovingArgMax(width), MovingMax(width)
    for j in range(len(taus)):
        got = window.push(taus[j], vals[j], 3.0 * taus[j] - 1.0)
        assert got == plain.push(taus[j], vals[j])  # the same value, bit for bit
        lo = taus[j] - width
        assert max(lo, taus[0]) <= window.tau_at <= taus[j]
        assert _interp(taus[:j + 1], vals[:j + 1], window.tau_at) == pytest.approx(
            got, rel=1e-12, abs=1e-12)
        assert window.payload_at == pytest.approx(3.0 * window.tau_at - 1.0, abs=1e-9)
        # Among equal maxima the newest sample counts.
        inside = [t for t, v in zip(taus[:j + 1], vals[:j + 1], strict=True)
                  if t >= lo and v == got]
        if inside and window.tau_at != lo:
            assert window.tau_at == inside[-1]


@settings(max_examples=150, deadline=None)
@given(samples=_samples, width=_width)
def test_moving_integral_equals_brute_force(samples: list[tuple[float, float]],
                                            width: float) -> None:
    taus, vals = _abscissae(samples)
    window = MovingIntegral(width)
    for j in range(len(taus)):
        got = window.push(taus[j], vals[j])
        want = _brute_integral(taus[:j + 1], vals[:j + 1], taus[j] - width, taus[j])
        assert got == pytest.approx(want, rel=1e-9, abs=1e-9 * 100.0 * width)


@settings(max_examples=150, deadline=None)
@given(samples=_samples, delay=st.floats(min_value=0.0, max_value=3.0, allow_nan=False))
def test_delay_line_equals_brute_force(samples: list[tuple[float, float]], delay: float) -> None:
    taus, vals = _abscissae(samples)
    line = DelayLine(delay)
    for j in range(len(taus)):
        got = line.push(taus[j], vals[j])
        target = taus[j] - delay
        want = vals[0] if target <= taus[0] else _interp(taus[:j + 1], vals[:j + 1], target)
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_integral_of_a_known_function_on_non_uniform_samples() -> None:
    # int_{tau-W}^{tau} sin(s) ds = cos(tau - W) - cos(tau): independent of the samples.
    rng = random.Random(1)
    window = MovingIntegral(1.3)
    tau = 0.0
    for _ in range(20000):
        tau += rng.uniform(1e-4, 2e-3)
        got = window.push(tau, math.sin(tau))
    assert got == pytest.approx(math.cos(tau - 1.3) - math.cos(tau), abs=1e-6)


def test_integral_does_not_drift_after_a_huge_transient() -> None:
    # A spike of 1e12 passes through the window; the running sum would keep an error
    # of order ulp(1e12) ~ 1e-4 after it leaves, unless re-summed exactly.
    rng = random.Random(2)
    width, dt = 1.0, 1e-3
    window = MovingIntegral(width)
    taus, vals = [], []
    tau = 0.0
    for i in range(6000):
        tau += dt * rng.uniform(0.5, 1.5)
        v = 1e12 if i == 500 else rng.uniform(0.0, 1.0)
        taus.append(tau)
        vals.append(v)
        got = window.push(tau, v)
    want = _brute_integral(taus[-1500:], vals[-1500:], tau - width, tau)
    assert got == pytest.approx(want, rel=1e-13)


def test_moving_max_forgets_a_large_sample_after_one_window() -> None:
    window = MovingMax(1.0)
    window.push(0.0, 0.0)
    window.push(0.5, 10.0)
    assert window.push(1.0, 0.0) == 10.0
    # At tau = 1.75 the edge (0.75) lies between 0.5 (10) and 1.0 (0): interpolant 5.
    assert window.push(1.75, 0.0) == pytest.approx(5.0)
    assert window.push(2.5, 0.0) == 0.0


def test_repeated_tau_adds_a_zero_length_interval() -> None:
    window = MovingIntegral(1.0)
    window.push(0.0, 1.0)
    window.push(0.5, 1.0)
    assert window.push(0.5, 3.0) == pytest.approx(0.5)
    assert window.push(1.0, 3.0) == pytest.approx(0.5 + 1.5)


def test_moving_arg_max_takes_the_payload_of_an_interpolated_edge() -> None:
    window = MovingArgMax(1.0)
    window.push(0.0, 0.0, 0.0)
    window.push(0.5, 10.0, 2.0)
    assert window.push(1.0, 0.0, 4.0) == 10.0
    assert (window.tau_at, window.payload_at) == (0.5, 2.0)
    # At tau = 1.75 the edge (0.75) lies half-way between 0.5 and 1.0.
    assert window.push(1.75, 0.0, 6.0) == pytest.approx(5.0)
    assert window.tau_at == 0.75
    assert window.payload_at == pytest.approx(3.0)


@pytest.mark.parametrize("cls", [MovingMax, MovingIntegral, DelayLine, MovingArgMax],
                         ids=["max", "integral", "delay", "arg-max"])
def test_decreasing_tau_is_an_error(cls: type) -> None:
    window = cls(1.0)
    args = (0.0,) * (2 if cls is MovingArgMax else 1)
    window.push(1.0, *args)
    with pytest.raises(ValueError, match="tau must be non-decreasing"):
        window.push(0.5, *args)


@pytest.mark.parametrize(("cls", "bad", "match"), [
    (MovingMax, 0.0, "MovingMax width must be a finite number > 0"),
    (MovingArgMax, math.nan, "MovingArgMax width must be a finite number > 0"),
    (MovingIntegral, -1.0, "MovingIntegral width must be a finite number > 0"),
    (MovingIntegral, math.inf, "MovingIntegral width must be a finite number > 0"),
    (DelayLine, -0.1, "DelayLine delay must be a finite number >= 0"),
    (DelayLine, math.nan, "DelayLine delay must be a finite number >= 0"),
], ids=["max-zero", "arg-max-nan", "integral-negative", "integral-inf", "delay-negative",
        "delay-nan"])
def test_bad_width_is_rejected(cls: type, bad: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        cls(bad)


@pytest.mark.parametrize("cls", [MovingMax, MovingIntegral, DelayLine, MovingArgMax],
                         ids=["max", "integral", "delay", "arg-max"])
def test_snapshot_is_independent_and_reusable(cls: type) -> None:
    rng = random.Random(3)
    window = cls(0.2)
    extra = (1.5,) if cls is MovingArgMax else ()
    tau = 0.0
    for _ in range(300):
        tau += rng.uniform(1e-3, 1e-2)
        window.push(tau, rng.uniform(-1, 1), *extra)
    snap = window.snapshot()
    future = [(tau + 0.005 * (i + 1), rng.uniform(-1, 1), *extra) for i in range(200)]
    first = [window.push(*sample) for sample in future]
    for _ in range(2):  # restoring twice gives the same continuation twice
        window.restore(snap)
        assert [window.push(*sample) for sample in future] == first
    window.reset()  # a reset window has no history: one sample at tau = 0
    assert window.push(0.0, 2.0, *extra) == (0.0 if cls is MovingIntegral else 2.0)
