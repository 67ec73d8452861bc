"""Benchmark: Scenario One through the co-simulation master and the monolithic reference.

All engines run in this one process, on the same scan (the paper's Scenario One, ES
adapter from eps_hat(0) = 0.02, 10 kHz), so the ratios between them are meaningful on
any machine: the monolithic reference, the master over the five pythonfmu FMUs of
``scenario1.ssp`` and, when the native FMUs were built (a C compiler is there), the
master over the native C FMUs (``scenario1_native.ssp``: the four plant-side FMUs and the
ES adapter). Set-up (building models, loading and initialising FMUs) is timed
apart from stepping for every engine, so microseconds per step and the ratios compare
the stepping loops alone; the real-time factor is physical time / total wall time.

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

    wall0 = time.perf_counter()
    sc = scenario_one()
    adapter = ExtremumSeekingAdapter(scenario_one_es_params(eps_hat0=0.02))
    sim = ReferenceSimulator(sc, adapter, eps_max=0.2)
    t_end = None if lines is None else _time_for_lines(lines)
    wall1 = time.perf_counter()
    result = sim.run(t_end=t_end, record_every=10)
    wall2 = time.perf_counter()
    return {"steps": result.steps, "t_end": result.t_end, "tau_end": result.tau_end,
            "setup_s": wall1 - wall0, "step_s": wall2 - wall1}


def _time_for_lines(lines: float) -> float:
    # At eps close to 0.02 (the start), a line takes T_l / eps = 0.5 s of physical time;
    # the lines actually scanned (tau_end / T_l) are printed.
    return lines * 0.01 / 0.02


def run_master(ssp: Path, lines: float | None) -> dict[str, float]:
    """``cosim run`` of the SSP, with the CSV writer only (no images) to time the stepping."""
    from cosim_master.execution import RunOptions, build_execution
    from cosim_master.observers import TimeSeriesCsvObserver
    from cosim_master.ssp_loader import load

    stop = None if lines is None else _time_for_lines(lines)
    with tempfile.TemporaryDirectory() as out:
        wall0 = time.perf_counter()
        execution = build_execution(load(ssp), RunOptions(stop_time=stop, record_every=10),
                                    Path(out))
        execution.setup()
        execution.initialize()
        wall1 = time.perf_counter()
        status = execution.run([TimeSeriesCsvObserver(Path(out) / "ts.csv")])
        wall2 = time.perf_counter()
    if not status.ok:
        raise SystemExit(f"master run failed: {status.reason}")
    return {"steps": status.steps, "t_end": status.t_end, "tau_end": status.tau_end,
            "setup_s": wall1 - wall0, "step_s": wall2 - wall1}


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
    from plant_models import UnstableModelWarning

    # The G_zo repair warning, once per model build; every other warning stays visible.
    warnings.simplefilter("ignore", UnstableModelWarning)

    with tempfile.TemporaryDirectory() as tmp:
        ssp = args.ssp
        if ssp is None:
            from fmus.build import build_all

            build_all(Path(tmp), log=None)
            ssp = Path(tmp) / "scenario1.ssp"
        rows = [("reference (monolithic)", run_reference(lines)),
                ("master (pythonfmu FMUs)", run_master(ssp, lines))]
        native = ssp.with_name("scenario1_native.ssp")
        if native.exists():
            rows.append(("master (native C FMUs)", run_master(native, lines)))
    print(f"Scenario One, {'full forward scan' if lines is None else f'{lines:g} lines'} "
          "requested, h = 1e-4 s; us/step and / ref time the stepping loop alone")
    print(f"{'engine':<33}{'steps':>9}{'lines':>7}{'t (s)':>8}{'setup (s)':>10}"
          f"{'loop (s)':>9}{'us/step':>9}{'RTF':>7}{'/ ref':>7}")
    ref_step = rows[0][1]["step_s"] / max(rows[0][1]["steps"], 1)
    for name, r in rows:
        step = r["step_s"] / max(r["steps"], 1)
        rtf = r["t_end"] / (r["setup_s"] + r["step_s"])
        print(f"{name:<33}{r['steps']:>9.0f}{r['tau_end'] / 0.01:>7.1f}{r['t_end']:>8.2f}"
              f"{r['setup_s']:>10.2f}{r['step_s']:>9.2f}{1e6 * step:>9.1f}{rtf:>7.2f}"
              f"{step / ref_step:>7.2f}")
    if not native.exists():
        print(f"(no {native.name}: the native FMUs were not built, no C compiler)")


if __name__ == "__main__":
    main()
