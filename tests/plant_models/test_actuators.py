"""Actuator models against the paper's printed coefficients (eqs. tf1-tf3)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from plant_models.actuators import (
    COEFFICIENT_SETS,
    UnstableModelError,
    UnstableModelWarning,
    actuator_from_tf,
    check_stable,
    reflect_unstable_poles,
    x_actuator,
    y_actuator,
    z_actuator,
)
from tests.claims import assert_printed

# The paper's numbers, typed again here from the .tex (independent of the module).
PRINTED = {
    "x": ([245, -2.73e6, 2.9e10], [1, 1796, 3.39e7, 5.64e10]),
    "y": ([241, -3.18e6, 4.26e10, -9.41e13, 1.13e18],
          [1, 2328, 6.79e7, 1.45e11, 1.14e15, 2.21e18]),
    "z": ([64.6, -2.77e5, 5.27e11, -3.41e16, 1.5e21],
          [1, 4.52e4, 3.64e9, 1.14e11, 3e18, 3.16e22]),
}
FOUR_DIGIT = {
    "x": ([244.5, -2.725e6, 2.898e10], [1, 1796, 3.394e7, 5.643e10]),
    "y": ([240.8, -3.177e6, 4.264e10, -9.409e13, 1.125e18],
          [1, 2328, 6.794e7, 1.452e11, 1.137e15, 2.211e18]),
    "z": ([64.56, -2.768e5, 5.274e11, -3.414e16, 1.5e21],
          [1, 4.516e4, 3.637e9, 1.144e11, 3.002e18, 3.164e22]),
}
SETS = {"published": PRINTED, "four_digit": FOUR_DIGIT}
PAPER_DC = {"x": 0.514, "y": 0.511, "z": 0.0475}  # NOTES.md / Section V-B
FACTORY = {"x": x_actuator, "y": y_actuator}


def _quiet_z(**kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnstableModelWarning)
        return z_actuator(**kwargs)


def _mag(coeffs, w):
    num, den = coeffs
    return np.abs(np.polyval(num, 1j * w) / np.polyval(den, 1j * w))


def test_module_constants_are_the_printed_ones():
    for name, table in SETS.items():
        for axis in "xyz":
            num, den = COEFFICIENT_SETS[name][axis]
            np.testing.assert_array_equal(num, table[axis][0])
            np.testing.assert_array_equal(den, table[axis][1])


@pytest.mark.parametrize("coefficients", list(SETS))
@pytest.mark.parametrize("axis", ["x", "y"])
class TestXY:
    def test_dc_gain(self, axis, coefficients):
        num, den = SETS[coefficients][axis]
        model = FACTORY[axis](coefficients)
        assert model.dc_gain() == pytest.approx(num[-1] / den[-1], rel=1e-12)
        assert model.dc_gain() == pytest.approx(PAPER_DC[axis], abs=0.006)
        if coefficients == "published":  # README: 0.514, 0.511 (and G_zo's 0.0475)
            assert_printed(model.dc_gain(), f"{PAPER_DC[axis]}", f"{axis} DC gain")

    def test_poles_are_roots_of_printed_denominator(self, axis, coefficients):
        model = FACTORY[axis](coefficients)
        want = np.sort_complex(np.roots(SETS[coefficients][axis][1]))
        np.testing.assert_allclose(model.poles(), want, rtol=1e-9)
        assert model.is_stable()

    def test_no_warning_for_a_stable_model(self, axis, coefficients):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            FACTORY[axis](coefficients)

    def test_units(self, axis, coefficients):
        model = FACTORY[axis](coefficients)
        assert (model.input_unit, model.output_unit) == ("V", "um")


@pytest.mark.parametrize("coefficients", list(SETS))
class TestZ:
    def test_printed_model_is_unstable(self, coefficients):
        roots = np.roots(SETS[coefficients]["z"][1])
        rhp = roots[roots.real > 0]
        assert rhp.size == 2
        np.testing.assert_allclose(np.sort(rhp.imag), [-27.7e3, 27.7e3], rtol=0.01)
        np.testing.assert_allclose(rhp.real, [11.2e3, 11.2e3], rtol=0.01)

    def test_default_warns_names_model_and_poles_and_is_stable(self, coefficients):
        with pytest.warns(UnstableModelWarning, match=r"G_zo is unstable \(poles 1\.12"):
            model = z_actuator(coefficients=coefficients)
        assert model.is_stable()
        assert model.output_unit == "nm"

    def test_none_raises_naming_model(self, coefficients):
        with pytest.raises(UnstableModelError, match=r"G_zo is unstable.*not in the open left"):
            z_actuator("none", coefficients)

    def test_none_with_allow_unstable_keeps_printed_poles(self, coefficients):
        with pytest.warns(UnstableModelWarning, match="allow_unstable"):
            model = z_actuator("none", coefficients, allow_unstable=True)
        want = np.sort_complex(np.roots(SETS[coefficients]["z"][1]))
        np.testing.assert_allclose(model.poles(), want, rtol=1e-9)
        assert not model.is_stable()

    @pytest.mark.parametrize("fix", ["reflect", "coefficient"])
    def test_fix_keeps_dc_gain_and_low_frequency_magnitude(self, coefficients, fix):
        printed = SETS[coefficients]["z"]
        model = _quiet_z(fix=fix, coefficients=coefficients)
        assert model.is_stable()
        assert model.dc_gain() == pytest.approx(printed[0][-1] / printed[1][-1], rel=1e-12)
        assert model.dc_gain() == pytest.approx(PAPER_DC["z"], abs=5e-4)
        if coefficients == "published":
            assert_printed(model.dc_gain(), "0.0475", "G_zo DC gain")
        w = np.logspace(-1, 3, 200)
        np.testing.assert_allclose(np.abs(model.frequency_response(w)), _mag(printed, w), rtol=0.01)

    def test_reflect_preserves_magnitude_everywhere_and_mirrors_poles(self, coefficients):
        printed = SETS[coefficients]["z"]
        model = _quiet_z(fix="reflect", coefficients=coefficients)
        w = np.logspace(-1, 6, 400)
        # README: |G_zo(jw)| kept *exactly* (mirrored poles have the same |jw - p|): to
        # round-off, 5e-15 measured.
        np.testing.assert_allclose(np.abs(model.frequency_response(w)), _mag(printed, w),
                                   rtol=1e-14)
        roots = np.roots(printed[1])
        mirrored = np.where(roots.real > 0, -roots.real + 1j * roots.imag, roots)
        np.testing.assert_allclose(model.poles(), np.sort_complex(mirrored), rtol=1e-9)

    def test_coefficient_fix_reads_s2_as_1e14(self, coefficients):
        printed = SETS[coefficients]["z"]
        den = list(printed[1])
        den[3] = den[3] * 1e3  # 1.144e11 -> 1.144e14
        model = _quiet_z(fix="coefficient", coefficients=coefficients)
        np.testing.assert_allclose(model.poles(), np.sort_complex(np.roots(den)), rtol=1e-9)
        w = np.logspace(0, 5, 100)
        np.testing.assert_allclose(np.abs(model.frequency_response(w)), _mag((printed[0], den), w),
                                   rtol=1e-9)

    def test_the_readme_numbers_of_the_repairs(self, coefficients):
        """README: poles 1.12e4 +- 2.76e4j (published; 2.77e4j four-digit); reflect adds
        2.9 deg of lag at 1e3 rad/s; the coefficient fix changes |G| by 0.36 % below 1e3."""
        printed = SETS[coefficients]["z"]
        roots = np.roots(printed[1])
        (pole,) = roots[(roots.real > 0) & (roots.imag > 0)]
        assert_printed(pole.real, "1.12e4", "G_zo unstable pole, real part")
        assert_printed(pole.imag, {"published": "2.76e4", "four_digit": "2.77e4"}[coefficients],
                       "G_zo unstable pole, imaginary part")
        reflect = _quiet_z(fix="reflect", coefficients=coefficients)
        at = 1e3j
        lag = np.angle(np.polyval(printed[0], at) / np.polyval(printed[1], at)) - np.angle(
            reflect.frequency_response(np.array([1e3]))[0])
        assert_printed(np.degrees(lag), "2.9", "phase lag of the reflected G_zo at 1e3 rad/s")
        fixed = _quiet_z(fix="coefficient", coefficients=coefficients)
        w = np.logspace(-1, 3, 2000)
        change = np.max(np.abs(np.abs(fixed.frequency_response(w)) / _mag(printed, w) - 1))
        assert_printed(100 * change, "0.36", "coefficient fix, |G| change below 1e3 rad/s (%)")

    def test_the_z_loop_crosses_over_near_340_rad_s(self, coefficients):
        """README: the Z loop's crossover is about 340 rad/s (|G_zo k_i / jw| = 1)."""
        model = _quiet_z(fix="reflect", coefficients=coefficients)
        crossover = brentq(lambda w: abs(model.frequency_response(np.array([w]))[0])
                           * 7.14e3 / w - 1.0, 10.0, 1e4)
        assert abs(crossover - 340) < 5  # two digits

    def test_coefficient_fix_warning_says_what_it_did(self, coefficients):
        with pytest.warns(UnstableModelWarning, match=r"s\^2 coefficient .* read as 1\.14"):
            z_actuator("coefficient", coefficients)


