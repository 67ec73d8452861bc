"""eps_bar, k_Sz and the closed-loop refusals, against polynomial roots, scipy and simulation."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy import signal

from plant_models.actuators import (
    COEFFICIENT_SETS,
    UnstableModelWarning,
    x_actuator,
    y_actuator,
    z_actuator,
)
from plant_models.controllers import IntegralController, xy_controllers
from plant_models.scan_patterns import (
    Cycloid,
    Lissajous,
    SinusoidalRaster,
    Spiral,
    TriangularRaster,
)
from plant_models.stability import (
    ClosedLoopUnstableError,
    EpsRangeError,
    check_closed_loop,
    check_eps_range,
    closed_loop_poles,
    xy_stability_limit,
    z_sensitivity,
    z_sensitivity_slope,
)
from tests.claims import assert_printed

H = 1e-4
PATTERNS = [SinusoidalRaster(), TriangularRaster(), Spiral(), Cycloid(), Lissajous(),
            SinusoidalRaster(n_lines=256), Spiral(n_lines=50)]
PATTERN_IDS = ["raster", "triangular", "spiral", "cycloid", "lissajous", "raster-N256",
               "spiral-N50"]


def char_roots(axis, ctrl, eps):
    """Closed-loop poles from 1 + G_o G_c = 0 with numpy.roots (independent of state space)."""
    pn, pd = COEFFICIENT_SETS["published"][axis]
    cn, cd = ctrl.transfer_function(eps)
    return np.roots(np.polyadd(np.polymul(cd, pd), np.polymul(cn, pn)))


def test_paper_values_raster_and_spiral():
    # NOTES.md: raster N = 100 about 0.24 (Y limits, X alone about 0.69), spiral about 0.25.
    raster = xy_stability_limit(SinusoidalRaster())
    assert raster.limiting_axis == "y"
    assert raster.eps_bar == raster.per_axis["y"]
    assert 0.235 < raster.per_axis["y"] < 0.245
    assert 0.68 < raster.per_axis["x"] < 0.70
    spiral = xy_stability_limit(Spiral())
    assert 0.245 < spiral.eps_bar < 0.255
    assert spiral.eps_bar == min(spiral.per_axis.values())


# README, "Stability limits": X / Y -> eps_bar, continuous and sampled at 10 kHz (N = 100).
README_LIMITS = {
    "raster": (SinusoidalRaster(), ("0.692", "0.239", "0.239"), ("0.620", "0.222", "0.222")),
    "spiral": (Spiral(), ("0.252", "0.268", "0.252"), ("0.237", "0.251", "0.237")),
    "cycloid": (Cycloid(), ("0.692", "0.141", "0.141"), (None, None, "0.133")),
    "lissajous": (Lissajous(), ("0.692", "0.773", "0.692"), (None, None, "0.620")),
}


@pytest.mark.parametrize("name", list(README_LIMITS))
def test_the_readme_table_of_limits(name):
    pattern, continuous, sampled = README_LIMITS[name]
    for limit, printed in ((xy_stability_limit(pattern), continuous),
                           (xy_stability_limit(pattern, h=H), sampled)):
        for value, text in zip((limit.per_axis["x"], limit.per_axis["y"], limit.eps_bar),
                               printed, strict=True):
            if text is not None:
                assert_printed(value, text, f"{name} limit (h = {limit})")


@pytest.mark.parametrize(("n_lines", "printed"), [(10, "0.021"), (20, "0.044"),
                                                  (50, "0.111"), (200, "0.446")])
def test_the_raster_limit_scales_with_n(n_lines, printed):
    """README: at 10 kHz the raster's limit is 0.021 (N = 10) ... 0.446 (N = 200)."""
    assert_printed(xy_stability_limit(SinusoidalRaster(n_lines=n_lines), h=H).eps_bar, printed,
                   f"raster eps_bar, N = {n_lines}")


