"""A user performance function with a bug: it returns NaN from its 10 001st call on.

It records every call's ``(L_e, L_s)`` in :data:`calls`, so a test can say which call
failed and with what; :func:`reset` starts the count again (pythonfmu FMUs share the
test's ``sys.modules``, so the adapter calls this very module).
"""

from __future__ import annotations

from collections.abc import Mapping

NAN_FROM_CALL = 10_001
calls: list[tuple[float, float]] = []


def reset() -> None:
    """Forget the calls: the next one is the first again."""
    calls.clear()


def nan_after_10000_calls(L_e: float, L_s: float, e_z_star: float,
                          params: Mapping[str, float]) -> float:
    """The paper's set-point metric until the 10 000th call, then NaN."""
    calls.append((L_e, L_s))
    return float("nan") if len(calls) >= NAN_FROM_CALL else -(L_e - e_z_star) ** 2
