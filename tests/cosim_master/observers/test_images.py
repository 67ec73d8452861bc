"""AfmImageObserver: images gridded from the actual path equal the surface it scanned."""

from __future__ import annotations

import numpy as np
import pytest
from gsffile import read_gsf
from matplotlib.image import imread

from cosim_master.observers import AfmImageObserver

from .support import feed, make_info, raster_rows, spiral_rows, status_for


def scenario_one(x, y):
    """Scenario One's tilted, bent plane (nm, x and y in um)."""
    return -(15.0 * y + 70.0) * x


def plane(x, y):
    return 20.0 * x - 10.0 * y + 5.0


def pixel_range(surface, info, res):
    """Min and max of a bilinear surface over every pixel (attained at its corners)."""
    edges = np.linspace(-info.scan_size / 2, info.scan_size / 2, res + 1)
    corners = [surface(edges[None, i:res + i], edges[j:res + j, None])
               for i in (0, 1) for j in (0, 1)]
    return np.min(corners, axis=0), np.max(corners, axis=0)


def pixel_centres(info, res):
    pixel = info.scan_size / res
    c = -info.scan_size / 2 + (np.arange(res) + 0.5) * pixel
    return np.meshgrid(c, c)  # x varies along columns, y along rows


def by_channel(observer, channel, scan=1):
    (image,) = [i for i in observer.images if i.channel == channel and i.scan == scan]
    return image


def test_raster_topography_and_deflection_lie_within_each_pixel(tmp_path):
    info = make_info(tmp_path)
    observer = AfmImageObserver()
    feed(observer, info, raster_rows(info, scenario_one, deflection=plane))
    for channel, surface in (("topography", scenario_one), ("deflection", plane)):
        image = by_channel(observer, channel)
        assert image.values_nm.shape == (info.n_lines, info.n_lines)
        # A pixel's value is a mean of the surface over samples inside the pixel, so it lies
        # between the surface's extremes over the pixel; a transposed or flipped image,
        # or a wrong sign of p_z, would not.
        low, high = pixel_range(surface, info, info.n_lines)
        sampled = ~image.interpolated
        assert np.all(image.values_nm[sampled] >= low[sampled] - 1e-9)
        assert np.all(image.values_nm[sampled] <= high[sampled] + 1e-9)
        # At one pixel per line, the sinusoidal raster skips a few pixels where the lines
        # turn (y moves ~0.8 pixel per half line mid-scan); interpolation closes them.
        assert 0 < image.interpolated.sum() < 0.05 * image.interpolated.size
        x, y = pixel_centres(info, info.n_lines)
        error = np.abs(image.values_nm - surface(x, y))
        assert error[image.interpolated].max() < 2 * np.max(high - low)


def test_spiral_holes_are_interpolated_and_corners_filled(tmp_path):
    info = make_info(tmp_path, pattern="spiral", n_lines=25, tau_end=0.25)
    res = 100  # finer than the ring spacing: empty pixels between the rings
    observer = AfmImageObserver(resolution=res)
    feed(observer, info, spiral_rows(info, plane))
    image = by_channel(observer, "topography")
    x, y = pixel_centres(info, res)
    radius = np.hypot(x, y)
    inner = radius < 0.9 * info.scan_size / 2
    assert np.isfinite(image.values_nm).all()
    assert image.interpolated[inner].sum() > 0.2 * inner.sum()  # there were holes to fill
    pixel = info.scan_size / res
    corner = radius > info.scan_size / 2 + pixel / np.sqrt(2)  # no point of the pixel in reach
    assert image.interpolated[corner].all()
    # Linear interpolation reproduces a plane exactly, so filled pixels inherit only the
    # binning error of their neighbours: half a pixel times the gradient in x and y.
    binning = (20.0 + 10.0) * pixel / 2
    assert np.max(np.abs(image.values_nm - plane(x, y))[inner]) <= binning + 1e-9
    # Outside the hull (corners) the value is copied from the nearest filled pixel.
    low, high = np.min(image.values_nm[~image.interpolated]), np.max(
        image.values_nm[~image.interpolated])
    corners = image.values_nm[corner]
    assert np.all((corners >= low) & (corners <= high))


