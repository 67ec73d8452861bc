"""The two adaptation laws on the synthetic plant of issue 13, driven through the FMUs.

``e_z = c eps sin(omega_l tau)``: the line metric is ``c`` times the rate at the line's
largest ``|sin|``, the optimum without the dither ``eps* = e_z*/c``. Scenario One's tuning,
``tau`` advancing ``1e-4`` per step. A cell *settles after K dither periods* when every
whole dither period from the K-th on has its mean ``L_e`` within 2 % of ``e_z*`` and
``eps_hat`` off its limits.

- the synthetic scan through the native FMU, the pythonfmu FMU and the core: equal arrays;
- the robust law settles on every cell of ``c`` in 75-600 nm and starts 0.25-4 ``eps*``
  within 10 dither periods (measured: 5 at most); the paper's law does not settle on most
  of them (pinned: the failure the issue reports);
- with sensor noise (0.05 and 0.2 nm RMS) the robust law still holds the mean ``L_e`` at
  ``e_z*`` from every start, ``eps_hat`` off its limits, and settles lower: the noise
  raises the line maximum.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cosim_master.reproduce.basin import basin_params, settled, synthetic_scan
from es_controller_fmu import ExtremumSeekingAdapter

pytestmark = pytest.mark.fmu

NATIVE = "ExtremumSeekingAdapterNative"
PYTHON = "ExtremumSeekingAdapterFmu"
SLOPES = (75.0, 106.0, 150.0, 212.0, 300.0, 424.0, 600.0)
FACTORS = (0.25, 0.5, 1.0, 2.0, 4.0)
MOST = 10  # dither periods the robust law may take to settle (the issue allows ~30)
OMEGA_L = 2.0 * math.pi / 0.01
E_STAR = 4.0


@pytest.fixture(scope="module")
def native(fmu_paths: dict[str, Path]) -> Path:
    if NATIVE not in fmu_paths:
        pytest.skip("the native FMUs were not built (no C compiler)")
    return fmu_paths[NATIVE]


def _core_scan(params: object, c: float, periods: float) -> np.ndarray:
    """The synthetic scan of the core, stepped as synthetic_scan steps the FMU."""
    adapter = ExtremumSeekingAdapter(params)
    n = round(periods * adapter.params.dither_period / 1e-4)
    rows = np.empty((n, 4))
    for k in range(n):
        eps, tau = adapter.eps, adapter.tau
        rows[k] = (tau, adapter.eps_hat, adapter.L_e, adapter.limit_active)
        adapter.step(1e-4 / eps, c * eps * math.sin(OMEGA_L * tau))
    return rows


@pytest.mark.parametrize("law", ["paper", "robust"])
def test_the_synthetic_scan_is_the_same_through_either_fmu_and_the_core(
        fmu_paths: dict[str, Path], native: Path, law: str) -> None:
    params = basin_params(law, 300.0, 4.0)
    want = _core_scan(params, 300.0, 6)
    for path in (native, fmu_paths[PYTHON]):
        run = synthetic_scan(path, params, 300.0, 6)
        got = np.column_stack([run.tau, run.eps_hat, run.L_e, run.limit_active])
        assert np.array_equal(got, want), path.name
    assert want[-1, 1] < 0.5 * want[0, 1]  # the estimate moved (down, towards eps*)


@pytest.mark.parametrize(("c", "factor"), [(75.0, 0.25), (600.0, 4.0), (212.0, 1.0)],
                         ids=["c75-0.25", "c600-4", "c212-1"])
def test_the_robust_law_settles_on_corners_of_the_grid(native: Path, c: float,
                                                       factor: float) -> None:
    run = synthetic_scan(native, basin_params("robust", c, factor), c, 20)
    assert settled(run) <= MOST


def test_the_paper_law_loses_the_steep_plants(native: Path) -> None:
    # Pinned failure (issue 13): at its own optimum on the steepest plant, and from a
    # start four times too fast on the gentlest, the paper's law does not settle.
    for c, factor in ((600.0, 1.0), (75.0, 4.0)):
        run = synthetic_scan(native, basin_params("paper", c, factor), c, 30)
        assert math.isnan(settled(run)), (c, factor)


@pytest.mark.slow
def test_the_robust_law_settles_on_every_cell_the_paper_law_on_few(native: Path) -> None:
    periods = 60
    grids = {law: np.array([[settled(synthetic_scan(native, basin_params(law, c, f), c,
                                                    periods)) for f in FACTORS]
                            for c in SLOPES]) for law in ("paper", "robust")}
    robust, paper = grids["robust"], grids["paper"]
    assert np.all(np.isfinite(robust)) and robust.max() <= MOST, robust
    # Measured: the paper's law settles on 15 of 35 cells (near starts on gentle slopes,
    # and at eps* up to c = 300; never from 4 eps*).
    assert np.isfinite(paper).sum() < 0.5 * paper.size, paper


@pytest.mark.slow
@pytest.mark.parametrize("noise", [0.05, 0.2])
def test_the_robust_law_holds_the_set_point_with_sensor_noise(native: Path,
                                                              noise: float) -> None:
    for i, c in enumerate(SLOPES):
        for j, factor in enumerate(FACTORS):
            params = basin_params("robust", c, factor)
            run = synthetic_scan(native, params, c, 40, noise=noise, seed=10 * i + j)
            tail = run.tau >= 20 * params.dither_period
            assert run.L_e[tail].mean() == pytest.approx(E_STAR, rel=0.02), (c, factor)
            assert not run.limit_active[tail].any(), (c, factor)
            # The noise lifts the line maximum: the rate settles below e_z*/c, by about
            # 3 noise RMS of line error (measured 0.9-1.2 of the noiseless rate at 0.2 nm).
            ratio = run.eps_hat[tail].mean() / (E_STAR / c)
            assert 1.0 - 0.2 * noise / 0.05 < ratio < 1.0, (c, factor, ratio)
