"""Benchmark: what the live view costs a run's stepping, in one process.

The same scenario (Scenario Two, the native FMUs where built) is stepped alternately
without any observer and with the live view's observer alone, a page connected (a
process reading the server-sent events, as a browser does), ``--repeats`` times each; set-up
(loading FMUs, starting the view's server) is timed apart. Printed:

- stepping time per step without and with the live view, and their ratio: wall time
  (median and best of the runs) and the CPU time of this process (median), which on a
  shared machine leaves out the time the run waited for a core (the live view's server
  is another process: its CPU is reported apart);
- the live view's own cost inside the run, timed call by call: microseconds per block of
  recorded rows and that as a fraction of the block's stepping time (with the compiled
  kernel by default, ``--kernel python`` for the Python loop), and in HIL (1024 rows at
  100 us per step); and the same call on a block still in the cache;
- the CPU time the view's server process used, per second of the run (the other core).

    python benchmarks/bench_live_view.py                       # 10 s of physical time
    python benchmarks/bench_live_view.py --stop-time 30 --repeats 5
    python benchmarks/bench_live_view.py --ssp build/scenario1_native.ssp
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

KERNEL_BLOCK_ROWS = 4096
HIL_US_PER_STEP = 100.0
HIL_BLOCK_ROWS = 1024

_PAGE = """
import sys, urllib.request
with urllib.request.urlopen(sys.argv[1], timeout=60) as events:
    for line in events:
        pass
