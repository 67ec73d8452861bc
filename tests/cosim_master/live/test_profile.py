"""The last line's profile: the line before the current one, along the right axis."""

from __future__ import annotations

import numpy as np
import pytest

from cosim_master.live.profile import LineProfile

from .synthetic import LINE_PERIOD, height, rows, run_info


def _profile(pattern: str, max_points: int = 100000) -> LineProfile:
    info = run_info(pattern)
    names = info.names
    return LineProfile(pattern, LINE_PERIOD, (1, names.index("p_x"), names.index("p_z"),
                                              names.index("e_z")), (1.0, 1.0, 1.0),
                       max_points=max_points)


@pytest.mark.parametrize("cuts", [[], [3], list(range(1, 6000, 333))],
                         ids=["one-batch", "two-batches", "many-batches"])
def test_a_raster_line_is_height_against_x_split_into_trace_and_retrace(cuts: list[int]) -> None:
    info = run_info("sinusoidal_raster")
    tau = np.arange(6050) * 1e-5  # lines 0 .. 5 and the start of line 6
    data = rows(info, tau)
    profile = _profile("sinusoidal_raster")
    for a, b in zip([0, *cuts], [*cuts, len(tau)], strict=True):
        profile.add(data[a:b])
    latest = profile.latest()
    assert latest is not None and latest["line"] == 5
    line = data[np.floor(tau / LINE_PERIOD) == 5]
    x, y = line[:, info.names.index("p_x")], line[:, info.names.index("p_y")]
    np.testing.assert_array_equal(latest["x"], x)
    np.testing.assert_allclose(latest["height"], height(x, y) - line[:, 4], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(latest["deflection"], line[:, 4])
    # Trace: x rises over the first half line, retrace falls back.
    split = latest["split"]
    assert np.all(np.diff(latest["x"][:split]) > 0) and np.all(np.diff(latest["x"][split:]) < 0)
    assert latest["x_label"] == "x (µm)"


def test_a_spiral_line_is_one_revolution_in_degrees() -> None:
    info = run_info("spiral")
    tau = np.arange(3500) * 1e-5
    profile = _profile("spiral")
    profile.add(rows(info, tau))
    latest = profile.latest()
    assert latest["line"] == 2 and latest["split"] is None
    assert latest["x"][0] == pytest.approx(0.0, abs=0.1) and 359 < latest["x"][-1] < 360


def test_no_profile_before_the_first_line_ends_and_long_lines_are_thinned() -> None:
    info = run_info("sinusoidal_raster")
    profile = _profile("sinusoidal_raster", max_points=250)
    profile.add(rows(info, np.arange(999) * 1e-5))
    assert profile.latest() is None
    profile.add(rows(info, np.arange(999, 1500) * 1e-5))
    latest = profile.latest()
    assert latest["line"] == 0 and 125 <= len(latest["x"]) <= 250
