"""Reproduce Section IV of Wang et al.: the scans, the figures and the verdicts on the claims.

:func:`reproduce` builds the scenarios, runs the plan of :mod:`.plan` (full, or
``--quick``) on the sweep machinery of :mod:`cosim_master.sweep`, draws the figures
(:mod:`.sim1`: sim1_1, sim1_2, sim1_4; :mod:`.sim3`: sim3_1, sim3_2;
:mod:`.sim2`: sim2_1, sim2_2, sim2_4; :mod:`.basin`: robust_basin, the two
adaptation laws of the ES adapter) and writes ``results.md``
(:mod:`.results`). The paper's own formulas are in :mod:`.theory`, the measurements in
:mod:`.metrics`. ``cosim reproduce`` is :mod:`.command`.

Names are imported on first use, so that registering the command (``cosim --help``)
does not import matplotlib.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "FIGURES",
    "Claim",
    "FigureResult",
    "ReproduceConfig",
    "ReproduceResult",
    "add_reproduce_command",
    "make_plan",
    "reproduce",
    "reproduce_command",
]

_HOME = {
    "FIGURES": "plan", "ReproduceConfig": "plan", "make_plan": "plan",
    "Claim": "results", "FigureResult": "results",
    "ReproduceResult": "orchestrate", "reproduce": "orchestrate",
    "add_reproduce_command": "command", "reproduce_command": "command",
}


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f".{_HOME[name]}", __name__), name)


def __dir__() -> list[str]:
    return sorted(__all__)