def test_gsf_reads_back_with_geometry_units_and_values(tmp_path):
    info = make_info(tmp_path, n_lines=20)
    observer = AfmImageObserver(resolution=32)
    feed(observer, info, raster_rows(info, scenario_one, deflection=plane, d_tau=1e-5))
    for channel in ("topography", "deflection"):
        image = by_channel(observer, channel)
        assert image.gsf_path == tmp_path / f"{channel}.gsf"
        data, meta = read_gsf(image.gsf_path)
        assert data.shape == (32, 32)
        assert meta["XReal"] == pytest.approx(4e-6) and meta["YReal"] == pytest.approx(4e-6)
        assert meta["XOffset"] == pytest.approx(-2e-6) and meta["YOffset"] == pytest.approx(-2e-6)
        assert meta["XYUnits"] == "m" and meta["ZUnits"] == "m"
        assert channel.capitalize() in meta["Title"]
        assert int(meta["FilledPixels"]) == image.interpolated.sum()
        np.testing.assert_allclose(data, image.values_nm * 1e-9, rtol=1e-6)
    # Row 0 is y = -L/2 (Gwyddion's y axis): the scenario-one surface is least steep there.
    topography, _ = read_gsf(tmp_path / "topography.gsf")
    slope_bottom = topography[0, -1] - topography[0, 0]
    slope_top = topography[-1, -1] - topography[-1, 0]
    assert slope_top < slope_bottom < 0  # -(15 y + 70) x: -40 nm/um at y = -2, -100 at +2


def test_pngs_are_real_images(tmp_path):
    info = make_info(tmp_path, n_lines=20)
    observer = AfmImageObserver()
    feed(observer, info, raster_rows(info, scenario_one, deflection=plane))
    for image in observer.images:
        pixels = imread(image.png_path)
        assert pixels.shape[0] > 300 and pixels.shape[1] > 300
        # A colour map, axes and a colour bar: many distinct colours, not a blank canvas.
        colours = np.unique(pixels.reshape(-1, pixels.shape[-1]), axis=0)
        assert len(colours) > 100


def test_each_scan_gets_its_own_images(tmp_path):
    info = make_info(tmp_path, n_lines=20, scans=2)
    rows = raster_rows(info, scenario_one)
    # The second scan sees the sample 10 nm lower (e.g. drift): p_z is 10 nm higher.
    second = rows[:, 1] >= info.tau_per_scan
    rows[second, 8] += 10.0
    observer = AfmImageObserver()
    feed(observer, info, rows)
    first, back = by_channel(observer, "topography", 1), by_channel(observer, "topography", 2)
    assert first.gsf_path.name == "topography_scan1.gsf"
    assert back.png_path.name == "topography_scan2.png"
    assert (tmp_path / "deflection_scan2.gsf").exists()
    # Rows of scan 1 never leak into scan 2: the offset is exact, up to the binning error
    # (the back scan visits the pixels at other points).
    low, high = pixel_range(scenario_one, info, 20)
    for image, offset in ((first, 0.0), (back, 10.0)):
        assert np.all(image.values_nm >= low - offset - 1e-9)
        assert np.all(image.values_nm <= high - offset + 1e-9)
    assert first.samples + back.samples == len(rows)


def test_samples_outside_or_nonfinite_are_dropped_and_counted(tmp_path):
    info = make_info(tmp_path, n_lines=10)
    rows = raster_rows(info, plane)
    rows[:100, 6] *= 1.1  # overshoot past the extent
    rows[200, 8] = np.nan
    observer = AfmImageObserver()
    feed(observer, info, rows)
    outside = int(np.count_nonzero(np.abs(rows[:100, 6]) > 2.0))
    assert outside > 0
    assert observer.samples_outside == outside
    assert observer.samples_nonfinite == 1
    assert by_channel(observer, "topography").samples == len(rows) - outside - 1


