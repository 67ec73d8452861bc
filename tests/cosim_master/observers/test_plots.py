"""ScanRatePlotObserver: a bounded min/max decimation that keeps the envelope, and a figure."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread

from cosim_master.observers import ScanRatePlotObserver

from .support import feed, make_info, raster_rows, status_for


def surface(x, y):
    return 0.0 * x


def test_decimation_keeps_each_buckets_extremes(tmp_path):
    info = make_info(tmp_path, n_lines=20)
    rows = raster_rows(info, surface, d_tau=1e-5)  # ~20k rows, 10x more than kept
    observer = ScanRatePlotObserver(max_points=400)
    feed(observer, info, rows, block_size=999)
    tau, values = observer.decimated()
    assert len(tau) <= 400 and all(len(v) == len(tau) for v in values.values())
    assert set(values) == {"eps", "eps_hat", "L_e"}
    # Independent truth: bucket every row by its tau and take numpy's min and max.
    # (Bucket b is floor(tau * buckets / tau_end), as documented.)
    bucket = np.minimum(np.floor(rows[:, 1] * (200 / info.tau_end)).astype(int), 199)
    for name, index in (("eps", 2), ("eps_hat", 3), ("L_e", 5)):
        want = np.ravel([[rows[bucket == b, index].min(), rows[bucket == b, index].max()]
                         for b in np.unique(bucket)])
        np.testing.assert_array_equal(values[name], want)
    centres = (np.unique(bucket) + 0.5) * info.tau_end / 200
    np.testing.assert_allclose(tau, np.repeat(centres, 2))
    # The envelope of the dither survives: global extremes are kept exactly.
    assert values["eps"].max() == rows[:, 2].max() and values["eps"].min() == rows[:, 2].min()


def test_memory_does_not_depend_on_rows(tmp_path):
    """What the observer holds after its blocks, measured, is the same for 1k and 20k rows."""
    import tracemalloc

    info = make_info(tmp_path, n_lines=20)
    rows = raster_rows(info, surface, d_tau=1e-5)
    buffer = np.empty((500, rows.shape[1]))

    def held(n_rows: int) -> int:
        observer = ScanRatePlotObserver(max_points=1000)
        tracemalloc.start()
        try:
            observer.simulation_initialized(info)
            for start in range(0, n_rows, len(buffer)):
                n = min(len(buffer), n_rows - start)
                buffer[:n] = rows[start:start + n]
                observer.block_complete(buffer[:n])
            return tracemalloc.get_traced_memory()[0]
        finally:
            tracemalloc.stop()

    short, long = held(1000), held(len(rows))
    assert len(rows) > 15_000  # 19k more rows of 6 floats: ~0.9 MB if they were kept
    assert long - short < 20_000
    assert long < 2 * 500 * 3 * 8 + 20_000  # two (buckets x signals) arrays and change


def test_png_is_written_with_set_point(tmp_path, monkeypatch):
    """The PNG shows the set point: a dashed line at L_e = e_z* across the lower panel.

    Found in the pixels: the figure is drawn with and without a set point, and along the
    image row where the lower panel's y = e_z* lies, only the one with it is dark over
    most of the panel's width.
    """
    from matplotlib.figure import Figure

    drawn = []
    savefig = Figure.savefig

    def keep(self, *args, **kwargs):
        savefig(self, *args, **kwargs)
        drawn.append(self)

    monkeypatch.setattr(Figure, "savefig", keep)
    images = {}
    for name, e_z_star in (("with", 4.0), ("without", None)):
        info = make_info(tmp_path / name, n_lines=20, e_z_star=e_z_star)
        observer = ScanRatePlotObserver()
        feed(observer, info, raster_rows(info, surface))
        assert observer.path == tmp_path / name / "scan_rate.png"
        images[name] = imread(observer.path)
    pixels = images["with"]
    assert pixels.shape[:2] == (720, 960)  # 8 x 6 in at 120 dpi
    assert len(np.unique(pixels.reshape(-1, pixels.shape[-1]), axis=0)) > 50
    fig = drawn[0]
    bottom = fig.axes[1]
    assert "$e_z^*$ = 4 nm" in [t.get_text() for t in bottom.get_legend().get_texts()]
    fig.set_dpi(120)  # where savefig drew it: pixels of the PNG, origin at the bottom
    x0, x1 = bottom.get_xlim()
    (left, y), (right, _) = bottom.transData.transform([(x0, 4.0), (x1, 4.0)])
    row = int(np.rint(720 - y))
    cols = slice(int(left) + 5, int(right) - 5)

    def dark(image: np.ndarray) -> float:
        band = image[row - 1:row + 2, cols, :3].mean(axis=2) < 0.3
        return float(band.any(axis=0).mean())  # dark somewhere in the 3-pixel band

    assert dark(images["with"]) > 0.4, dark(images["with"])  # dashed: half of it ink
    assert dark(images["without"]) < 0.1, dark(images["without"])


def test_optional_columns_may_be_missing(tmp_path):
    names = ("time", "tau", "eps")
    info = make_info(tmp_path, names=names, units=("s", "s", "1"), e_z_star=None)
    rows = raster_rows(make_info(tmp_path), surface)[:, :3]
    observer = ScanRatePlotObserver()
    feed(observer, info, rows)
    assert set(observer.decimated()[1]) == {"eps"}
    assert observer.path.exists()


def test_without_eps_it_warns_and_steps_aside(tmp_path):
    info = make_info(tmp_path, names=("time", "tau"), units=("s", "s"))
    observer = ScanRatePlotObserver()
    with pytest.warns(RuntimeWarning, match="eps"):
        feed(observer, info, np.zeros((10, 2)))
    assert observer.path is None and list(tmp_path.iterdir()) == []


def test_unknown_tau_end_merges_buckets_as_tau_grows(tmp_path):
    known = make_info(tmp_path, n_lines=20)
    rows = raster_rows(known, surface, d_tau=1e-5)
    info = make_info(tmp_path, n_lines=20, tau_end=float("nan"))
    observer = ScanRatePlotObserver(max_points=400)
    feed(observer, info, rows, block_size=512)
    tau, values = observer.decimated()
    # The range doubled from T_l = 0.01 until it held tau = 0.195: five merges to 0.32, and
    # 0.195 / 0.32 of the 200 buckets in use.
    assert observer._range == pytest.approx(0.32)
    assert len(tau) == 2 * int(np.ceil(0.195 / 0.32 * 200))
    # Independent truth for the final bucket width, as for a known range.
    bucket = np.minimum(np.floor(rows[:, 1] * (200 / 0.32)).astype(int), 199)
    want = np.ravel([[rows[bucket == b, 2].min(), rows[bucket == b, 2].max()]
                     for b in np.unique(bucket)])
    np.testing.assert_array_equal(values["eps"], want)
    assert observer.path.exists()


def test_failed_run_still_plots_what_it_has(tmp_path):
    info = make_info(tmp_path, n_lines=20)
    rows = raster_rows(info, surface)[:500]
    feed(ScanRatePlotObserver(), info, rows,
         status=status_for(rows, ok=False, reason="interrupted"))
    assert (tmp_path / "scan_rate.png").stat().st_size > 10_000


def test_nan_and_out_of_range_tau_do_not_break_it(tmp_path):
    info = make_info(tmp_path, n_lines=20)
    rows = raster_rows(info, surface)[:100].copy()
    rows[5, 1] = np.nan
    rows[6, 1] = -1.0
    rows[7, 1] = 10 * info.tau_end
    rows[8, 2] = np.nan
    observer = ScanRatePlotObserver(max_points=100)
    feed(observer, info, rows)
    _, values = observer.decimated()
    assert np.isnan(values["eps"]).any()  # the NaN shows as a gap in its bucket
    assert np.isfinite(values["eps_hat"]).all()