"""


class _Timed:
    """Delegates to an observer and times each ``block_complete`` call."""

    def __init__(self, observer: Any) -> None:
        self.observer = observer
        self.block_s: list[float] = []
        self.block_rows: list[int] = []

    def simulation_initialized(self, info: Any) -> None:
        self.observer.simulation_initialized(info)

    def block_complete(self, block: np.ndarray) -> None:
        t0 = time.perf_counter()
        self.observer.block_complete(block)
        self.block_s.append(time.perf_counter() - t0)
        self.block_rows.append(len(block))
        self.width = block.shape[1]

    def finished(self, status: Any) -> None:
        self.observer.finished(status)


def _step(ssp: Path, stop_time: float, live: bool, kernel: str) -> dict[str, Any]:
    from cosim_master.live.session import LiveView
    from cosim_master.options import RunOptions
    from cosim_master.scan_run import build_run
    from cosim_master.ssp_loader import load

    with tempfile.TemporaryDirectory() as out:
        wall0 = time.perf_counter()
        execution = build_run(load(ssp), RunOptions(stop_time=stop_time, kernel=kernel),
                              Path(out))
        execution.setup()
        execution.initialize()
        observers: list[Any] = []
        view = page = timed = None
        if live:
            view = LiveView(None)
            timed = _Timed(view.attach(execution)[0])
            observers = [timed]
            page = subprocess.Popen([sys.executable, "-c", _PAGE, view.url.replace(
                "/?", "/events?")], stdout=subprocess.DEVNULL)
            time.sleep(1.0)  # the server process imports and the page connects
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu1 = time.process_time()
        wall1 = time.perf_counter()
        status = execution.run(observers)
        wall2 = time.perf_counter()
        cpu2 = time.process_time()
        result: dict[str, Any] = {"steps": status.steps, "setup_s": wall1 - wall0,
                                  "step_s": wall2 - wall1, "cpu_s": cpu2 - cpu1}
        if view is not None:
            view.close(out)
            page.wait(10)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            # Children's CPU includes the page process; both are what a viewer costs.
            result["server_cpu_s"] = (after.ru_utime + after.ru_stime
                                      - before.ru_utime - before.ru_stime)
            result["block_s"] = timed.block_s
            result["block_rows"] = timed.block_rows
            result["width"] = timed.width
    if not status.ok:
        raise SystemExit(f"run failed: {status.reason}")
    return result


def _hot_block_cost(width: int, rows: int = KERNEL_BLOCK_ROWS, calls: int = 2000) -> float:
    """Median seconds of the live view's ``block_complete`` on a block in the cache."""
    from cosim_master.live.observer import LiveObserver
    from cosim_master.live.probes import Probe
    from cosim_master.live.ring import RingWriter, create_ring_file

    fd = create_ring_file()
    ring = RingWriter(fd)
    ring.configure(width)
    observer = LiveObserver(ring, None, Probe(("wall",), lambda out: out.__setitem__(
        0, time.monotonic())))
    block = np.random.default_rng(0).standard_normal((rows, width))
    times = []
    for _ in range(calls):
        block[:, 0] += 1.0  # as the kernel does: the rows were just written
        t0 = time.perf_counter()
        observer.block_complete(block)
        times.append(time.perf_counter() - t0)
    ring.close()
    os.close(fd)
    return float(np.median(times[calls // 10:]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ssp", type=Path, default=None,
                        help="default build/scenario2_native.ssp (scenario2.ssp without it)")
    parser.add_argument("--stop-time", type=float, default=10.0,
                        help="physical seconds per run (default 10: 100 000 steps)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--kernel", choices=("compiled", "python"), default="compiled")
    args = parser.parse_args()
    ssp = args.ssp
    if ssp is None:
        native = Path("build/scenario2_native.ssp")
        ssp = native if native.exists() else Path("build/scenario2.ssp")
    if not ssp.exists():
        raise SystemExit(f"{ssp}: not found (run cosim build first)")
    print(f"{ssp}, {args.stop_time:g} s of physical time per run, {args.repeats} x "
          f"(without, with the live view), the {args.kernel} stepping loop", flush=True)
    runs: dict[bool, list[dict[str, Any]]] = {False: [], True: []}
    for _ in range(args.repeats):
        for live in (False, True):
            r = _step(ssp, args.stop_time, live, args.kernel)
            runs[live].append(r)
            print(f"  {'with   ' if live else 'without'}: {r['steps']} steps, stepping "
                  f"{r['step_s']:.2f} s wall ({1e6 * r['step_s'] / r['steps']:.2f} us/step), "
                  f"{r['cpu_s']:.2f} s CPU", flush=True)

    def us(key: str, how: Any) -> dict[bool, float]:
        return {live: 1e6 * how(r[key] / r["steps"] for r in rs) for live, rs in runs.items()}

    for label, key, how in (("wall, median", "step_s", statistics.median),
                            ("wall, best", "step_s", min),
                            ("CPU of this process, median", "cpu_s", statistics.median)):
        v = us(key, how)
        print(f"stepping ({label} of {args.repeats}): {v[False]:.2f} us/step without, "
              f"{v[True]:.2f} with the live view: ratio {v[True] / v[False]:.3f}")
    per_step = {live: value * 1e-6 for live, value in us("step_s", min).items()}
    blocks = np.concatenate([r["block_s"] for r in runs[True]])
    rows = np.concatenate([r["block_rows"] for r in runs[True]])
    full = rows == rows.max()
    cost = float(np.median(blocks[full]))
    block_rows = int(rows.max())
    stepping = block_rows * per_step[False]
    print(f"the live view inside the run: {1e6 * cost:.1f} us per block of {block_rows} rows "
          f"(median; p99 {1e6 * float(np.percentile(blocks[full], 99)):.1f} us, max "
          f"{1e6 * float(blocks.max()):.1f} us), {100 * cost / stepping:.2f} % of the block's "
          "stepping time")
    hot = _hot_block_cost(runs[True][0]["width"])
    print(f"  a block still in the cache: {1e6 * hot:.1f} us per {KERNEL_BLOCK_ROWS} rows, "
          f"{100 * hot / (KERNEL_BLOCK_ROWS * per_step[False]):.2f} % of the stepping")
    hil_cost = cost * HIL_BLOCK_ROWS / block_rows
    print(f"  in HIL ({HIL_US_PER_STEP:g} us/step, blocks of {HIL_BLOCK_ROWS}): "
          f"{100 * hil_cost / (HIL_BLOCK_ROWS * HIL_US_PER_STEP * 1e-6):.3f} % of the "
          "step period")
    cpu = statistics.median(r["server_cpu_s"] / r["step_s"] for r in runs[True])
    print(f"the view's server process and the page's reader: {cpu:.3f} s of CPU per second "
          "of run (on the other core)")


if __name__ == "__main__":
    main()
