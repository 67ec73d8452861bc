"""XY internal-model and Z integral controllers: design formula, exact ZOH, closed-loop tracking."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from plant_models.actuators import COEFFICIENT_SETS, x_actuator, y_actuator
from plant_models.controllers import (
    IntegralController,
    InternalModel,
    InternalModelController,
    xy_controllers,
)
from plant_models.scan_patterns import Cycloid, Lissajous, SinusoidalRaster, Spiral

H = 1e-4
T_L, N = 0.01, 100
W_L = 2 * math.pi / T_L
W_FR = 2 * math.pi / ((2 * N - 1) * T_L)
W_FS = 2 * math.pi / (4 * N * T_L)
K_D = 667.0

DESIGNS = {
    "raster X": [InternalModel("notch", W_L)],
    "raster Y": [InternalModel("double_zero", W_FR)],
    "spiral": [InternalModel("notch", W_L + W_FS), InternalModel("notch", W_L - W_FS)],
    "cycloid Y": [InternalModel("notch", W_L), InternalModel("double_zero", W_FR)],
}


def paper_gc(s, eps, design):
    """G_c(s) evaluated straight from the paper's formulas (Example 3, Section IV)."""
    g = K_D / s
    if design == "raster X":
        w = eps * W_L
        g *= (s**2 + 2 * w * s + w**2) / (s**2 + w**2)
    elif design == "raster Y":
        w = eps * W_FR
        g *= (s + 500 * w) ** 2 / (s**2 + w**2)
    elif design == "spiral":
        for w in (eps * (W_L + W_FS), eps * (W_L - W_FS)):
            g *= (s**2 + 2 * w * s + w**2) / (s**2 + w**2)
    else:
        w1, w2 = eps * W_L, eps * W_FR
        g *= (s**2 + 2 * w1 * s + w1**2) / (s**2 + w1**2) * (s + 500 * w2) ** 2 / (s**2 + w2**2)
    return g


def _scipy_zoh_step(num, den, h, n):
    """Step response of the ZOH discretisation by scipy (tf2ss, cont2discrete, a loop)."""
    a, b, c, d = signal.tf2ss(num, den)
    ad, bd, cd, _, _ = signal.cont2discrete((a, b, c, d), h, method="zoh")
    x = np.zeros(a.shape[0])
    y = np.empty(n)
    for k in range(n):
        y[k] = (cd @ x)[0]
        x = ad @ x + bd[:, 0]
    return y


