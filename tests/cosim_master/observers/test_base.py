"""The observer contract: RunInfo checks, scan indexing, and what every observer promises."""

from __future__ import annotations

import dataclasses
import gc
import io
import tracemalloc
import weakref

import numpy as np
import pytest

from cosim_master.observers import (
    AfmImageObserver,
    Observer,
    ProgressObserver,
    ScanRatePlotObserver,
    SummaryObserver,
    TimeSeriesCsvObserver,
    TimeSeriesNpyObserver,
    default_observers,
    scan_index,
)

from .support import NAMES, feed, make_info, raster_rows, status_for

ALL = {
    "csv": lambda: TimeSeriesCsvObserver(),
    "images": lambda: AfmImageObserver(),
    "plot": lambda: ScanRatePlotObserver(),
    "summary": lambda: SummaryObserver(),
    "progress": lambda: ProgressObserver(stream=io.StringIO()),
}


def surface(x, y):
    return -(15.0 * y + 70.0) * x


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"names": ("tau", "time")}, "must start with"),
        ({"units": ("s",)}, "9 names but 1 units"),
        ({"names": ("time", "tau", "eps", "eps"), "units": ("s",) * 4}, "duplicate"),
        ({"tau_end": 0.0}, "tau_end must be positive"),
        ({"tau_end": float("inf")}, "tau_end must be positive"),
        ({"line_period": -1.0}, "line_period"),
        ({"scans": 0}, "scans must be at least 1"),
    ],
    ids=["order", "units", "duplicate", "tau_end0", "tau_end_inf", "line_period", "scans"],
)
def test_run_info_rejects_inconsistent_fields(tmp_path, change, message):
    with pytest.raises(ValueError, match=message):
        make_info(tmp_path, **change)


def test_run_info_accepts_unknown_scan_geometry(tmp_path):
    nan = float("nan")
    info = make_info(tmp_path, tau_end=nan, line_period=nan, scan_size=nan, n_lines=0)
    assert not info.tau_end_known
    assert make_info(tmp_path).tau_end_known


def test_run_info_is_frozen_and_knows_units(tmp_path):
    info = make_info(tmp_path, scans=2)
    assert info.unit("p_z") == "nm" and info.unit("p_x") == "um"
    assert info.tau_per_scan == pytest.approx(info.tau_end / 2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        info.scans = 3


def test_scan_index_boundaries(tmp_path):
    info = make_info(tmp_path, scans=3, tau_end=3.0)
    tau = np.array([-1.0, 0.0, 0.999, 1.0, 2.5, 3.0, 3.5, np.nan, np.inf])
    assert scan_index(tau, info).tolist() == [0, 0, 0, 1, 2, 2, 2, 0, 2]


def test_base_observer_hooks_are_no_ops(tmp_path):
    info = make_info(tmp_path)
    feed(Observer(), info, raster_rows(info, surface)[:10])
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", list(ALL), ids=list(ALL))
def test_finish_without_start_is_harmless(tmp_path, name):
    ALL[name]().finished(status_for(np.empty((0, len(NAMES))), ok=False, reason="no start"))


@pytest.mark.parametrize("name", list(ALL), ids=list(ALL))
def test_no_reference_to_a_block_is_kept(tmp_path, name):
    info = make_info(tmp_path)
    observer = ALL[name]()
    observer.simulation_initialized(info)
    block = raster_rows(info, surface)[:4096].copy()
    observer.block_complete(block)
    ref = weakref.ref(block)
    del block
    gc.collect()
    assert ref() is None
    observer.finished(status_for(np.zeros((1, len(NAMES)))))


def test_memory_stays_flat_however_many_blocks(tmp_path):
    info = make_info(tmp_path, n_lines=50)
    rows = raster_rows(info, surface)
    block = np.empty((4096, len(NAMES)))
    observers = [make() for make in ALL.values()]
    for observer in observers:
        observer.simulation_initialized(info)

    def run(n_blocks):
        for k in range(n_blocks):
            start = (k * 4096) % (len(rows) - 4096)
            block[:] = rows[start:start + 4096]
            for observer in observers:
                observer.block_complete(block)

    run(2)  # warm up: first-call allocations, caches
    tracemalloc.start()
    run(3)
    after_few, _ = tracemalloc.get_traced_memory()
    run(12)  # 49k more rows: 3.5 MB of float64 if an observer kept them
    after_many, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert after_many - after_few < 64_000
    assert peak < 8_000_000  # per-block temporaries only
    for observer in observers:
        observer.finished(status_for(rows))


def test_default_set_writes_every_result(tmp_path):
    info = make_info(tmp_path, n_lines=20)
    stream = io.StringIO()
    observers = default_observers(stream=stream, resolution=16)
    assert [type(o) for o in observers] == [
        TimeSeriesNpyObserver, AfmImageObserver, ScanRatePlotObserver, SummaryObserver,
        ProgressObserver]
    feed(observers, info, raster_rows(info, surface))
    written = {p.name for p in tmp_path.iterdir()}
    assert written == {"timeseries.npy", "timeseries.json", "topography.gsf", "topography.png",
                       "deflection.gsf", "deflection.png", "scan_rate.png", "summary.json"}
    assert "scan complete" in stream.getvalue()
    assert observers[1].images[0].values_nm.shape == (16, 16)


def test_default_set_writes_where_it_is_told(tmp_path):
    info = make_info(tmp_path / "info_dir", n_lines=10)
    feed(default_observers(tmp_path / "elsewhere", quiet=True), info,
         raster_rows(info, surface))
    assert len(list((tmp_path / "elsewhere").iterdir())) == 8  # timeseries.json too
    assert not (tmp_path / "info_dir").exists()


def test_default_set_can_be_trimmed():
    observers = default_observers(timeseries="none", images=False, plot=False, quiet=True)
    assert [type(o) for o in observers] == [SummaryObserver, ProgressObserver]