def test_check_stable():
    check_stable(x_actuator(), "X actuator")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnstableModelWarning)
        model = z_actuator("none", allow_unstable=True)
    with pytest.raises(UnstableModelError, match=r"Z actuator \(G_zo\) is unstable: poles 1\.12"):
        check_stable(model, "Z actuator")


def test_coefficient_fix_refuses_other_orders():
    with pytest.raises(UnstableModelError, match="does not apply to a degree-2"):
        actuator_from_tf([1.0], [1.0, -1.0, 4.0], name="user", output_unit="um", fix="coefficient")


def test_coefficient_fix_that_does_not_stabilise_is_reported():
    den = np.real(np.poly([2.0, 3.0, -1.0, -2.0, -4.0]))  # s^2 x1e3 leaves it unstable
    with pytest.raises(UnstableModelError, match=r"leaves poles .* unstable"):
        actuator_from_tf([1.0], den, name="user", output_unit="nm", fix="coefficient")


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"fix": "mirror"}, "fix must be one of"),
    ({"coefficients": "five_digit"}, "coefficients must be one of"),
], ids=["fix", "coefficients"])
def test_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        z_actuator(**kwargs)


def test_user_model_is_repaired_by_default():
    with pytest.warns(UnstableModelWarning, match="user_model"):
        model = actuator_from_tf([2.0], [1.0, -1.0, 4.0], name="user_model", output_unit="um")
    assert model.is_stable()
    assert model.dc_gain() == pytest.approx(0.5)


