"""``results.md`` and ``results.json``: each figure's claims, our numbers, and the verdicts.

This module's one job is the report: a :class:`Claim` pairs one sentence of the paper
with the number we measured and the criterion we judged it by; a :class:`FigureResult`
collects a figure's claims, files and raw numbers; :func:`write_results` writes the
Markdown table (for people) and the JSON (for tests and scripts).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim_master.jsonable import jsonable

__all__ = ["Claim", "FigureResult", "verdict", "write_results"]


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and what we measured for it.

    Attributes
    ----------
    figure : str
        ``sim1_1``, ...
    claim : str
        The paper's claim, in one line.
    measured : str
        Our number(s), in one line.
    holds : bool or None
        The verdict under ``criterion``; None when it could not be measured.
    criterion : str
        The test we applied (our threshold, stated so it can be argued with).
    """

    figure: str
    claim: str
    measured: str
    holds: bool | None
    criterion: str = ""


@dataclass
class FigureResult:
    """What one figure produced.

    Attributes
    ----------
    figure : str
    title : str
    files : list of Path
        The PNG files written.
    claims : list of Claim
    numbers : dict
        The raw measured values (JSON-able), by name.
    notes : list of str
        Anything a reader should know (a failed run, a choice we made).
    tables : list of (list of str, list of list of str)
        Tables for the report: a header and rows of cells.
    """

    figure: str
    title: str
    files: list[Path] = field(default_factory=list)
    claims: list[Claim] = field(default_factory=list)
    numbers: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    tables: list[tuple[list[str], list[list[str]]]] = field(default_factory=list)

    def claim(self, claim: str, measured: str, holds: bool | None, criterion: str) -> None:
        """Add a claim of this figure."""
        self.claims.append(Claim(self.figure, claim, measured, holds, criterion))


def verdict(holds: bool | None) -> str:
    """``yes``, ``no`` or ``not measured``."""
    return "not measured" if holds is None else ("yes" if holds else "no")


def write_results(results: Sequence[FigureResult], folder: str | Path, *,
                  header: Mapping[str, Any]) -> tuple[Path, Path]:
    """Write ``results.md`` and ``results.json`` into ``folder``.

    Parameters
    ----------
    results : sequence of FigureResult
    folder : str or Path
    header : mapping
        Run facts for the top of the report (mode, wall time, runs, ...).

    Returns
    -------
    (Path, Path)
        The Markdown and the JSON file.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lines = ["# Reproduction of Wang et al., Section IV (simulation results)", ""]
    lines += [f"- {key}: {value}" for key, value in header.items()]
    lines += ["", "| figure | the paper's claim | our number | holds? |",
              "|---|---|---|---|"]
    for result in results:
        for c in result.claims:
            lines.append(f"| {c.figure} | {_cell(c.claim)} | {_cell(c.measured)} | "
                         f"{verdict(c.holds)} |")
    lines += ["", "## Criteria and notes", ""]
    for result in results:
        lines.append(f"### {result.figure}: {result.title}")
        lines.append("")
        for f in result.files:
            lines.append(f"![{result.figure}]({Path(f).name})")
        lines.append("")
        for c in result.claims:
            lines.append(f"- *{c.claim}* — {verdict(c.holds)}: {c.criterion}")
        lines += [f"- {note}" for note in result.notes]
        lines.append("")
        for columns, rows in result.tables:
            lines.append("| " + " | ".join(_cell(c) for c in columns) + " |")
            lines.append("|" + "---|" * len(columns))
            lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
            lines.append("")
    md = folder / "results.md"
    _replace(md, "\n".join(lines))
    data = {
        "header": jsonable(dict(header)),
        "figures": {r.figure: {"title": r.title, "files": [Path(f).name for f in r.files],
                               "claims": [jsonable(vars(c)) for c in r.claims],
                               "numbers": jsonable(r.numbers), "notes": r.notes,
                               "tables": [{"header": h, "rows": rows} for h, rows in r.tables]}
                    for r in results},
    }
    js = folder / "results.json"
    _replace(js, json.dumps(data, indent=2, allow_nan=False) + "\n")
    return md, js


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _replace(path: Path, text: str) -> None:
    partial = path.with_name(path.name + ".partial")
    partial.write_text(text, encoding="utf-8")
    os.replace(partial, path)
