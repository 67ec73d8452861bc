"""The ``cosim`` command line: one sub-command per module, nothing runs at import.

``cosim run`` composes library parts (as cosim-cli's ``run.cpp`` does): load the
SSP, apply overrides, build the execution, attach the standard observers, run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from .errors import ComponentError, ScenarioError
from .live.command import add_live_argument, live_view

__all__ = ["main"]

Command = Callable[[argparse.Namespace], int]


def _add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a scenario (.ssp) and write results",
                       description="Run an SSP scenario with the co-simulation master and "
                       "write timeseries.csv, summary.json, AFM images and plots.")
    p.add_argument("ssp", type=Path, help="the .ssp file or an unpacked SSP folder")
    p.add_argument("-p", "--parameter", action="append", default=[], metavar="COMP.VAR=VALUE",
                   help="override a parameter (repeatable); VAR=VALUE sets it in every "
                   "component that has it")
    p.add_argument("--output-dir", type=Path, default=None,
                   help="results folder (default results/<scenario>/)")
    p.add_argument("--step-size", type=float, default=None,
                   help="communication step in s (default: the file's)")
    p.add_argument("--stop-time", type=float, default=None,
                   help="stop at this time in s even if the scan is not done")
    p.add_argument("--scans", type=int, default=1,
                   help="consecutive scans, forward and back (default 1; 0: until --stop-time)")
    p.add_argument("--tau-step", type=float, default=None, metavar="DTAU",
                   help="tau-uniform stepping: size each step so tau advances by DTAU s")
    p.add_argument("--record-every", type=int, default=1, metavar="K",
                   help="record every K-th step (default 1)")
    p.add_argument("--record", action="append", default=[], metavar="COMP.VAR",
                   help="record another output (repeatable)")
    p.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default="gauss-seidel",
                   help="exchange order at each communication point (default gauss-seidel)")
    p.add_argument("--no-images", action="store_true", help="skip AFM images and plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_live_argument(p)
    p.set_defaults(func=_cmd_run)


def _cmd_run(args: argparse.Namespace) -> int:
    from .runner import run_scenario

    with live_view(args.live) as live:
        status, out_dir = run_scenario(
            args.ssp, overrides=args.parameter, output_dir=args.output_dir,
            step_size=args.step_size, stop_time=args.stop_time, scans=args.scans,
            tau_step=args.tau_step, record_every=args.record_every, record=args.record,
            mode=args.algorithm, images=not args.no_images, quiet=args.quiet,
            attach=live.attach if live is not None else None)
        if live is not None:
            live.close(out_dir)
    line = (f"{'done' if status.ok else 'FAILED'}: {status.reason}; {status.steps} steps, "
            f"t = {status.t_end:.4g} s, wall {status.wall_time_s:.1f} s; results in {out_dir}")
    if not status.ok:
        print(line, file=sys.stderr)  # a failure is reported even with --quiet
    elif not args.quiet:
        print(line)
    return 0 if status.ok else 1


def _add_info(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="describe a scenario: components, connections, parameters",
                       description="List the components, connections and parameters (with "
                       "values and units) of an SSP scenario, and the step plan.")
    p.add_argument("ssp", type=Path)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_cmd_info)


def _cmd_info(args: argparse.Namespace) -> int:
    from .info import describe_scenario

    text, data = describe_scenario(args.ssp)
    print(json.dumps(data, indent=2) if args.json else text)
    return 0


def _add_build(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("build", help="build every FMU and SSP scenario",
                       description="Build all FMUs and SSP scenarios into a folder, validating "
                       "each FMU with fmpy (same as python -m fmus.build).")
    p.add_argument("--output-dir", type=Path, default=Path("build"))
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_build)


def _cmd_build(args: argparse.Namespace) -> int:
    from fmus.build import build_all
    from fmus.fmu_builder import FmuBuildError

    try:
        built = build_all(args.output_dir, log=None if args.quiet else print)
    except (FmuBuildError, ValueError, TypeError, OSError) as exc:
        # A failed compile or validation, a scenario the models refuse, an unwritable folder.
        print(f"cosim build: error: {exc}", file=sys.stderr)
        return 1
    if not args.quiet:
        print(f"built {len(built)} files into {args.output_dir}")
    return 0


def _add_hil(sub: argparse._SubParsersAction) -> None:
    # cosim_master.hil.command imports only argparse; the HIL master loads when it runs.
    from .hil.command import add_hil_arguments, hil_command

    p = sub.add_parser("hil", help="run a scenario with the plant replaced by a DAQ, in "
                       "real time", description="Hardware in the loop: the plant FMU is "
                       "replaced by a DAQ (a virtual one, --daq sim, or an NI device, --daq "
                       "nidaqmx) and the steps are paced to the wall clock. Writes what "
                       "cosim run writes, plus timing statistics in summary.json.")
    add_hil_arguments(p)
    p.set_defaults(func=hil_command)


def _add_reproduce(sub: argparse._SubParsersAction) -> None:
    from .reproduce.command import add_reproduce_command

    add_reproduce_command(sub)


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    from .sweep.command import add_sweep_command

    add_sweep_command(sub)


_SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    _add_run, _add_info, _add_build, _add_reproduce, _add_sweep, _add_hil)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    parser = argparse.ArgumentParser(
        prog="cosim", description="Adaptive AFM scan co-simulation: build FMUs and SSP "
        "scenarios, run them, reproduce the paper.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _SUBCOMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cosim`` console script."""
    # Tiny matrices everywhere: threaded BLAS only adds contention on small machines.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    args = build_parser().parse_args(argv)
    func: Command = args.func
    try:
        return func(args)
    except (ScenarioError, ComponentError) as exc:
        print(f"cosim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a missing file, an output folder under a file, no permission
        what = f"{exc.filename}: {exc.strerror}" if exc.filename is not None else str(exc)
        print(f"cosim {args.command}: error: {what}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