class TestInternalModelController:
    @pytest.mark.parametrize("design", DESIGNS, ids=list(DESIGNS))
    @pytest.mark.parametrize("eps", [0.01, 0.1, 1.0])
    def test_realisation_equals_paper_formula(self, design, eps):
        ctrl = InternalModelController(K_D, DESIGNS[design], H)
        w = np.logspace(-3, 4, 120)
        want = paper_gc(1j * w, eps, design)
        np.testing.assert_allclose(ctrl.state_space(eps).frequency_response(w), want, rtol=1e-9)
        num, den = ctrl.transfer_function(eps)
        np.testing.assert_allclose(np.polyval(num, 1j * w) / np.polyval(den, 1j * w), want,
                                   rtol=1e-9)

    @pytest.mark.parametrize("design", DESIGNS, ids=list(DESIGNS))
    @pytest.mark.parametrize("eps", [0.01, 0.1, 1.0])
    def test_step_response_equals_scipy_zoh(self, design, eps):
        ctrl = InternalModelController(K_D, DESIGNS[design], H, eps=eps)
        n = 5000
        y = np.empty(n)
        for k in range(n):
            y[k] = ctrl.output()
            ctrl.step(1.0)
        ref = _scipy_zoh_step(*ctrl.transfer_function(eps), H, n)
        assert np.max(np.abs(y - ref)) <= 1e-9 * np.max(np.abs(ref))

    @pytest.mark.parametrize("design", DESIGNS, ids=list(DESIGNS))
    def test_discrete_matrices_equal_cont2discrete(self, design):
        ctrl = InternalModelController(K_D, DESIGNS[design], H)
        for eps in (0.003, 0.05, 0.7):
            ss = ctrl.state_space(eps)
            ad, bd = signal.cont2discrete((ss.A, ss.B, ss.C, ss.D), H, method="zoh")[:2]
            phi, gamma = ctrl.discrete_matrices(eps)
            # README: equal to cont2discrete to 1e-15 of each matrix's largest entry
            # (measured: 1e-17): the closed forms are the exponential, not an approximation.
            assert np.max(np.abs(phi - ad)) <= 1e-15 * np.max(np.abs(ad)), (design, eps)
            assert np.max(np.abs(gamma - bd[:, 0])) <= 1e-15 * np.max(np.abs(bd)), (design, eps)

    def test_output_map_does_not_depend_on_eps(self):
        ctrl = InternalModelController(K_D, DESIGNS["spiral"], H)
        c1 = ctrl.state_space(0.01).C
        np.testing.assert_array_equal(ctrl.state_space(0.3).C, c1)

    def test_y_raster_partial_fractions_have_the_cancelling_residues(self):
        # The reason for the realisation: alpha = k c^2 = 1.67e8, beta = -k (c^2 - 1).
        ctrl = InternalModelController(K_D, DESIGNS["raster Y"], H)
        c = ctrl.state_space(1.0).C[0]
        assert c[0] == K_D
        assert c[1] == pytest.approx(K_D * (500**2 - 1), rel=1e-12)  # -beta
        assert c[2] == pytest.approx(2 * K_D * 500, rel=1e-12)  # gamma / w

    def test_changing_eps_every_step_stays_finite_and_tracks(self, simulate):
        # An ES-like eps: dither, drift and a few jumps, set before every step.
        pattern = SinusoidalRaster()
        cx, _ = xy_controllers(pattern, H)
        rng = np.random.default_rng(1)
        jumps = np.repeat(rng.uniform(0.01, 0.05, 8), 2500)
        n = jumps.size

        def eps_of(k):
            return jumps[k] + 0.001 * math.sin(210 * k * H * 0.02)

        err = simulate(x_actuator(), cx, lambda tau: pattern.reference(tau)[0], eps_of, n)
        assert np.all(np.isfinite(err))
        assert np.max(np.abs(err[5000:])) < 0.05 * pattern.amplitude

    def test_eps_zero_and_negative(self):
        ctrl = InternalModelController(K_D, DESIGNS["raster Y"], H, eps=0.0)
        for _ in range(100):
            ctrl.step(1.0)
        assert np.all(np.isfinite(ctrl.get_state()))
        assert ctrl.output() == pytest.approx(K_D * 100 * H)  # G_c(s, 0) = k/s
        for bad in (-0.1, math.nan, math.inf):
            with pytest.raises(ValueError, match="eps must be a finite"):
                ctrl.set_eps(bad)

    def test_state_round_trip_and_reset(self):
        ctrl = InternalModelController(K_D, DESIGNS["spiral"], H, eps=0.02)
        for k in range(50):
            ctrl.step(math.sin(k))
        saved = ctrl.get_state()
        ctrl.step(0.3)
        after = ctrl.output()
        ctrl.set_state(saved)
        ctrl.step(0.3)
        assert ctrl.output() == after
        ctrl.reset()
        assert ctrl.output() == 0.0
        with pytest.raises(ValueError, match="state must be 5 finite numbers"):
            ctrl.set_state([0.0, 1.0])

    def test_set_step_matches_a_controller_built_with_that_step(self):
        a = InternalModelController(K_D, DESIGNS["raster X"], H, eps=0.03)
        a.set_step(2 * H)
        b = InternalModelController(K_D, DESIGNS["raster X"], 2 * H, eps=0.03)
        for _ in range(20):
            a.step(1.0)
            b.step(1.0)
        assert a.output() == b.output()

    @pytest.mark.parametrize(("args", "match"), [
        ((K_D, [InternalModel("notch", 5.0), InternalModel("notch", 5.0)], H), "distinct"),
        ((-1.0, DESIGNS["raster X"], H), "gain must be"),
        ((K_D, DESIGNS["raster X"], 0.0), "step h must be"),
        ((K_D, ["notch"], H), "InternalModel"),
    ], ids=["repeated", "gain", "h", "type"])
    def test_bad_arguments(self, args, match):
        with pytest.raises((ValueError, TypeError), match=match):
            InternalModelController(*args)


