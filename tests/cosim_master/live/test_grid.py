"""The live images are the final images' pixels (before the empty ones are filled)."""

from __future__ import annotations

import base64
from pathlib import Path

import numpy as np
import pytest

from cosim_master.live.grid import MAX_DISPLAY_PIXELS, LiveGrid
from cosim_master.observers.base import RunStatus
from cosim_master.observers.images import AfmImageObserver

from .synthetic import rows, run_info


@pytest.mark.parametrize("pattern", ["sinusoidal_raster", "spiral"])
def test_every_filled_pixel_equals_the_final_image(pattern: str, tmp_path: Path) -> None:
    info = run_info(pattern, scans=2, output_dir=tmp_path / "final")
    tau = np.linspace(0, info.tau_end * 0.75, 30000)  # the second scan half done
    data = rows(info, tau)
    final, live = AfmImageObserver(), LiveGrid()
    final.simulation_initialized(info)
    live.simulation_initialized(run_info(pattern, scans=2, output_dir=tmp_path / "live"))
    for observer in (final, live):
        for block in np.array_split(data, 7):
            observer.block_complete(block)
    status = RunStatus(ok=False, reason="stop time reached", steps=len(tau), t_end=1.0,
                       tau_end=float(tau[-1]), wall_time_s=1.0)
    final.finished(status)
    live.finished(status)
    assert len(final.images) == 4 and not (tmp_path / "live").exists()  # live writes nothing
    assert live.unavailable is None and live.resolution == info.n_lines
    for image in final.images:
        topography, deflection, filled = live.pixel_means(image.scan - 1)
        values = topography if image.channel == "topography" else deflection
        reached = ~image.interpolated
        np.testing.assert_array_equal(values[reached], image.values_nm[reached])
        assert np.isnan(values[image.interpolated]).all()
        assert filled == reached.sum()


def test_a_fine_grid_is_pooled_to_the_mean_of_its_samples() -> None:
    info = run_info("spiral", n_lines=600)
    tau = np.linspace(0, info.tau_end, 200000)
    data = rows(info, tau)
    live = LiveGrid()
    live.simulation_initialized(info)
    live.block_complete(data)
    topography, _, _ = live.pixel_means(0)
    pool = 3  # ceil(600 / 256)
    assert topography.shape == (200, 200) and 600 / pool <= MAX_DISPLAY_PIXELS
    x, y, h = data[:, 6], data[:, 7], -data[:, 8]
    edges = np.linspace(-2, 2, 601)[::pool]
    sums, _, _ = np.histogram2d(y, x, bins=[edges, edges], weights=h)
    counts, _, _ = np.histogram2d(y, x, bins=[edges, edges])
    with np.errstate(invalid="ignore"):
        expected = sums / counts
    np.testing.assert_allclose(topography, expected, rtol=1e-9, atol=1e-9, equal_nan=True)


def test_a_run_without_positions_says_why_there_are_no_images() -> None:
    info = run_info(names=("time", "tau", "eps"), units=("s", "s", "1"))
    live = LiveGrid()
    live.simulation_initialized(info)
    assert "does not record" in live.unavailable and "p_x" in live.unavailable


def decode(b64: str) -> np.ndarray:
    return np.frombuffer(base64.b64decode(b64), dtype="<f4")
