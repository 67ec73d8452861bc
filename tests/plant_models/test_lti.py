"""StateSpace, tf_to_ss and DiscreteStateSpace against roots, polyval, residues and scipy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from plant_models.lti import DiscreteStateSpace, ModelDefinitionError, StateSpace, tf_to_ss

# The printed actuator models: badly scaled (coefficients 1 ... 3e22), a hard case.
GZO_COEF_FIXED = ([64.6, -2.77e5, 5.27e11, -3.41e16, 1.5e21],
                  [1, 4.52e4, 3.64e9, 1.14e14, 3e18, 3.16e22])
GYO = ([241, -3.18e6, 4.26e10, -9.41e13, 1.13e18],
       [1, 2328, 6.79e7, 1.45e11, 1.14e15, 2.21e18])
GXO = ([245, -2.73e6, 2.9e10], [1, 1796, 3.39e7, 5.64e10])
CASES = {"G_xo": GXO, "G_yo": GYO, "G_zo(coefficient fix)": GZO_COEF_FIXED}


def _ss(num, den, name="m"):
    return tf_to_ss(num, den, name=name, input_unit="V", output_unit="um")


def _analytic_step(num, den, h, n):
    """Exact step response at t_k = k h from residues (ZOH is exact for a step input).

    y(t) = G(0) + sum_i N(p_i)/(p_i D'(p_i)) e^{p_i t} for distinct poles p_i.
    scipy's own tf2ss + cont2discrete is no reference here: its canonical form of
    G_zo has entries up to 3e22 and the expm loses every digit.
    """
    num = np.asarray(num, float)
    den = np.asarray(den, float)
    poles = np.roots(den)
    res = np.polyval(num, poles) / (poles * np.polyval(np.polyder(den), poles))
    t = np.arange(n) * h
    y = num[-1] / den[-1] + (res[None, :] * np.exp(poles[None, :] * t[:, None])).sum(axis=1)
    return y.real


class TestStateSpace:
    @pytest.mark.parametrize("name", CASES, ids=list(CASES))
    def test_poles_equal_roots_of_denominator(self, name):
        num, den = CASES[name]
        ss = _ss(num, den, name)
        np.testing.assert_allclose(ss.poles(), np.sort_complex(np.roots(den)), rtol=1e-9)

    @pytest.mark.parametrize("name", CASES, ids=list(CASES))
    def test_frequency_response_equals_polyval(self, name):
        num, den = CASES[name]
        ss = _ss(num, den, name)
        w = np.logspace(-1, 5.5, 300)
        want = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
        np.testing.assert_allclose(ss.frequency_response(w), want, rtol=1e-9)

    @pytest.mark.parametrize("name", CASES, ids=list(CASES))
    def test_dc_gain_is_ratio_of_constant_coefficients(self, name):
        num, den = CASES[name]
        assert _ss(num, den).dc_gain() == pytest.approx(num[-1] / den[-1], rel=1e-12)

    def test_balanced_realisation_is_well_conditioned(self):
        ss = _ss(*GZO_COEF_FIXED)
        a_cc = signal.tf2ss(*GZO_COEF_FIXED)[0]
        assert np.linalg.cond(a_cc) > 1e20  # the problem: the canonical form
        assert np.linalg.cond(ss.A) < 1e3

    def test_integrator_dc_gain_is_infinite_and_stability(self):
        integ = _ss([2.0], [1.0, 0.0])
        assert integ.dc_gain() == np.inf
        assert _ss([-2.0], [1.0, 3.0, 0.0]).dc_gain() == -np.inf
        assert not integ.is_stable()
        assert _ss([1.0], [1.0, 1.0]).is_stable()

    def test_biproper_and_static_models(self):
        ss = _ss([2.0, 3.0], [1.0, 1.0])  # 2 + 1/(s+1)
        assert ss.D[0, 0] == 2.0
        assert ss.dc_gain() == pytest.approx(3.0)
        gain = _ss([5.0], [2.0])
        assert gain.order == 0
        assert gain.dc_gain() == 2.5
        np.testing.assert_allclose(gain.frequency_response([1.0, 10.0]), [2.5, 2.5])

    def test_transfer_function_round_trip(self):
        num, den = _ss(*GXO).transfer_function()
        np.testing.assert_allclose(den, GXO[1], rtol=1e-9)
        np.testing.assert_allclose(num[-3:], GXO[0], rtol=1e-9)

    @pytest.mark.parametrize(
        ("num", "den", "match"),
        [([1, 2, 3], [1, 1], "improper"),
         ([1], [0, 0], "zero polynomial"),
         ([np.nan], [1, 1], "non-finite"),
         ([], [1, 1], "non-empty")],
        ids=["improper", "zero-den", "nan", "empty"],
    )
    def test_bad_transfer_functions(self, num, den, match):
        with pytest.raises(ModelDefinitionError, match=match):
            tf_to_ss(num, den, name="bad", input_unit="V", output_unit="um")

    def test_bad_shapes(self):
        with pytest.raises(ModelDefinitionError, match="B must have shape 2x1"):
            StateSpace(np.eye(2), np.ones((3, 1)), np.ones((1, 2)), [[0.0]], "m")
        with pytest.raises(ModelDefinitionError, match="square"):
            StateSpace(np.ones((2, 3)), np.ones((2, 1)), np.ones((1, 2)), [[0.0]], "m")


class TestDiscreteStateSpace:
    @pytest.mark.parametrize("name", CASES, ids=list(CASES))
    @pytest.mark.parametrize("h", [1e-4, 3.7e-5])
    def test_step_response_equals_scipy_zoh(self, name, h):
        num, den = CASES[name]
        n = 3000
        ds = DiscreteStateSpace(_ss(num, den, name), h)
        y = ds.simulate(np.ones(n))
        ref = _analytic_step(num, den, h, n)
        assert np.max(np.abs(y - ref)) <= 1e-9 * np.max(np.abs(ref))

    def test_generic_numpy_path_for_large_order(self):
        # Order 10 > the unrolled-kernel limit: the numpy path must agree with scipy.
        # Well-separated resonances keep the residue expansion well conditioned.
        pairs = [(-50, 500), (-80, 2e3), (-200, 5e3), (-300, 1e4), (-1e3, 2e4)]
        poles = [complex(a, sgn * b) for a, b in pairs for sgn in (1, -1)]
        den = np.real(np.poly(poles))
        num = [1.0, 0.0, den[-1]]
        ds = DiscreteStateSpace(_ss(num, den), 1e-4)
        assert ds.step.__func__ is DiscreteStateSpace.step  # the generic method
        y = ds.simulate(np.ones(3000))
        ref = _analytic_step(num, den, 1e-4, 3000)
        assert np.max(np.abs(y - ref)) <= 1e-9 * np.max(np.abs(ref))

    def test_set_step_recomputes_and_caches(self):
        m = _ss(*GXO)
        ds = DiscreteStateSpace(m, 1e-4, cache_size=2)
        phi1 = ds.phi
        ds.set_step(2e-4)
        np.testing.assert_allclose(ds.phi, signal.cont2discrete((m.A, m.B, m.C, m.D), 2e-4)[0],
                                   rtol=1e-12, atol=1e-15)
        ds.set_step(1e-4)
        assert ds.phi is phi1  # from the cache, no expm
        y = DiscreteStateSpace(m, 2e-4).simulate(np.ones(50))
        ds.reset()
        ds.set_step(2e-4)
        np.testing.assert_allclose(ds.simulate(np.ones(50)), y, rtol=1e-13)

    def test_changing_step_mid_run_equals_piecewise_scipy(self):
        m = _ss(*GXO)
        ds = DiscreteStateSpace(m, 1e-4)
        x = np.zeros(m.order)
        for k in range(200):
            h = 1e-4 if k % 2 else 0.6e-4
            ds.set_step(h)
            ad, bd = signal.cont2discrete((m.A, m.B, m.C, m.D), h)[:2]
            ds.step(1.0)
            x = ad @ x + bd[:, 0]
        np.testing.assert_allclose(ds.get_state(), x, rtol=1e-10, atol=1e-16)

    def test_state_access(self):
        ds = DiscreteStateSpace(_ss(*GXO), 1e-4)
        ds.step(1.0)
        saved = ds.get_state()
        y_next = (ds.step(0.5), ds.output())[1]
        ds.set_state(saved)
        np.testing.assert_array_equal(ds.x, saved)
        ds.step(0.5)
        assert ds.output() == y_next
        ds.x = np.zeros(3)
        assert ds.output() == 0.0
        ds.step(1.0)
        ds.reset()
        assert not np.any(ds.get_state())
        copy = ds.get_state()
        copy[0] = 1.0
        assert ds.get_state()[0] == 0.0  # a copy, not a view

    def test_feedthrough_in_output(self):
        ds = DiscreteStateSpace(_ss([2.0, 3.0], [1.0, 1.0]), 1e-3)
        assert ds.output(1.5) == pytest.approx(3.0)

    @pytest.mark.parametrize("h", [0.0, -1e-4, np.nan, np.inf])
    def test_bad_step(self, h):
        with pytest.raises(ValueError, match="step h must be a finite positive"):
            DiscreteStateSpace(_ss(*GXO, name="G_xo"), h)

    def test_bad_state(self):
        ds = DiscreteStateSpace(_ss(*GXO, name="G_xo"), 1e-4)
        with pytest.raises(ValueError, match="G_xo: state must be 3 finite numbers"):
            ds.set_state([1.0, 2.0])
        with pytest.raises(ValueError, match="finite"):
            ds.set_state([1.0, np.nan, 0.0])
