"""The virtual-DAQ process: runs the plant behind the shared-memory exchange.

This module's one job is the loop of the child process the ``sim`` backend spawns. It
waits for the master's command of step ``k``, checks it against the sample clock's
deadline, steps the :class:`~cosim_master.hil.virtual.signal_path.VirtualDaq`, and publishes the
sample of step ``k + 1``; control messages (start, safe state, close) come over a pipe.

Waiting for a command it spins for ``spin`` s, then sleeps in the futex of the exchange
(see :mod:`cosim_master.hil.virtual.shared_memory` for why); when it finds itself preempted while
spinning (an oversubscribed machine, where spinning starves the master) it sleeps at once
for the next 10000 steps. With the compiled kernel and a plant of FMUs the loop runs in C
(:mod:`cosim_master.hil.virtual.compiled_serve`: no Python per step), bit-identical to this one. A
watchdog drives the outputs to the safe state when no command came for ``watchdog`` s, as
hardware does; warm-up round trips (``PING``) are answered while waiting. It ignores SIGINT
and SIGTERM: Ctrl-C reaches the whole process group, and it is the master that decides
what happens then (it commands the safe state, then closes the process). If the master
dies, the process notices within 0.1 s that its parent changed, drives its outputs to the
safe state and exits; only SIGKILL stops it otherwise.
"""

from __future__ import annotations

import os
import signal
import sys
import time
import traceback
from multiprocessing.connection import Connection
from typing import Any

from .shared_memory import (
    CMD,
    DEADLINE,
    MISSES,
    ORIGIN,
    PERIOD,
    PING,
    PONG,
    REQUEST,
    RUN,
    SAMPLE,
    WAITING,
    WATCHDOG,
    Exchange,
)

__all__ = ["main"]

# A futex sleep lasts at most this long (a lost wake-up, a control request, a dead parent).
_FUTEX_TIMEOUT_S = 2e-4
_PARENT_CHECK_S = 0.1
# A gap this long in the spin loop means the scheduler preempted it; stop spinning for
# this many steps.
_PREEMPTED_S = 1e-3
_BACKOFF_STEPS = 10000


def main(conn: Connection, shm_fd: int, n_in: int, n_out: int) -> None:
    """Entry point of the spawned process.

    Messages from the master: ``("start", config)`` builds the plant and publishes the
    first sample; ``("safe",)`` drives the outputs to the safe state; ``("close",)``.
    Replies are ``(kind, payload)``; ``("error", text)`` on failure. ``shm_fd`` is the
    inherited descriptor of the (already unlinked) shared block.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    parent = os.getppid()
    ex = Exchange.attach_fd(shm_fd, n_in, n_out)
    conn.send(("attached", os.getpid()))
    daq = None
    try:
        while True:
            message = conn.recv()
            kind = message[0]
            if kind != "start":
                # The master flags every message; a flag left set would make the step
                # loop read the pipe for a message that was already handled. (Not after
                # "start": a flag set then belongs to the next message.)
                ex.header[REQUEST] = 0
            if kind == "start":
                try:
                    daq = _build(message[1])
                    daq.start(ex.sample)
                except Exception as exc:
                    conn.send(("error", _describe(exc)))
                    continue
                ex.header[SAMPLE] = 1
                conn.send(("started", daq.registers()))
                spin = float(message[1].get("spin", 0.0))
                watchdog = float(message[1].get("watchdog", 0.0))
                serve = (_native_serve(ex, daq, parent, spin, watchdog)
                         if message[1].get("kernel", "compiled") == "compiled" else None)
                if serve is not None:
                    serve.run(conn, _control)
                else:
                    _run(conn, ex, daq, parent, spin, watchdog)
                return
            if kind == "close":
                conn.send(("closed", {}))
                return
            if kind == "safe":
                conn.send(("safe", {}))  # nothing was ever written
                continue
            conn.send(("error", f"unexpected message {kind!r} before start"))
    except (EOFError, OSError):
        return  # the master went away before starting: nothing to make safe
    finally:
        if daq is not None:
            daq.plant.end()
        ex.close()


def _build(config: dict[str, Any]) -> Any:
    from .signal_path import build_virtual_daq

    return build_virtual_daq(config)


def _native_serve(ex: Exchange, daq: Any, parent: int, spin: float, watchdog: float) -> Any:
    """The compiled loop over this process's plant FMUs, or None (then Python steps)."""
    from cosim_master.kernel import compiled_kernel

    from .compiled_serve import NativeServe

    lib = compiled_kernel()
    if lib is None or not NativeServe.supports(daq):
        return None
    return NativeServe(lib, ex, daq, parent=parent, spin=spin, watchdog=watchdog,
                       futex_timeout=_FUTEX_TIMEOUT_S, parent_check=_PARENT_CHECK_S,
                       preempted=_PREEMPTED_S, backoff_steps=_BACKOFF_STEPS)