@settings(max_examples=60, deadline=None)
@given(
    re=st.floats(0.1, 10.0), im=st.floats(0.0, 10.0),
    stable=st.lists(st.floats(-10.0, -0.1), min_size=1, max_size=3),
    gain=st.floats(0.1, 10.0),
)
def test_reflect_is_magnitude_and_dc_preserving(re, im, stable, gain):
    poles = [complex(re, im), complex(re, -im), *stable]
    den = np.real(np.poly(poles))
    num = np.array([gain, gain * 2.0])
    new_num, new_den = reflect_unstable_poles(num, den)
    assert np.all(np.roots(new_den).real < 0)
    assert new_num[-1] / new_den[-1] == num[-1] / den[-1]
    w = np.logspace(-2, 2, 50)
    np.testing.assert_allclose(_mag((new_num, new_den), w), _mag((num, den), w), rtol=1e-7)


@settings(max_examples=60, deadline=None)
@given(
    real_unstable=st.lists(st.floats(0.1, 10.0), min_size=1, max_size=3),
    stable=st.lists(st.floats(-10.0, -0.1), min_size=0, max_size=2),
    gain=st.floats(0.1, 10.0),
)
def test_reflect_keeps_dc_gain_for_any_count_of_real_unstable_poles(real_unstable, stable, gain):
    """Each mirrored real pole flips the constant coefficient; an odd count negates num."""
    den = np.real(np.poly([*real_unstable, *stable]))
    num = np.array([gain])
    new_num, new_den = reflect_unstable_poles(num, den)
    assert np.all(np.roots(new_den).real < 0)
    assert new_num[-1] / new_den[-1] == pytest.approx(num[-1] / den[-1], rel=1e-12)
    w = np.logspace(-2, 2, 50)
    np.testing.assert_allclose(_mag((new_num, new_den), w), _mag((num, den), w), rtol=1e-7)


def test_a_single_real_unstable_pole_is_reflected_with_the_dc_gain_kept():
    # 1/((s - 1)(s + 2)): DC gain -0.5 -> -1/((s + 1)(s + 2)), DC gain -0.5.
    with pytest.warns(UnstableModelWarning):
        model = actuator_from_tf([1.0], [1.0, 1.0, -2.0], name="G", output_unit="nm")
    assert model.is_stable()
    assert model.dc_gain() == pytest.approx(-0.5, rel=1e-12)


@pytest.mark.parametrize("den", [[1.0, 0.0, 4.0], [1.0, 1.0, 0.0]], ids=["undamped", "integrator"])
def test_poles_on_the_imaginary_axis_are_refused_by_reflect_with_the_reason(den):
    with pytest.raises(UnstableModelError, match="imaginary axis; mirroring cannot move them"):
        actuator_from_tf([1.0], den, name="G", output_unit="nm")


def test_a_leading_zero_coefficient_is_stripped_not_misread():
    # [0, 1, -1, 4] is s^2 - s + 4 (unstable pair), not a static gain.
    with pytest.warns(UnstableModelWarning, match="G is unstable"):
        model = actuator_from_tf([1.0], [0.0, 1.0, -1.0, 4.0], name="G", output_unit="nm")
    assert model.is_stable()
    assert len(model.poles()) == 2
    assert model.dc_gain() == pytest.approx(0.25, rel=1e-12)
