"""Benchmark: ``cosim run`` of a scenario end to end, and where its time goes.

Two measurements in one go:

1. the command a user types, ``cosim run SSP`` with its default outputs, in a fresh
   Python process, start to finish (wall time, so imports and process start count);
2. the same run in this process with every phase timed apart: loading the SSP, setting up
   and initialising the FMUs, stepping (the kernel, or the Python loop), each observer's
   share (the time series writer, images, plot, summary, progress), and the writing of
   the files at the end.

    python benchmarks/bench_cosim_run.py build/scenario1_native.ssp
    python benchmarks/bench_cosim_run.py build/scenario1_native.ssp --kernel python
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


class _Timed:
    """An observer that times the hooks of the one it wraps."""

    def __init__(self, inner: Any, spent: dict[str, float]) -> None:
        self.inner, self.spent = inner, spent

    def _call(self, hook: str, *args: Any) -> None:
        t0 = time.perf_counter()
        getattr(self.inner, hook)(*args)
        self.spent[f"{type(self.inner).__name__}.{hook}"] += time.perf_counter() - t0

    def simulation_initialized(self, info: Any) -> None:
        self._call("simulation_initialized", info)

    def block_complete(self, block: Any) -> None:
        self._call("block_complete", block)

    def finished(self, status: Any) -> None:
        self._call("finished", status)


def end_to_end(ssp: Path, kernel: str) -> float:
    """Wall time of ``cosim run`` in a new process, with its default outputs."""
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "cosim_master.cli", "run", str(ssp), "--quiet",
                        "--kernel", kernel, "--output-dir", out], check=True)
        return time.perf_counter() - t0


def phases(ssp: Path, kernel: str) -> tuple[dict[str, float], Any]:
    """Seconds per phase of the same run, in this process."""
    from cosim_master.observers import default_observers
    from cosim_master.options import RunOptions
    from cosim_master.scan_run import build_run
    from cosim_master.ssp_loader import load

    spent: dict[str, float] = defaultdict(float)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        scenario = load(ssp)
        t1 = time.perf_counter()
        run = build_run(scenario, RunOptions(kernel=kernel), Path(out))
        run.setup()
        run.initialize()
        t2 = time.perf_counter()
        observers = [_Timed(o, spent) for o in default_observers(Path(out), quiet=True)]
        status = run.run(observers)
        t3 = time.perf_counter()
    observed = sum(spent.values())
    finish = sum(v for k, v in spent.items() if k.endswith(".finished"))
    table = {"load SSP": t1 - t0, "set up and initialise FMUs": t2 - t1,
             "stepping (kernel or loop)": t3 - t2 - observed,
             "observers, per block (recording)": observed - finish,
             "observers, at the end (files)": finish}
    table.update({f"  {k}": v for k, v in sorted(spent.items())})
    return table, status


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ssp", type=Path)
    parser.add_argument("--kernel", choices=("compiled", "python"), default="compiled")
    args = parser.parse_args()
    wall = end_to_end(args.ssp, args.kernel)
    table, status = phases(args.ssp, args.kernel)
    print(f"cosim run {args.ssp} (--kernel {args.kernel}): {status.steps} steps, "
          f"{status.t_end:.2f} s of scan")
    print(f"  end to end, new process, default outputs: {wall:.2f} s "
          f"({status.t_end / wall:.1f}x real time)")
    print("  in this process, by phase:")
    for name, seconds in table.items():
        print(f"    {name:<52}{seconds:8.3f} s")
    print(f"  stepping per step: {1e6 * table['stepping (kernel or loop)'] / status.steps:.2f} us")


if __name__ == "__main__":
    main()
