"""The AFM plant FMU, driven through fmpy, against plant_models."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import gsffile
import numpy as np
import pytest

from plant_models.actuators import UnstableModelWarning, x_actuator, y_actuator, z_actuator
from plant_models.closed_loop import SimulationResult
from plant_models.lti import DiscreteStateSpace
from plant_models.samples import SigmoidGrating
from plant_models.scenes import Scene
from tests.fmus.support import (
    FmuInstance,
    initialisation_error,
    max_relative_error,
    scenario_params,
)

pytestmark = pytest.mark.fmu

OUTPUTS = ("p_x", "p_y", "p_z", "e_z", "height", "grad_x")


@pytest.fixture(scope="module")
def plant(fmu_paths: dict[str, Path]) -> Path:
    return fmu_paths["AfmPlantFmu"]


def _drive(n: int, seed: int) -> dict[str, np.ndarray]:
    """Amplifier commands that move the tip over a few um and the Z actuator a little."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    return {"u_x": 4.0 * np.sin(2e-3 * k) + 0.2 * rng.standard_normal(n),
            "u_y": 3.0 * np.cos(1.3e-3 * k) + 0.2 * rng.standard_normal(n),
            "u_z": 50.0 * np.sin(5e-3 * k)}


def test_replays_the_reference_plant(plant: Path,
                                     recorded: tuple[Scene, SimulationResult]) -> None:
    ps, run = recorded
    fmu = FmuInstance(plant, scenario_params(ps)["plant"])
    try:
        got = fmu.replay({u: run.column(u) for u in ("u_x", "u_y", "u_z")}, OUTPUTS, ps.h)
    finally:
        fmu.close()
    want = np.column_stack([run.column(c) for c in OUTPUTS])
    assert max_relative_error(got, want) <= 1e-9


def test_variable_steps_match_the_discretised_actuators(plant: Path) -> None:
    # A tau-uniform master sizes each step; the plant must rediscretise per step size.
    steps = np.tile([1e-4, 2.5e-4, 5e-5, 1e-4, 3e-4], 300)
    drive = _drive(len(steps), seed=3)
    fmu = FmuInstance(plant)
    try:
        got = fmu.replay(drive, ("p_x", "p_y", "p_z"), steps)
    finally:
        fmu.close()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnstableModelWarning)
        models = [DiscreteStateSpace(m, 1e-4) for m in (x_actuator(), y_actuator(),
                                                           z_actuator())]
    want = np.empty_like(got)
    for k, h in enumerate(steps):
        for i, (model, u) in enumerate(zip(models, ("u_x", "u_y", "u_z"), strict=True)):
            want[k, i] = model.output()
            model.set_step(h)
            model.step(drive[u][k])
    assert max_relative_error(got, want) <= 1e-9
    assert np.max(np.abs(want[:, 0])) > 1.0  # the tip did move


def test_grating_rotated_by_90_degrees_has_stripes_along_x(plant: Path) -> None:
    grating = SigmoidGrating()
    fmu = FmuInstance(plant, {"sample": "grating", "sample_rotation": 90.0})
    try:
        got = fmu.replay(_drive(2000, seed=5), ("p_x", "p_y", "p_z", "e_z", "grad_x",
                                                "grad_y"), 1e-4)
    finally:
        fmu.close()
    _, p_y, p_z, e_z, grad_x, grad_y = got.T
    # Turned by 90 degrees, the grating's x profile runs along y.
    h, dh, _ = grating.height_and_gradient(p_y, np.zeros_like(p_y))
    assert max_relative_error(e_z - p_z, h) <= 1e-9
    assert max_relative_error(grad_y, dh) <= 1e-9
    assert np.max(np.abs(grad_x)) <= 1e-9 * np.max(np.abs(dh))
    assert np.ptp(h) > 10.0  # the tip crossed grating edges