class TestXYControllersForPatterns:
    def test_raster(self):
        cx, cy = xy_controllers(SinusoidalRaster(), H)
        assert cx.models == (InternalModel("notch", W_L, zeta=1.0),)
        assert cy.models == (InternalModel("double_zero", W_FR, c=500.0),)
        assert cx.gain == cy.gain == K_D

    def test_spiral(self):
        cx, cy = xy_controllers(Spiral(), H)
        want = (InternalModel("notch", W_L + W_FS), InternalModel("notch", W_L - W_FS))
        assert cx.models == cy.models == want

    def test_cycloid_and_lissajous(self):
        assert xy_controllers(Cycloid(), H)[1].models == tuple(DESIGNS["cycloid Y"])
        _, cy = xy_controllers(Lissajous(), H)
        assert cy.models == (InternalModel("notch", W_L * 199 / 200),)


# Closed-loop tracking: discretised actuator + controller at h = 1e-4 on r(eps t).
TRACKING = [
    (SinusoidalRaster(), "x"), (SinusoidalRaster(), "y"), (Spiral(), "x"), (Spiral(), "y"),
]


@pytest.mark.parametrize("eps", [0.01, 0.03, 0.1])
@pytest.mark.parametrize(("pattern", "axis"), TRACKING,
                         ids=[f"{p.name}-{a}" for p, a in TRACKING])
def test_tracking_error_vanishes_at_fixed_eps(pattern, axis, eps, simulate, decay_rate):
    ctrl = xy_controllers(pattern, H)[0 if axis == "x" else 1]
    plant = x_actuator() if axis == "x" else y_actuator()
    # Settle for 20 time constants of the slowest closed-loop pole (np.roots of the
    # characteristic polynomial), so the transient has decayed by e^-20 = 2e-9.
    rate = decay_rate(COEFFICIENT_SETS["published"][axis], ctrl.transfer_function(eps))
    n = int(min(20.0 / rate, 6.0) / H)
    idx = 0 if axis == "x" else 1
    err = simulate(plant, ctrl, lambda tau: pattern.reference(tau)[idx], eps, n)
    settled = np.max(np.abs(err[-int(0.05 / H):])) / pattern.amplitude
    # README: a settled error of at most 2e-9 of the amplitude on the raster (1e-10 to
    # 1.3e-9 measured, from a 2 um initial error), 2e-12 on the spiral (1e-13 to 1.1e-12).
    assert settled <= (2e-12 if pattern.name == "spiral" else 2e-9), settled
    assert np.max(np.abs(err)) > 1e3 * settled * pattern.amplitude  # it did converge


class TestIntegralController:
    def test_exact_discretisation_and_sign(self):
        k = IntegralController(7.14e3, H)
        e = np.sin(np.arange(300) * 0.1)
        u = []
        for ek in e:
            u.append(k.output())
            k.step(ek)
        # Reference: ZOH of -k_i/s by scipy.
        ss = tuple(np.array([[v]]) for v in (0.0, 1.0, -7.14e3, 0.0))
        ad, bd, cd, dd, _ = signal.cont2discrete(ss, H, method="zoh")
        _, y, _ = signal.dlsim((ad, bd, cd, dd, H), e)
        np.testing.assert_allclose(u, np.squeeze(y), rtol=1e-12, atol=1e-12)
        assert u[2] < 0  # positive e_z drives u_z negative

    def test_transfer_function_and_state(self):
        k = IntegralController()
        num, den = k.transfer_function()
        assert list(num) == [7.14e3] and list(den) == [1.0, 0.0]
        k.step(2.0)
        saved = k.get_state()
        k.reset()
        assert k.output() == 0.0
        k.set_state(saved)
        assert k.output() == pytest.approx(-7.14e3 * 2.0 * 1e-4)
        with pytest.raises(ValueError, match="Z controller: gain"):
            IntegralController(0.0)
        with pytest.raises(ValueError, match="one finite number"):
            k.set_state([1.0, 2.0])
