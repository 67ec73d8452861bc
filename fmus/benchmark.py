"""Microseconds per ``doStep`` of each built FMU, called through fmpy.

This module's one job is the per-component cost the master pays per communication
step: ``python -m fmus.benchmark [--build-dir build] [--steps 20000]`` instantiates
each FMU with its default parameters and times (a) ``fmi2DoStep`` alone through
fmpy's raw binding (what a master with preallocated buffers pays for the step) and
(b) a master's full exchange through fmpy's Python wrappers: ``setReal`` of every
input, ``doStep``, ``getReal`` of every output.
"""

from __future__ import annotations

import argparse
import atexit
import shutil
import sys
import tempfile
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import fmpy
from fmpy.fmi2 import FMU2Slave

__all__ = ["benchmark_fmu", "main"]


def benchmark_fmu(path: Path, steps: int = 20_000, h: float = 1e-4) -> dict[str, float]:
    """``{"do_step_us": ..., "exchange_us": ...}`` for the FMU at ``path``."""
    md = fmpy.read_model_description(str(path))
    # A pythonfmu FMU's sources must stay until the process ends (shared sys.modules).
    unzipped = tempfile.mkdtemp(prefix="fmu_bench_")
    atexit.register(shutil.rmtree, unzipped, ignore_errors=True)
    fmpy.extract(str(path), unzipdir=unzipped)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    inputs = [v.valueReference for v in md.modelVariables
              if v.causality == "input" and v.type == "Real"]
    outputs = [v.valueReference for v in md.modelVariables
               if v.causality == "output" and v.type == "Real"]
    values = [0.01] * len(inputs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        slave.instantiate()
    initialised = False
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        initialised = True
        raw = slave.fmi2DoStep
        component = slave.component
        t0 = time.perf_counter()
        failed = 0
        for k in range(steps):
            failed |= raw(component, k * h, h, 1)
        do_step = (time.perf_counter() - t0) / steps
        if failed:  # a failing FMU must not be timed as if it worked
            raise RuntimeError(f"{path.name}: fmi2DoStep returned an error status")
        t0 = time.perf_counter()
        for k in range(steps, 2 * steps):
            if inputs:
                slave.setReal(inputs, values)
            slave.doStep(k * h, h)
            slave.getReal(outputs)
        exchange = (time.perf_counter() - t0) / steps
    finally:
        if initialised:  # FMI 2 allows no terminate before initialisation has ended
            slave.terminate()
        slave.freeInstance()
    return {"do_step_us": 1e6 * do_step, "exchange_us": 1e6 * exchange}


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m fmus.benchmark [--build-dir build] [--steps N]``."""
    parser = argparse.ArgumentParser(prog="python -m fmus.benchmark", description=__doc__)
    parser.add_argument("--build-dir", type=Path, default=Path("build"))
    parser.add_argument("--steps", type=int, default=20_000)
    args = parser.parse_args(argv)
    paths = sorted(args.build_dir.glob("*.fmu"))
    if not paths:
        print(f"no .fmu in {args.build_dir}; run python -m fmus.build first", file=sys.stderr)
        return 1
    print(f"{'FMU':28s} {'doStep us':>10s} {'set+doStep+get us':>18s}")
    for path in paths:
        r = benchmark_fmu(path, args.steps)
        print(f"{path.stem:28s} {r['do_step_us']:10.1f} {r['exchange_us']:18.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