@pytest.mark.parametrize("pattern", PATTERNS, ids=PATTERN_IDS)
def test_limit_is_the_first_crossing_by_polynomial_roots(pattern):
    limit = xy_stability_limit(pattern)
    cx, cy = xy_controllers(pattern, H)
    for axis, ctrl in (("x", cx), ("y", cy)):
        eps_axis = limit.per_axis[axis]
        assert np.max(char_roots(axis, ctrl, eps_axis * (1 - 1e-6)).real) < 0
        assert np.max(char_roots(axis, ctrl, eps_axis * (1 + 1e-6)).real) > 0
        # Stable everywhere below (a denser grid than the one the module scans).
        for eps in np.geomspace(1e-4, eps_axis * (1 - 1e-6), 150):
            assert np.max(char_roots(axis, ctrl, eps).real) < 0, (axis, eps)


def test_limit_accepts_a_name_and_is_cached():
    first = xy_stability_limit("raster")
    assert first == xy_stability_limit(SinusoidalRaster())
    first.per_axis["y"] = 1.0  # a caller's edit does not reach the cache
    assert xy_stability_limit("raster").per_axis["y"] < 0.25
    assert xy_stability_limit("spiral").eps_bar == xy_stability_limit(Spiral()).eps_bar
    assert "bisected" in xy_stability_limit("raster").method


def test_sampled_data_limit_is_lower_and_real(simulate):
    # The loop the simulation runs (exact ZOH at h, controller output from its
    # state) loses stability below the continuous limit: at h = 1e-4 the raster
    # Y axis is unstable from 0.222, not 0.239.
    pattern = SinusoidalRaster()
    cont = xy_stability_limit(pattern)
    samp = xy_stability_limit(pattern, h=H)
    assert 0.9 * cont.eps_bar < samp.eps_bar < cont.eps_bar
    _, cy = xy_controllers(pattern, H)
    n = int(2.0 / H)
    ref = lambda tau: pattern.reference(tau)[1]  # noqa: E731
    above = simulate(y_actuator(), cy, ref, 1.05 * samp.eps_bar, n)
    below = simulate(y_actuator(), cy, ref, 0.95 * samp.eps_bar, n)
    window = int(0.1 / H)
    assert np.max(np.abs(above[-window:])) > 1e3 * pattern.amplitude
    assert np.max(np.abs(below[-window:])) < 1e-3 * pattern.amplitude
    assert 1.05 * samp.eps_bar < cont.eps_bar  # i.e. the continuous check would pass it


@pytest.mark.parametrize(("pattern", "axis"), [(SinusoidalRaster(), "y"), (Spiral(), "x")],
                         ids=["raster-y", "spiral-x"])
def test_simulated_loop_diverges_above_eps_bar(pattern, axis, simulate):
    limit = xy_stability_limit(pattern)
    assert limit.limiting_axis == axis
    ctrl = xy_controllers(pattern, H)[0 if axis == "x" else 1]
    plant = x_actuator() if axis == "x" else y_actuator()
    idx = 0 if axis == "x" else 1
    err = simulate(plant, ctrl, lambda tau: pattern.reference(tau)[idx],
                   1.1 * limit.eps_bar, int(1.2 / H))
    assert np.max(np.abs(err[-1000:])) > 100 * pattern.amplitude


class TestCheckEpsRange:
    def test_refuses_at_and_above_eps_bar(self):
        eps_bar = xy_stability_limit("raster").eps_bar
        for eps_max in (eps_bar, 0.3, 1.0):
            with pytest.raises(EpsRangeError, match=r"unstable above eps_bar = 0\.239"):
                check_eps_range("raster", eps_max)

    def test_accepts_below(self):
        assert check_eps_range(SinusoidalRaster(), 0.2).eps_bar > 0.2
        assert check_eps_range(Spiral(), 0.05).limiting_axis == "x"

    def test_sampled_data_check(self):
        check_eps_range("raster", 0.23)  # continuous: fine
        with pytest.raises(EpsRangeError, match=r"sampled at h = 0\.0001 s"):
            check_eps_range("raster", 0.23, h=H)

    @pytest.mark.parametrize("eps_max", [0.0, -0.1, math.nan])
    def test_refuses_non_positive(self, eps_max):
        with pytest.raises(EpsRangeError, match="positive"):
            check_eps_range("raster", eps_max)

    def test_unknown_pattern(self):
        with pytest.raises(ValueError, match="unknown scan pattern 'zigzag'"):
            check_eps_range("zigzag", 0.1)


