"""Values made of JSON types only, for every file and message the master writes as JSON.

This module's one job is :func:`jsonable`: the summary, the HIL report, the live view's
messages and the reproduction's results all write strict JSON (``allow_nan=False``), so
non-finite floats become ``null`` and numpy values plain Python ones.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["jsonable"]


def jsonable(value: Any) -> Any:
    """``value`` made of JSON types only.

    Mappings become dicts with string keys; lists, tuples and arrays become lists; numpy
    scalars plain Python; NaN and infinity ``None``; anything else a number if it is one
    (``float(value)``), else its ``str`` (a ``Path``, an enum).
    """
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if value is None or isinstance(value, str | int | bool):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return str(value)
    return number if math.isfinite(number) else None
