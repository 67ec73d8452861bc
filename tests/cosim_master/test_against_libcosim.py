"""Every scenario, and so every FMU, in libcosim against our master in its Jacobi mode.

libcosim's fixed-step algorithm reads every output after the step; ``--algorithm jacobi``
does the same, so the two engines must agree to round-off on the same SSP, unchanged:
the README says 1e-13 (max |libcosim - ours| over max |ours|, per signal; measured
3e-14 at most, on the spiral's ``p_x``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim_master.observers import read_timeseries
from cosim_master.runner import run_scenario

pytestmark = [pytest.mark.fmu, pytest.mark.libcosim]
pytest.importorskip("libcosimpy")

STOP = 0.1  # s: 1000 steps, about 0.6 s in libcosim
SIGNALS = ("tau", "eps", "e_z", "p_x", "p_y", "p_z")


@pytest.mark.parametrize("name", ["scenario1", "scenario2", "scenario1_fixed",
                                  "scenario2_fixed", "raster_es", "raster_ren",
                                  "raster_fixed"])
def test_libcosim_and_the_jacobi_master_agree(build_dir: Path, tmp_path: Path,
                                              name: str) -> None:
    from fmus.libcosim_run import run_libcosim

    ssp = build_dir / f"{name}.ssp"
    status, out = run_scenario(ssp, output_dir=tmp_path, stop_time=STOP, mode="jacobi",
                               images=False, quiet=True)
    assert status.ok, status.reason
    names, _, data = read_timeseries(out)
    ours = {n: data[:, i] for i, n in enumerate(names)}
    refs = {"tau": "adapter.tau", "eps": "adapter.eps", "e_z": "plant.e_z",
            "p_x": "plant.p_x", "p_y": "plant.p_y", "p_z": "plant.p_z"}
    theirs = run_libcosim(ssp, stop_time=STOP, variables=list(refs.values()))
    n = theirs.steps
    assert n == round(STOP / 1e-4)
    # libcosim records t = h ... n h; our rows are t = 0 ... n h.
    np.testing.assert_array_equal(theirs.column("time"), ours["time"][1:n + 1])
    for sig in SIGNALS:
        a, b = theirs.column(refs[sig]), ours[sig][1:n + 1]
        scale = max(np.max(np.abs(b)), 1e-12)
        assert np.max(np.abs(a - b)) <= 1e-13 * scale, (name, sig, np.max(np.abs(a - b)))