class TestCheckClosedLoop:
    def test_z_loop_with_repaired_actuator_is_stable(self):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnstableModelWarning)
            plant = z_actuator()
        poles = check_closed_loop(plant, IntegralController().transfer_function(), "Z loop")
        assert np.all(poles.real < 0)
        # Independent: roots of s D(s) + k_i N(s) with the reflected denominator.
        num, den = plant.transfer_function()
        char = np.polyadd(np.polymul([1.0, 0.0], den), 7.14e3 * np.asarray(num))
        np.testing.assert_allclose(poles, np.sort_complex(np.roots(char)), rtol=1e-7)

    def test_z_loop_with_printed_actuator_is_refused(self):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnstableModelWarning)
            plant = z_actuator("none", allow_unstable=True)
        with pytest.raises(ClosedLoopUnstableError,
                           match=r"Z loop \(G_zo with its controller\) is unstable in closed "
                                 r"loop: poles .*j rad/s"):
            check_closed_loop(plant, ([7.14e3], [1.0, 0.0]), "Z loop")

    def test_xy_loop_above_limit_is_refused(self):
        _, cy = xy_controllers(SinusoidalRaster(), H)
        check_closed_loop(y_actuator(), cy.transfer_function(0.2), "Y loop")
        with pytest.raises(ClosedLoopUnstableError, match="Y loop"):
            check_closed_loop(y_actuator(), cy.transfer_function(0.3), "Y loop")

    def test_poles_match_characteristic_polynomial(self):
        cx, _ = xy_controllers(SinusoidalRaster(), H)
        poles = closed_loop_poles(x_actuator(), cx.state_space(0.05))
        np.testing.assert_allclose(poles, np.sort_complex(char_roots("x", cx, 0.05)), rtol=1e-8)

    def test_design_unstable_for_slow_scans_is_reported(self):
        with pytest.raises(ClosedLoopUnstableError, match="unstable already at eps"):
            xy_stability_limit(SinusoidalRaster(), gain=1e6)


class TestZSensitivity:
    @pytest.mark.parametrize("fix", ["reflect", "coefficient"])
    @pytest.mark.parametrize("coefficients", ["published", "four_digit"])
    @pytest.mark.parametrize("method", ["limit", "fit"])
    def test_k_sz_is_the_papers(self, fix, coefficients, method):
        k_sz = z_sensitivity_slope(fix=fix, coefficients=coefficients, method=method)
        assert k_sz == pytest.approx(2.95e-3, rel=0.02)

    def test_k_sz_is_the_readmes(self):
        """README: k_Sz computed from the models = 2.9505e-3 (paper: 2.95e-3)."""
        assert_printed(z_sensitivity_slope(), "2.9505e-3", "k_Sz")

    def test_limit_is_one_over_loop_gain(self):
        num, den = COEFFICIENT_SETS["published"]["z"]
        assert z_sensitivity_slope() == pytest.approx(den[-1] / (num[-1] * 7.14e3), rel=1e-9)

    def test_sensitivity_equals_scipy_freqs(self):
        # S_z = s D / (s D + k_i N) with the reflected G_zo = N/D, by scipy.signal.freqs.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnstableModelWarning)
            num, den = z_actuator().transfer_function()
        s_num = np.polymul([1.0, 0.0], den)
        s_den = np.polyadd(s_num, 7.14e3 * np.asarray(num))
        w = np.logspace(-1, 4, 100)
        _, want = signal.freqs(s_num, s_den, worN=w)
        np.testing.assert_allclose(z_sensitivity(w), want, rtol=1e-8)

    def test_bad_method_and_band(self):
        with pytest.raises(ValueError, match="method must be"):
            z_sensitivity_slope(method="guess")
        with pytest.raises(ValueError, match="band must be"):
            z_sensitivity_slope(method="fit", band=(10.0, 1.0))
