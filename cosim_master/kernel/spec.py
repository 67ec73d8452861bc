"""What a stepping loop runs, and where it stands: shared by the Python and the compiled loop.

This module's one job is the data both loops take, so that the two cannot differ in what
they are told: the component table and the exchange order (indices into it), the bus, the
stop conditions, the step sizing, the recording, and the pacer; and the state they leave
behind (``k``, ``t``, the progress variable, the rows of the current block).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosim_master.component import Component

__all__ = ["LoopSpec", "LoopState", "Outcome"]


@dataclass(frozen=True)
class LoopSpec:
    """One run of the loop, resolved to indices and slots.

    Parameters
    ----------
    components : tuple of Component
        The table; the plan's entries are indices into it.
    read, through, write, step : tuple of int
        State-only outputs read first; feedthrough components written then read, in order;
        inputs written after every output is read; ``do_step`` in table order.
    bus : numpy.ndarray
        The float64 bus every component is bound to.
    conditions : tuple of (int, float, bool)
        Stop when ``bus[slot] >= threshold`` (``> threshold`` if the flag is set); the first
        that holds is the reason.
    progress_slot : int or None
        The variable reported with errors (``tau``).
    t0 : float
    h_fixed : float or None
        The fixed step; None for variable sizing.
    n_stop : int or None
        Fixed step: end at step ``n_stop``.
    t_stop : float
        Variable step: end at ``t_stop`` (the last step cut to land on it); ``inf``: never.
    size_slot, size_numerator : int or None, float
        Variable step: ``h = size_numerator / bus[size_slot]``.
    record_every : int
    rec_slots : numpy.ndarray
        Recorded slots; a row is ``[t, bus[rec_slots]...]``.
    block : numpy.ndarray
        ``(block_rows, 1 + len(rec_slots))`` buffer handed to ``on_block`` when full.
    pacer : callable or None
        ``pacer(k)`` returns when step ``k`` may start (real time); None: as fast as possible.
    """

    components: tuple[Component, ...]
    read: tuple[int, ...]
    through: tuple[int, ...]
    write: tuple[int, ...]
    step: tuple[int, ...]
    bus: np.ndarray
    conditions: tuple[tuple[int, float, bool], ...]
    progress_slot: int | None
    t0: float
    h_fixed: float | None
    n_stop: int | None
    t_stop: float
    size_slot: int | None
    size_numerator: float
    record_every: int
    rec_slots: np.ndarray
    block: np.ndarray
    pacer: Callable[[int], None] | None = None


@dataclass
class LoopState:
    """Where the loop stands between calls (also after a failure)."""

    k: int = 0
    t: float = 0.0
    progress: float = math.nan
    row: int = 0  # rows of the current block not yet handed on
    resume: bool = False  # continue with the step-size and do_step part of step k


@dataclass(frozen=True)
class Outcome:
    """How a call of the loop ended.

    ``kind`` is ``"done"`` (``reason``: the index of the stop condition that held, or -1 for
    the stop time), ``"until"`` (the step asked for was reached), ``"stop"`` (a stop
    request), ``"non-finite"`` (``slot``: the first bus slot that is not finite) or
    ``"bad-step"`` (the variable sizing the step is ``value``, not > 0). Failures of
    components are raised, not returned.
    """

    kind: str
    reason: int = 0
    slot: int = -1
    value: float = math.nan
    extra: Any = None
