"""The scan generator FMU, driven through fmpy, against plant_models' scan patterns."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from plant_models.closed_loop import SimulationResult
from plant_models.scan_patterns import PATTERNS, pattern_from_spec
from plant_models.scenes import Scene
from tests.fmus.support import (
    FmuInstance,
    initialisation_error,
    max_relative_error,
    scenario_params,
)

pytestmark = pytest.mark.fmu


@pytest.fixture(scope="module")
def generator(fmu_paths: dict[str, Path]) -> Path:
    return fmu_paths["ScanGeneratorFmu"]


def _evaluate(fmu: FmuInstance, taus: np.ndarray) -> tuple[np.ndarray, list[int], list[bool]]:
    """Outputs after setting each tau (direct feedthrough: no step needed in between)."""
    r = np.empty((len(taus), 2))
    lines, done = [], []
    for k, tau in enumerate(taus.tolist()):
        fmu.set(tau=tau)
        r[k] = fmu.get("r_x"), fmu.get("r_y")
        lines.append(fmu.get("line"))
        done.append(bool(fmu.get("scan_done")))
        fmu.step(1e-4)
    return r, lines, done


def test_replays_the_reference_scan(generator: Path,
                                    recorded: tuple[Scene, SimulationResult]) -> None:
    ps, run = recorded
    fmu = FmuInstance(generator, scenario_params(ps)["scan_generator"])
    try:
        r, lines, _ = _evaluate(fmu, run.column("tau"))
    finally:
        fmu.close()
    want = np.column_stack([run.column("r_x"), run.column("r_y")])
    assert max_relative_error(r, want) <= 1e-9
    assert lines == [ps.pattern.line_index(t) for t in run.column("tau")]


@pytest.mark.parametrize("name", sorted(PATTERNS))
def test_every_pattern_with_its_lines_scan_end_and_scans(generator: Path, name: str) -> None:
    params = {"pattern": name, "scan_size": 3.0, "line_period": 0.02, "n_lines": 12,
              "scans": 2}
    pattern = pattern_from_spec(name, size=3.0, line_period=0.02, n_lines=12)
    taus = np.linspace(0.0, 2.2 * pattern.tau_end, 997)
    fmu = FmuInstance(generator, params)
    try:
        assert fmu.get("tau_end") == pattern.tau_end
        r, lines, done = _evaluate(fmu, taus)
    finally:
        fmu.close()
    rx, ry = pattern.reference(taus)
    assert max_relative_error(r, np.column_stack([rx, ry])) <= 1e-9
    assert lines == [pattern.line_index(t) for t in taus.tolist()]
    assert done == [pattern.scan_done(t, scans=2) for t in taus.tolist()]
    assert any(done) and not all(done)


def test_outputs_depend_on_tau_only_directly(generator: Path) -> None:
    fmu = FmuInstance(generator)
    try:
        outputs = {u.variable.name: [d.name for d in u.dependencies] for u in fmu.md.outputs}
    finally:
        fmu.close()
    assert outputs == {"r_x": ["tau"], "r_y": ["tau"], "line": ["tau"], "scan_done": ["tau"]}


def test_outputs_in_initialisation_mode_follow_the_parameters(generator: Path) -> None:
    fmu = FmuInstance(generator, {"pattern": "spiral", "n_lines": 40}, start=False)
    try:
        fmu.set(tau=0.123)
        before = (fmu.get("r_x"), fmu.get("r_y"), fmu.get("tau_end"))
        fmu.start()
        after = (fmu.get("r_x"), fmu.get("r_y"), fmu.get("tau_end"))
    finally:
        fmu.close()
    spiral = pattern_from_spec("spiral", n_lines=40)
    assert before == after == (*spiral.reference(0.123), spiral.tau_end)


@pytest.mark.parametrize(("params", "match"), [
    ({"pattern": "zigzag"}, "parameter 'pattern' must be one of"),
    ({"scans": 0}, "parameter 'scans' must be >= 1"),
    ({"scan_size": 0.0}, "parameter 'scan_size' must be > 0 um"),
], ids=["pattern", "scans", "size"])
def test_bad_parameter_fails_initialisation_naming_it(generator: Path, params: dict,
                                                     match: str) -> None:
    log = initialisation_error(generator, params)
    assert "ScanGeneratorFmu" in log and match in log, log