def _run(conn: Connection, ex: Exchange, daq: Any, parent: int, spin: float,
         watchdog: float = 0.0) -> None:
    """The per-step loop in Python; returns when the master closes."""
    header, word, values, command, sample = ex.header, ex.word, ex.values, ex.command, \
        ex.sample
    futex = ex.futex
    perf = time.perf_counter
    k = 0
    misses = 0
    run = 0
    last_check = perf()
    # Spinning pays only while this process has a core to itself: if the scheduler takes
    # it away mid-spin (a gap in the spin loop), the machine is oversubscribed and the
    # spinning starves the master; then sleep at once for a while.
    spin_now = spin
    calm_until = 0
    safe = False
    pong = int(header[PONG])
    last_command = 0.0
    while True:
        want = k + 1
        if header[CMD] != want and not header[REQUEST]:
            spins = 0
            t_wait = prev = perf()
            while header[CMD] != want and not header[REQUEST]:
                if header[PING] != pong:  # a warm-up round trip: answer, nothing else
                    pong = int(header[PING])
                    header[PONG] = pong
                spins += 1
                if spins & 0xFF:
                    continue
                now = perf()
                if watchdog and last_command and not safe and now - last_command > watchdog:
                    # No command within the watchdog time: outputs safe, as hardware does.
                    daq.safe_state()
                    safe = True
                    header[WATCHDOG] = 1
                if now - prev > _PREEMPTED_S and spin_now:
                    spin_now = 0.0
                    calm_until = k + _BACKOFF_STEPS
                prev = now
                if now - t_wait > spin_now:
                    # Sleep in the futex until the master publishes (it wakes us when it
                    # sees WAITING); the timeout bounds a lost wake-up.
                    expected = int(word[0])
                    header[WAITING] = 1
                    if header[CMD] != want and not header[REQUEST]:
                        futex.wait(expected, _FUTEX_TIMEOUT_S)
                    header[WAITING] = 0
                    prev = perf()
                if now - last_check > _PARENT_CHECK_S:
                    last_check = now
                    if os.getppid() != parent:  # the master died: make safe, leave
                        daq.safe_state()
                        return
        # A command written before a control request is applied first: handled after a
        # "safe", it would put the controller's value back on the retracted output.
        if header[CMD] != want:
            header[REQUEST] = 0
            kind = _control(conn, daq)
            if kind in ("closed", "gone"):
                return
            safe = safe or kind == "safe"
            continue
        if not safe:  # in the safe state the outputs stay there: commands are ignored
            arrived = last_command = perf()
            origin = values[ORIGIN]
            # The command of step k is due by the sample instant k plus the deadline.
            late = bool(origin) and arrived > origin + k * values[PERIOD] + values[DEADLINE]
            try:
                daq.step(command.tolist(), late, sample)
            except Exception as exc:
                # Said over the pipe: the master's error names it (a traceback on
                # stderr and an exit code would not).
                conn.send(("error", f"the plant failed at step {k}: {_describe(exc)}"))
                return
            if late:
                misses += 1
                run += 1
                header[MISSES] = misses
            else:
                run = 0
            header[RUN] = run
        k = want
        header[SAMPLE] = k + 1  # publish after the sample is written
        if k == calm_until:
            spin_now = spin


def _control(conn: Connection, daq: Any) -> str:
    """Handle one control message; what was done: "safe", "closed", "gone" or "error"."""
    try:
        message = conn.recv()
    except (EOFError, OSError):
        daq.safe_state()
        return "gone"
    kind = message[0]
    try:
        if kind == "safe":
            conn.send(("safe", daq.safe_state()))
            return "safe"
        if kind == "close":
            conn.send(("closed", {**daq.report(), "registers": daq.registers()}))
            return "closed"
        conn.send(("error", f"unexpected message {kind!r}"))
    except Exception as exc:
        conn.send(("error", _describe(exc)))
    return "error"


def _describe(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}"
    if not isinstance(exc, ValueError | TypeError):
        text += "\n" + "".join(traceback.format_exception(exc)[-3:])
    return text


if __name__ == "__main__":
    # python -m cosim_master.hil.virtual.process FD SHM_FD N_IN N_OUT (started by SimDaq.open)
    _fd, _shm_fd, _n_in, _n_out = sys.argv[1:5]
    main(Connection(int(_fd)), int(_shm_fd), int(_n_in), int(_n_out))
