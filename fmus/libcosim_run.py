"""Run one of our SSP scenarios in libcosim, a third-party co-simulation engine.

This module's one job is the third-party check: load a ``.ssp`` with libcosim's own
SSP loader (``libcosimpy``: ``CosimExecution.from_ssp_file``), apply ``-p`` start
values through libcosim, step its fixed-step algorithm and record variables with a
last-value observer after every step (CSV: ``time`` then ``component.variable``).

    python -m fmus.libcosim_run build/scenario1.ssp --stop-time 0.5 --output out.csv
    python -m fmus.libcosim_run build/scenario1.ssp --tau-stop 0.05 -p adapter.eps_hat0=0.03

libcosim's fixed-step algorithm is Jacobi-like: every component steps with the inputs
it got after the previous step. Our components' outputs depend on their state only,
except the scan generator's ``r(tau)``, so libcosim feeds the XY controller
``r(tau_{k-1})`` where our master (Gauss-Seidel) feeds ``r(tau_k)``: one step of delay
on the reference (see ``tests/fmus/test_libcosim_run.py`` for its size). The rows start
at ``t = h``: libcosimpy offers no hook between initialisation and the first step.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

__all__ = ["LibcosimResult", "main", "read_signals", "run_libcosim"]

_SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
_SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
_OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
_AFM_NS = "urn:afm-es-cosim:ssp:1"
_AFM_TYPE = "org.afm-es-cosim.signals"
_NS_PER_S = 1_000_000_000
# libcosimpy's CosimVariableType (REAL, INTEGER, STRING, BOOLEAN) and its OUTPUT causality,
# as the integers slave_variables() reports.
_REAL, _INTEGER, _STRING, _BOOLEAN = 0, 1, 2, 3
_OUTPUT = 2


@dataclass(frozen=True)
class LibcosimResult:
    """Recorded rows: ``data[:, 0]`` is time, then one column per name in ``names[1:]``."""

    names: tuple[str, ...]
    data: np.ndarray
    steps: int
    step_size: float
    wall_time_s: float

    def column(self, name: str) -> np.ndarray:
        """One column by name (``"time"`` or ``"component.variable"``)."""
        return self.data[:, self.names.index(name)]

    @property
    def us_per_step(self) -> float:
        """Wall time per libcosim step, in microseconds."""
        return 1e6 * self.wall_time_s / max(self.steps, 1)


def _ssd_root(ssp: Path) -> ET.Element:
    with zipfile.ZipFile(ssp) as zf:
        return ET.fromstring(zf.read("SystemStructure.ssd"))


def read_signals(ssp: Path) -> dict[str, str]:
    """The ``role -> component.variable`` map of our signals annotation (may be empty)."""
    out: dict[str, str] = {}
    for ann in _ssd_root(ssp).iter(f"{{{_SSC_NS}}}Annotation"):
        if ann.get("type") != _AFM_TYPE:
            continue
        for sig in ann.iter(f"{{{_AFM_NS}}}Signal"):
            out[str(sig.get("role"))] = f"{sig.get('component')}.{sig.get('variable')}"
    return out


def _step_size(ssp: Path) -> float:
    algo = _ssd_root(ssp).find(f".//{{{_OSP_NS}}}FixedStepAlgorithm")
    if algo is None or algo.get("baseStepSize") is None:
        raise ValueError(f"{ssp}: no osp:FixedStepAlgorithm baseStepSize in the SSD")
    return float(algo.get("baseStepSize"))


class _Variables:
    """Slave indices and (reference, type, causality) of every variable, by name."""

    def __init__(self, execution: object) -> None:
        self.slaves: dict[str, int] = {}
        self.info: dict[str, tuple[int, int, int, int]] = {}
        for slave in execution.slave_infos():
            name = slave.name.decode()
            self.slaves[name] = slave.index
            for v in execution.slave_variables(slave.index):
                self.info[f"{name}.{v.name.decode()}"] = (slave.index, v.reference, v.type,
                                                         v.causality)

    def __getitem__(self, text: str) -> tuple[int, int, int, int]:
        try:
            return self.info[text]
        except KeyError:
            raise KeyError(f"libcosim knows no variable {text!r}") from None


def _set_start_value(execution: object, variables: _Variables, text: str, value: str) -> None:
    index, ref, type_, _ = variables[text]
    try:
        number = float(value) if type_ == _REAL else int(value) if type_ == _INTEGER else 0
    except ValueError:
        kind = "a real number" if type_ == _REAL else "an integer"
        raise ValueError(f"-p {text}={value!r}: {text} expects {kind}") from None
    if type_ == _REAL:
        ok = execution.real_initial_value(index, ref, number)
    elif type_ == _INTEGER:
        ok = execution.integer_initial_value(index, ref, number)
    elif type_ == _BOOLEAN:
        ok = execution.boolean_initial_value(index, ref, value.strip().lower() in ("1", "true"))
    else:
        ok = execution.string_initial_value(index, ref, value)
    if not ok:
        raise RuntimeError(f"libcosim refused the start value {text}={value!r}")


def run_libcosim(ssp: Path, *, stop_time: float | None = None, tau_stop: float | None = None,
                 variables: Sequence[str] | None = None,
                 parameters: Mapping[str, str] | None = None,
                 record_every: int = 1) -> LibcosimResult:
    """Run ``ssp`` in libcosim and record ``variables`` after every ``record_every`` steps.

    Parameters
    ----------
    ssp : Path
        An SSP archive written by :mod:`fmus.ssp_writer` (or any SSP libcosim reads).
    stop_time : float, optional
        Physical time to stop at (s); default the SSD's stop time.
    tau_stop : float, optional
        Stop as soon as the ``tau`` signal reaches this value (needs our annotation).
    variables : sequence of str, optional
        ``component.variable`` names to record; default the annotated signals that are
        outputs.
    parameters : mapping of str to str, optional
        ``component.variable -> value`` start values applied through libcosim.
    record_every : int
        Record one row per this many steps.

    Returns
    -------
    LibcosimResult
    """
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    ssp = Path(ssp).resolve()
    if not ssp.is_file():
        raise FileNotFoundError(f"{ssp}: no such SSP file")
    if record_every < 1:
        raise ValueError(f"record_every must be >= 1, not {record_every}")
    h = _step_size(ssp)
    if stop_time is not None and not (math.isfinite(stop_time) and stop_time > 0):
        raise ValueError(f"--stop-time must be a positive time in s, not {stop_time!r}")
    if stop_time is None:
        default = _ssd_root(ssp).find(f"{{{_SSD_NS}}}DefaultExperiment")
        stop_time = float(default.get("stopTime", "nan")) if default is not None else math.nan
    if not math.isfinite(stop_time) or stop_time <= 0:
        raise ValueError(f"{ssp.name}: give a positive --stop-time (the SSD has none)")
    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(ssp))
    known = _Variables(execution)
    signals = read_signals(ssp)
    if variables is None:
        variables = [v for v in dict.fromkeys(signals.values())
                     if v in known.info and known.info[v][3] == _OUTPUT
                     and known.info[v][2] != _STRING]
    for text, value in (parameters or {}).items():
        _set_start_value(execution, known, text, value)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    # One observer call per slave and type per row.
    groups: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for column, text in enumerate(variables, start=1):
        index, ref, type_, _ = known[text]
        if type_ == _STRING:
            raise ValueError(f"{text}: String variables cannot be recorded in the CSV")
        groups.setdefault((index, type_), []).append((column, ref))
    readers = []
    for (index, type_), items in groups.items():
        read = {_REAL: observer.last_real_values, _INTEGER: observer.last_integer_values,
                _BOOLEAN: observer.last_boolean_values}[type_]
        readers.append((read, index, [r for _, r in items], [c for c, _ in items]))
    tau_index = tau_vr = 0
    if tau_stop is not None:
        if "tau" not in signals:
            raise ValueError(f"{ssp.name}: --tau-stop needs the tau signal annotation")
        tau_index, tau_vr = known[signals["tau"]][:2]
    n_steps = round(stop_time / h)
    rows = np.empty((n_steps // record_every + 1, 1 + len(variables)))
    row = 0
    k = 0
    wall0 = time.perf_counter()
    while k < n_steps:
        if not execution.step(1):
            raise RuntimeError(f"libcosim failed at step {k} (t = {k * h:g} s); see its log")
        k += 1
        if k % record_every == 0:
            rows[row, 0] = k * h
            for read, index, refs, columns in readers:
                rows[row, columns] = read(index, refs)
            row += 1
        if tau_stop is not None and \
                observer.last_real_values(tau_index, [tau_vr])[0] >= tau_stop:
            break
    wall = time.perf_counter() - wall0
    return LibcosimResult(names=("time", *variables), data=rows[:row].copy(), steps=k,
                          step_size=h, wall_time_s=wall)


def _parse_parameters(items: Sequence[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or "." not in name:
            raise SystemExit(f"-p {item!r}: expected component.variable=value")
        out[name.strip()] = value.strip()
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m fmus.libcosim_run SSP [options]``."""
    parser = argparse.ArgumentParser(prog="python -m fmus.libcosim_run", description=(
        "Run an SSP scenario in libcosim (libcosimpy) and write the recorded variables "
        "to CSV."))
    parser.add_argument("ssp", type=Path)
    parser.add_argument("--stop-time", type=float, default=None,
                        help="physical time to stop at, s (default: the SSD's stop time)")
    parser.add_argument("--tau-stop", type=float, default=None,
                        help="stop when tau reaches this value (s)")
    parser.add_argument("--output", type=Path, default=Path("libcosim.csv"))
    parser.add_argument("--variable", action="append", default=None, metavar="COMP.VAR",
                        help="record this variable (repeatable; default: the SSD's signals)")
    parser.add_argument("-p", "--parameter", action="append", default=[],
                        metavar="COMP.VAR=VALUE", help="start value set through libcosim")
    parser.add_argument("--record-every", type=int, default=1, metavar="K")
    args = parser.parse_args(argv)
    try:
        result = run_libcosim(args.ssp, stop_time=args.stop_time, tau_stop=args.tau_stop,
                              variables=args.variable,
                              parameters=_parse_parameters(args.parameter),
                              record_every=args.record_every)
    except (OSError, ValueError, KeyError, RuntimeError, zipfile.BadZipFile) as exc:
        # KeyError's str() is its repr: show the message itself.
        text = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"libcosim_run: {args.ssp}: {text}", file=sys.stderr)
        return 2
    with args.output.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(result.names)
        writer.writerows(result.data.tolist())
    print(f"{result.steps} libcosim steps ({result.steps * result.step_size:g} s) in "
          f"{result.wall_time_s:.1f} s: {result.us_per_step:.0f} us per step; "
          f"{len(result.data)} rows -> {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
