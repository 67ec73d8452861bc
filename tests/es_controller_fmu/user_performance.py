"""User performance functions for the tests of ``performance = "module:function"``."""

from __future__ import annotations

import math
from collections.abc import Mapping

NOT_CALLABLE = 3.0


def setpoint_with_bonus(L_e: float, L_s: float, e_z_star: float,
                        params: Mapping[str, float]) -> float:
    """``-(L_e - e_z*)^2 + bonus L_s`` (``bonus`` defaults to 0)."""
    return -(L_e - e_z_star) ** 2 + params.get("bonus", 0.0) * L_s


def wrong_signature(L_e: float) -> float:
    return -L_e


def returns_nan(L_e: float, L_s: float, e_z_star: float, params: Mapping[str, float]) -> float:
    return math.nan


def returns_text(L_e: float, L_s: float, e_z_star: float, params: Mapping[str, float]) -> str:
    return "high"


def raises(L_e: float, L_s: float, e_z_star: float, params: Mapping[str, float]) -> float:
    raise RuntimeError("boom")


def speed_only(L_e: float, L_s: float, e_z_star: float, params: Mapping[str, float]) -> float:
    """``L_s``: reward speed, ignore the error (no curvature: a Newton model without optimum)."""
    return L_s
