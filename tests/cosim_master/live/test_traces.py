"""Thinned traces and the lateness histogram, against direct computation on every row."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim_master.live.traces import LatenessHistogram, TraceDecimator


def _feed(dec: TraceDecimator, tau: np.ndarray, cols: dict[str, np.ndarray],
          cuts: list[int]) -> dict[str, np.ndarray]:
    for a, b in zip([0, *cuts], [*cuts, len(tau)], strict=True):
        dec.add(tau[a:b], {k: v[a:b] for k, v in cols.items()})
    return dec.arrays()


def _data(n: int = 20000, seed: int = 3) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    tau = np.cumsum(rng.uniform(0.5e-5, 1.5e-5, n))  # non-uniform, increasing
    return tau, {"eps": np.sin(200 * tau), "late": rng.exponential(1e-5, n)}


def test_one_point_per_interval_first_sample_and_maximum() -> None:
    tau, cols = _data()
    spacing = 0.002
    out = _feed(TraceDecimator(spacing, ["eps"], ["late"]), tau, cols, cuts=[1234, 1240, 9999])
    bins = np.floor(tau / spacing).astype(int)
    firsts = np.flatnonzero(np.diff(bins, prepend=-1))
    np.testing.assert_array_equal(out["tau"], tau[firsts])
    np.testing.assert_array_equal(out["eps"], cols["eps"][firsts])
    maxima = [cols["late"][bins == b].max() for b in bins[firsts]]
    np.testing.assert_array_equal(out["late"], maxima)


def test_the_batches_do_not_matter() -> None:
    tau, cols = _data()
    whole = _feed(TraceDecimator(0.001, ["eps"], ["late"]), tau, cols, cuts=[])
    parts = _feed(TraceDecimator(0.001, ["eps"], ["late"]), tau, cols,
                  cuts=list(range(7, len(tau), 97)))
    for name in whole:
        np.testing.assert_array_equal(parts[name], whole[name], err_msg=name)


def test_a_long_run_halves_its_points_and_keeps_every_peak() -> None:
    tau, cols = _data(n=50000)
    cols["late"][31337] = 1.0  # one stall
    dec = TraceDecimator(1e-4, ["eps"], ["late"], max_points=300)
    out = _feed(dec, tau, cols, cuts=list(range(500, len(tau), 500)))
    assert len(out["tau"]) <= 300
    assert dec.spacing > 1e-4 and math.log2(dec.spacing / 1e-4).is_integer()
    assert out["tau"][0] == tau[0] and out["tau"][-1] > 0.9 * tau[-1]
    assert out["late"].max() == 1.0
    assert np.all(np.diff(out["tau"]) > 0)


def test_lateness_percentiles_are_bin_edges_above_the_true_value() -> None:
    rng = np.random.default_rng(5)
    values = rng.lognormal(math.log(20e-6), 1.0, 100000)
    hist = LatenessHistogram()
    for part in np.array_split(values, 13):
        hist.add(part)
    assert hist.count == len(values) and hist.maximum == values.max()
    for q in (50, 99, 99.9):
        true = np.percentile(values, q, method="inverted_cdf")
        assert true <= hist.percentile(q) <= true * 10 ** (1 / 20) * (1 + 1e-12), q
    assert math.isnan(LatenessHistogram().percentile(50))


def test_a_bad_spacing_is_refused() -> None:
    with pytest.raises(ValueError, match="positive tau interval"):
        TraceDecimator(math.nan, ["eps"])
