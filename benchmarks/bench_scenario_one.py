"""Benchmark: Scenario One through every engine we have, in one process.

All engines step the same scan (the paper's Scenario One, ES adapter from
eps_hat(0) = 0.02, 10 kHz), so the ratios between them are meaningful on any machine:

- the monolithic reference simulator (``plant_models``, pure Python + numpy);
- our master with the Python loop and with the compiled kernel, over the native C FMUs
  (``scenario1_native.ssp``) and over the pythonfmu FMUs (``scenario1.ssp``);
- libcosim (``libcosimpy``) on ``scenario1_native.ssp``, its own loop
  (``simulate_until``), over a stretch of ``--libcosim-seconds`` of physical time
  (it is too slow for the whole scan): compare it per step.

Set-up (building models, loading and initialising FMUs) is timed apart from stepping, so
microseconds per step and the ratios compare the stepping loops alone; the master's runs
record every step into a ``timeseries.npy`` writer, as ``cosim run`` does by default.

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


def run_master(ssp: Path, lines: float | None, kernel: str) -> dict[str, float]:
    """``cosim run`` of the SSP with the time-series writer only (no images)."""
    from cosim_master.observers import TimeSeriesNpyObserver
    from cosim_master.options import RunOptions
    from cosim_master.scan_run import build_run
    from cosim_master.ssp_loader import load

    stop = None if lines is None else _time_for_lines(lines)
    with tempfile.TemporaryDirectory() as out:
        wall0 = time.perf_counter()
        run = build_run(load(ssp), RunOptions(stop_time=stop, kernel=kernel), Path(out))
        run.setup()
        run.initialize()
        wall1 = time.perf_counter()
        status = run.run([TimeSeriesNpyObserver(Path(out) / "ts.npy")])
        wall2 = time.perf_counter()
    if not status.ok:
        raise SystemExit(f"master run failed: {status.reason}")
    if run.execution.kernel != kernel:
        raise SystemExit(f"asked for the {kernel} kernel, ran {run.execution.kernel}")
    return {"steps": status.steps, "t_end": status.t_end, "tau_end": status.tau_end,
            "setup_s": wall1 - wall0, "step_s": wall2 - wall1}


def run_libcosim(ssp: Path, seconds: float) -> dict[str, float] | None:
    """libcosim's own loop over ``seconds`` of physical time (None if not installed)."""
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    except ImportError:
        return None
    log_output_level(CosimLogLevel.WARNING)
    wall0 = time.perf_counter()
    execution = CosimExecution.from_ssp_file(str(ssp))
    execution.step(1)  # initialisation happens with the first step
    wall1 = time.perf_counter()
    if not execution.simulate_until(round(seconds * 1e9)):
        raise SystemExit("libcosim failed; see its log")
    wall2 = time.perf_counter()
    steps = round(seconds / 1e-4) - 1
    return {"steps": steps, "t_end": seconds, "tau_end": float("nan"),
            "setup_s": wall1 - wall0, "step_s": wall2 - wall1}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="the whole forward scan")
    parser.add_argument("--lines", type=float, default=20.0,
                        help="scan lines to run when not --full (default 20)")
    parser.add_argument("--ssp", type=Path, default=None,
                        help="scenario1.ssp to use (default: build one in a temporary folder); "
                        "scenario1_native.ssp beside it is used for the native rows")
    parser.add_argument("--libcosim-seconds", type=float, default=1.0,
                        help="physical time libcosim runs (default 1 s)")
    parser.add_argument("--no-python-loop", action="store_true",
                        help="skip the Python-loop rows (the slowest)")
    args = parser.parse_args()
    lines = None if args.full else args.lines
    from cosim_master.kernel import compiled_kernel
    from plant_models import UnstableModelWarning

    # The G_zo repair warning, once per model build; every other warning stays visible.
    warnings.simplefilter("ignore", UnstableModelWarning)
    compiled = compiled_kernel() is not None
    with tempfile.TemporaryDirectory() as tmp:
        ssp = args.ssp
        if ssp is None:
            from fmus.build import build_all

            build_all(Path(tmp), log=None)
            ssp = Path(tmp) / "scenario1.ssp"
        native = ssp.with_name("scenario1_native.ssp")
        has_native = native.exists()  # asked here: a temporary build is gone after the block
        rows = [("reference (monolithic Python)", run_reference(lines))]
        if has_native:
            if not args.no_python_loop:
                rows.append(("master, Python loop, native FMUs", run_master(native, lines,
                                                                            "python")))
            if compiled:
                rows.append(("master, compiled, native FMUs", run_master(native, lines,
                                                                         "compiled")))
        if not args.no_python_loop:
            rows.append(("master, Python loop, pythonfmu", run_master(ssp, lines, "python")))
        if compiled:
            rows.append(("master, compiled, pythonfmu", run_master(ssp, lines, "compiled")))
        cosim = run_libcosim(native, args.libcosim_seconds) if has_native else None
        if cosim is not None:
            rows.append((f"libcosim, native FMUs ({args.libcosim_seconds:g} s)", cosim))
    print(f"Scenario One, {'full forward scan' if lines is None else f'{lines:g} lines'} "
          "requested, h = 1e-4 s; us/step and / ref time the stepping loop alone")
    print(f"{'engine':<38}{'steps':>9}{'lines':>7}{'t (s)':>8}{'setup (s)':>10}"
          f"{'loop (s)':>9}{'us/step':>9}{'RTF':>7}{'/ ref':>8}")
    per_step = {name: r["step_s"] / max(r["steps"], 1) for name, r in rows}
    ref_step = per_step[rows[0][0]]
    for name, r in rows:
        step = per_step[name]
        rtf = r["t_end"] / (r["setup_s"] + r["step_s"])
        print(f"{name:<38}{r['steps']:>9.0f}{r['tau_end'] / 0.01:>7.1f}{r['t_end']:>8.2f}"
              f"{r['setup_s']:>10.2f}{r['step_s']:>9.2f}{1e6 * step:>9.2f}{rtf:>7.1f}"
              f"{step / ref_step:>8.3f}")
    names = [n for n, _ in rows]

    def ratio(a: str, b: str) -> str:
        ka = next((n for n in names if n.startswith(a)), None)
        kb = next((n for n in names if n.startswith(b)), None)
        if ka is None or kb is None:
            return "n/a"
        return f"{per_step[ka] / per_step[kb]:.1f}x"

    print("speed-ups per step: compiled/native vs reference "
          f"{ratio('reference', 'master, compiled, native')}, vs libcosim "
          f"{ratio('libcosim', 'master, compiled, native')}, vs Python loop "
          f"{ratio('master, Python loop, native', 'master, compiled, native')}; "
          "pythonfmu: compiled vs Python loop "
          f"{ratio('master, Python loop, pythonfmu', 'master, compiled, pythonfmu')}")
    if not has_native:
        print(f"(no {native.name}: the native FMUs were not built, no C compiler)")
    if not compiled:
        print("(no compiled kernel: no C compiler)")


if __name__ == "__main__":
    main()
