"""Internal models: the frequencies a scan reference contains, as the XY controllers need them.

This module's one job is the description of one internal model ``C(s)``: its kind, its
frequency at ``eps = 1`` and the placement of its zeros. Scan patterns
(:mod:`~plant_models.scan_patterns`) say which internal models their reference needs;
the controllers (:mod:`~plant_models.controllers`) build and discretise them. Both import
it, and it imports neither, so the dependency runs one way: controllers -> scan patterns
-> internal models.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

__all__ = ["InternalModel", "ModelKind"]

ModelKind = Literal["notch", "double_zero"]
_KINDS = ("notch", "double_zero")

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class InternalModel:
    """One internal model ``C(s)`` at ``w = eps * base_frequency``.

    ``kind="notch"`` (Example 3, eq. IMC):
    ``C(s) = (s^2 + 2 zeta w s + w^2) / (s^2 + w^2)``.
    ``kind="double_zero"`` (the paper's Y raster model, Section IV-A):
    ``C(s) = (s + c w)^2 / (s^2 + w^2)``.

    Parameters
    ----------
    kind : {"notch", "double_zero"}
    base_frequency : float
        Frequency at ``eps = 1`` in rad per unit of ``tau`` (e.g. ``omega_l``).
    zeta : float
        Notch damping of the zeros (``notch`` only), >= 0.
    c : float
        Zero position relative to ``w`` (``double_zero`` only), > 0.
    """

    kind: str
    base_frequency: float
    zeta: float = 1.0
    c: float = 500.0

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ValueError(f"InternalModel.kind must be one of {_KINDS}, got {self.kind!r}")
        if not (math.isfinite(self.base_frequency) and self.base_frequency > 0.0):
            raise ValueError("InternalModel.base_frequency must be a finite positive "
                             f"frequency in rad per unit tau, got {self.base_frequency!r}")
        if not (math.isfinite(self.zeta) and self.zeta >= 0.0):
            raise ValueError(f"InternalModel.zeta must be finite and >= 0, got {self.zeta!r}")
        if not (math.isfinite(self.c) and self.c > 0.0):
            raise ValueError(f"InternalModel.c must be finite and > 0, got {self.c!r}")

    def numerator(self, w: float) -> FloatArray:
        """Numerator coefficients of ``C(s)`` at frequency ``w`` (descending powers)."""
        if self.kind == "notch":
            return np.array([1.0, 2.0 * self.zeta * w, w * w])
        return np.array([1.0, 2.0 * self.c * w, (self.c * w) ** 2])

    @staticmethod
    def denominator(w: float) -> FloatArray:
        """Denominator coefficients ``s^2 + w^2``."""
        return np.array([1.0, 0.0, w * w])
