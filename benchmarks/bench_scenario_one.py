"""Benchmark: Scenario One through the co-simulation master and the monolithic reference.

All engines run in this one process, on the same scan (the paper's Scenario One, ES
adapter from eps_hat(0) = 0.02, 10 kHz), so the ratios between them are meaningful on
any machine: the monolithic reference, the master over the seven pythonfmu FMUs
(``scenario1.ssp``) and, when the native FMUs were built (a C compiler is there), the
master over the native C FMUs (``scenario1_native.ssp``: the four plant-side FMUs and the
ES adapter). Prints wall time, microseconds per communication step, the real-time
factor (physical scan time / wall time) and each master's ratio to the reference.

    python benchmarks/bench_scenario_one.py              # the first 20 lines
    python benchmarks/bench_scenario_one.py --full       # the whole forward scan
    python benchmarks/bench_scenario_one.py --ssp build/scenario1.ssp
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def run_reference(lines: float | None) -> dict[str, float]:
    """The monolithic simulator with the extremum-seeking core."""
    from es_controller_fmu.extremum_seeking import ExtremumSeekingAdapter, scenario_one_es_params
    from plant_models import scenario_one
    from plant_models.closed_loop import ReferenceSimulator

    sc = scenario_one()
    adapter = ExtremumSeekingAdapter(scenario_one_es_params(eps_hat0=0.02))
    sim = ReferenceSimulator(sc, adapter, eps_max=0.2)
    t_end = None if lines is None else _time_for_lines(lines)
    wall0 = time.perf_counter()
    result = sim.run(t_end=t_end, record_every=10)
    wall = time.perf_counter() - wall0
    return {"steps": result.steps, "t_end": result.t_end, "tau_end": result.tau_end,
            "wall_s": wall}


def _time_for_lines(lines: float) -> float:
    # At eps close to 0.02 (the start), a line takes T_l / eps = 0.5 s of physical time.
    return lines * 0.01 / 0.02


def run_master(ssp: Path, lines: float | None) -> dict[str, float]:
    """``cosim run`` of the SSP, with the CSV writer only (no images) to time the stepping."""
    from cosim_master.observers import TimeSeriesCsvObserver
    from cosim_master.runner import run_scenario

    stop = None if lines is None else _time_for_lines(lines)
    with tempfile.TemporaryDirectory() as out:
        wall0 = time.perf_counter()
        status, _ = run_scenario(ssp, output_dir=Path(out), stop_time=stop, record_every=10,
                                 observers=[TimeSeriesCsvObserver(Path(out) / "ts.csv")],
                                 quiet=True)
        wall = time.perf_counter() - wall0
    if not status.ok:
        raise SystemExit(f"master run failed: {status.reason}")
    return {"steps": status.steps, "t_end": status.t_end, "tau_end": status.tau_end,
            "wall_s": wall}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="the whole forward scan")
    parser.add_argument("--lines", type=float, default=20.0,
                        help="scan lines to run when not --full (default 20)")
    parser.add_argument("--ssp", type=Path, default=None,
                        help="scenario1.ssp to use (default: build one in a temporary folder); "
                        "scenario1_native.ssp beside it is used for the native row")
    args = parser.parse_args()
    lines = None if args.full else args.lines
    warnings.simplefilter("ignore")  # the G_zo repair warning, once per model build

    tmp = None
    ssp = args.ssp
    if ssp is None:
        from fmus.build import build_all

        tmp = tempfile.TemporaryDirectory()
        build_all(Path(tmp.name), log=None)
        ssp = Path(tmp.name) / "scenario1.ssp"

    rows = [("reference (monolithic)", run_reference(lines)),
            ("master (pythonfmu FMUs)", run_master(ssp, lines))]
    native = ssp.with_name("scenario1_native.ssp")
    if native.exists():
        rows.append(("master (native C FMUs)", run_master(native, lines)))
    print(f"Scenario One, {'full forward scan' if lines is None else f'{lines:g} lines'}, "
          "h = 1e-4 s")
    print(f"{'engine':<33}{'steps':>9}{'t (s)':>9}{'wall (s)':>10}{'us/step':>10}{'RTF':>8}"
          f"{'/ ref':>7}")
    ref_step = rows[0][1]["wall_s"] / max(rows[0][1]["steps"], 1)
    for name, r in rows:
        step = r["wall_s"] / max(r["steps"], 1)
        rtf = r["t_end"] / r["wall_s"]
        print(f"{name:<33}{r['steps']:>9.0f}{r['t_end']:>9.2f}{r['wall_s']:>10.2f}"
              f"{1e6 * step:>10.1f}{rtf:>8.2f}{step / ref_step:>7.2f}")
    if not native.exists():
        print(f"(no {native.name}: the native FMUs were not built, no C compiler)")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
