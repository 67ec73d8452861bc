"""The test of the tests: each deliberate fault of :mod:`tests.mutations` fails the suite.

For every mutation, the tests that hold the claim it breaks run in a subprocess twice, on
this session's build: with the mutation they must fail, without it pass (so the failure is
the mutation's, not the harness's).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.fmu]

ROOT = Path(__file__).resolve().parents[1]

# mutation -> the tests that must catch it (the README claim each holds)
CAUGHT_BY = {
    # "bit-identical (0.0 difference over 20 000 steps)": the Gauss-Seidel order
    "jacobi-order": ["tests/cosim_master/test_cosim_run.py::"
                     "test_first_seconds_equal_the_reference_simulator"],
    # "XY controller bit-identical to the Python FMU" (the old 1e-9 let 1e-10 through)
    "controller-gain-1e-10": ["tests/fmus/test_native_components.py::"
                              "test_xy_controller_replays_the_recorded_scenario"],
    # impairments checked by their effect, not by the settings echoed back
    "daq-ignores-noise": ["tests/cosim_master/hil/test_session.py::"
                          "test_noise_quantisation_and_latency_have_their_effect"],
    # each sweep row is its own point's run (the old rel=0.2 let swapped points through)
    "sweep-points-swapped": ["tests/cosim_master/sweep/test_sweep_run.py::"
                             "test_sweep_runs_on_two_workers_then_skips_everything"],
}


def _pytest(tests: list[str], build_dir: Path, mutation: str | None) -> subprocess.CompletedProcess:
    env = {**os.environ, "COSIM_TEST_BUILD_DIR": str(build_dir)}
    env.pop("COSIM_MUTATION", None)
    if mutation is not None:
        env["COSIM_MUTATION"] = mutation
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "tests.mutations", "-p",
         "no:cacheprovider", *tests], cwd=ROOT, env=env, capture_output=True, text=True,
        timeout=900)


@pytest.mark.parametrize("mutation", list(CAUGHT_BY))
def test_the_suite_catches_the_mutation(mutation: str, build_dir: Path) -> None:
    tests = CAUGHT_BY[mutation]
    mutated = _pytest(tests, build_dir, mutation)
    assert mutated.returncode == 1 and " failed" in mutated.stdout, \
        f"{mutation} was not caught:\n{mutated.stdout[-3000:]}\n{mutated.stderr[-2000:]}"
    clean = _pytest(tests, build_dir, None)
    assert clean.returncode == 0, f"without {mutation}:\n{clean.stdout[-3000:]}"