def test_units_are_converted(tmp_path):
    info_nm = make_info(tmp_path / "nm", n_lines=10)
    units = list(info_nm.units)
    units[6:9] = ["nm", "nm", "um"]  # positions in nm, Z in um
    info_other = make_info(tmp_path / "other", n_lines=10, units=tuple(units))
    rows = raster_rows(info_nm, plane)
    converted = rows.copy()
    converted[:, 6:8] *= 1e3
    converted[:, 8] *= 1e-3
    a, b = AfmImageObserver(), AfmImageObserver()
    feed(a, info_nm, rows)
    feed(b, info_other, converted)
    np.testing.assert_allclose(by_channel(b, "topography").values_nm,
                               by_channel(a, "topography").values_nm, rtol=1e-12)


def test_without_positions_or_scan_size_it_warns_and_steps_aside(tmp_path):
    info = make_info(tmp_path, names=("time", "tau", "eps"), units=("s", "s", "1"))
    observer = AfmImageObserver()
    with pytest.warns(RuntimeWarning, match="does not record"):
        observer.simulation_initialized(info)
    observer.block_complete(np.zeros((5, 3)))
    observer.finished(status_for(np.zeros((5, 3))))
    info = make_info(tmp_path, scan_size=float("nan"))
    with pytest.warns(RuntimeWarning, match="scan size is unknown"):
        feed(observer, info, raster_rows(make_info(tmp_path), plane)[:100])
    assert observer.images == [] and list(tmp_path.iterdir()) == []


def test_undeclared_units_are_taken_from_the_contract(tmp_path):
    info = make_info(tmp_path, n_lines=10)
    blank = make_info(tmp_path / "blank", n_lines=10, units=(*info.units[:6], "", "", ""))
    rows = raster_rows(info, plane)
    a, b = AfmImageObserver(), AfmImageObserver()
    feed(a, info, rows)
    with pytest.warns(RuntimeWarning, match="declares no unit"):
        feed(b, blank, rows)
    np.testing.assert_array_equal(a.images[0].values_nm, b.images[0].values_nm)


def test_an_unknown_unit_is_an_error(tmp_path):
    units = (*make_info(tmp_path).units[:6], "furlong", "um", "nm")
    with pytest.raises(ValueError, match="furlong"):
        AfmImageObserver().simulation_initialized(make_info(tmp_path, units=units))


def test_output_dir_and_unknown_line_count(tmp_path):
    info = make_info(tmp_path, n_lines=0, tau_end=0.095)
    observer = AfmImageObserver(output_dir=tmp_path / "images")
    feed(observer, info, raster_rows(make_info(tmp_path, n_lines=10), plane))
    assert observer.images[0].values_nm.shape == (100, 100)
    assert (tmp_path / "images" / "topography.gsf").exists()


def test_no_samples_no_images(tmp_path):
    info = make_info(tmp_path)
    observer = AfmImageObserver()
    feed(observer, info, np.empty((0, len(info.names))))
    assert observer.images == []
    assert not list(tmp_path.glob("*.gsf"))


def test_a_failed_scan_is_imaged_and_said_incomplete(tmp_path):
    info = make_info(tmp_path, n_lines=20, scans=2)
    rows = raster_rows(info, scenario_one)
    rows = rows[rows[:, 1] < 1.5 * info.tau_per_scan]  # died half way through scan 2
    observer = AfmImageObserver()
    feed(observer, info, rows, status=status_for(rows, ok=False, reason="plant: NaN"))
    assert {(i.channel, i.scan) for i in observer.images} == {
        (c, s) for c in ("topography", "deflection") for s in (1, 2)}
    titles = {i.scan: read_gsf(i.gsf_path)[1]["Title"] for i in observer.images}
    assert "incomplete" not in titles[1] and "incomplete" in titles[2]
    # The unvisited half of scan 2 was filled from the visited half: a lot of it.
    assert by_channel(observer, "topography", 2).interpolated.mean() > 0.3