def test_rotated_gradient_is_the_derivative_of_the_rotated_height(plant: Path) -> None:
    grating = SigmoidGrating(pitch_y=2.0)  # 2-D, so both components matter
    angle = math.radians(30.0)
    params = {"sample": "grating", "grating_pitch_y": 2.0, "sample_rotation": 30.0}
    fmu = FmuInstance(plant, params)
    try:
        got = fmu.replay(_drive(1500, seed=9), ("p_x", "p_y", "height", "grad_x", "grad_y"),
                         1e-4)
    finally:
        fmu.close()
    p_x, p_y, height, grad_x, grad_y = got.T

    def turned(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        c, s = math.cos(angle), math.sin(angle)
        return grating.height(c * x + s * y, c * y - s * x)

    d = 1e-6
    assert max_relative_error(height, turned(p_x, p_y)) <= 1e-9
    assert max_relative_error(grad_x, (turned(p_x + d, p_y) - turned(p_x - d, p_y)) / (2 * d)
                              ) <= 1e-6
    assert max_relative_error(grad_y, (turned(p_x, p_y + d) - turned(p_x, p_y - d)) / (2 * d)
                              ) <= 1e-6


@pytest.mark.parametrize("kind", ["npy", "gsf"])
def test_height_map_file_reproduces_a_plane(plant: Path, tmp_path: Path, kind: str) -> None:
    # A bicubic spline interpolates a plane exactly: h = 3 x + 2 y nm over 8 x 8 um.
    n = 33
    centres = -4.0 + (np.arange(n) + 0.5) * 8.0 / n
    heights = 3.0 * centres[None, :] + 2.0 * centres[:, None]  # rows along y
    if kind == "npy":
        path = tmp_path / "plane.npy"
        np.save(path, heights)
        params = {"height_map_size_x": 8.0, "height_map_unit": "nm"}
    else:
        path = tmp_path / "plane.gsf"
        gsffile.write_gsf(path, (heights * 1e-9).astype(np.float32), {
            "XReal": 8e-6, "YReal": 8e-6, "XYUnits": "m", "ZUnits": "m"})
        params = {}
    fmu = FmuInstance(plant, {"sample": "height_map", "height_map_path": str(path), **params})
    try:
        got = fmu.replay(_drive(1500, seed=2), ("p_x", "p_y", "height", "grad_x", "grad_y"),
                         1e-4)
    finally:
        fmu.close()
    p_x, p_y, height, grad_x, grad_y = got.T
    assert np.max(np.abs(p_x)) < 3.8 and np.max(np.abs(p_y)) < 3.8  # inside the map
    tol = 1e-5 if kind == "npy" else 1e-4  # .gsf stores float32
    assert max_relative_error(height, 3.0 * p_x + 2.0 * p_y) <= tol
    assert np.allclose(grad_x, 3.0, rtol=tol) and np.allclose(grad_y, 2.0, rtol=tol)


def test_unstable_zo_repair_is_logged(plant: Path) -> None:
    fmu = FmuInstance(plant, {"z_fix": "coefficient"})
    try:
        log = "\n".join(fmu.log)
    finally:
        fmu.close()
    assert "G_zo is unstable" in log and "fix='coefficient' applied" in log


def test_outputs_in_initialisation_mode_follow_the_parameters(plant: Path) -> None:
    # FMI 2.0 lets a master read calculated outputs before exitInitializationMode.
    # An offset that puts a feature's edge under the tip at rest: e_z is far from 0.
    fmu = FmuInstance(plant, {"sample": "grating", "grating_offset": 0.75}, start=False)
    try:
        before = fmu.get("e_z")
        fmu.start()
        after = fmu.get("e_z")
    finally:
        fmu.close()
    assert before == after == pytest.approx(SigmoidGrating(offset=0.75).height(0.0, 0.0),
                                            rel=1e-12)
    assert before > 1.0


def test_state_restore_replays_the_same_future(plant: Path) -> None:
    drive = _drive(3000, seed=4)
    fmu = FmuInstance(plant)
    try:
        first = {k: v[:1500] for k, v in drive.items()}
        rest = {k: v[1500:] for k, v in drive.items()}
        fmu.replay(first, OUTPUTS, 1e-4)
        state = fmu.slave.getFMUstate()
        a = fmu.replay(rest, OUTPUTS, 1e-4)
        fmu.slave.setFMUstate(state)
        b = fmu.replay(rest, OUTPUTS, 1e-4)
        fmu.slave.setFMUstate(state)
        c = fmu.replay(rest, OUTPUTS, 1e-4)
        fmu.slave.freeFMUstate(state)
    finally:
        fmu.close()
    assert np.array_equal(a, b) and np.array_equal(a, c)
    assert np.ptp(a[:, 0]) > 0.1


@pytest.mark.parametrize(("params", "match"), [
    ({"sample": "moon"}, "parameter 'sample' must be one of"),
    ({"bent_plane_a": math.nan}, "parameter 'bent_plane_a' must be finite"),
    ({"sample": "grating", "grating_duty_cycle": 1.0},
     "parameter 'grating_duty_cycle' must be < 1, got 1.0"),
    ({"sample": "grating", "grating_pitch": 0.0}, "parameter 'grating_pitch' must be > 0"),
    ({"z_fix": "none"}, "parameters 'z_fix', 'coefficients', 'allow_unstable_z': G_zo is "
                        "unstable"),
    ({"coefficients": "five_digit"}, "parameter 'coefficients' must be one of"),
    ({"sample": "height_map"}, "parameter 'height_map_path' must name a .npy or .gsf file"),
    ({"sample": "height_map", "height_map_path": "/nonexistent/map.npy",
      "height_map_size_x": 4.0}, "/nonexistent/map.npy: no such file"),
    ({"sample": "height_map", "height_map_path": "map.npy"}, "'height_map_size_x' must be"),
    ({"sample": "height_map", "height_map_path": "map.tif"}, "must end in .npy or .gsf"),
], ids=["sample", "a-nan", "duty", "pitch", "z-fix-none", "coefficients", "no-path",
        "no-file", "no-size", "suffix"])
def test_bad_parameter_fails_initialisation_naming_it(plant: Path, params: dict,
                                                     match: str) -> None:
    log = initialisation_error(plant, params)
    assert "AfmPlantFmu" in log and match in log, log
