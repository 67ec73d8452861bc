"""Shared fixtures for the test suite."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import pytest

# Tests never open a window; tiny matrices gain nothing from BLAS threads.
matplotlib.use("Agg")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


@pytest.fixture(scope="session")
def build_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Every FMU and SSP scenario of ``fmus.build``, built once per test session.

    ``COSIM_TEST_BUILD_DIR`` names the build of another session to use instead (the test
    of the tests runs parts of the suite in subprocesses on its own build).
    """
    from fmus.build import build_all

    given = os.environ.get("COSIM_TEST_BUILD_DIR")
    if given:
        return Path(given)
    out = tmp_path_factory.mktemp("build")
    build_all(out, log=None)
    return out
