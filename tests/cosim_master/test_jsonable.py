"""``jsonable``: what the summary, the HIL report, the live view and results.json write."""

from __future__ import annotations

import json
import math
from fractions import Fraction
from pathlib import Path

import numpy as np

from cosim_master.jsonable import jsonable


def test_values_become_strict_json_types() -> None:
    value = {1: (np.float64(2.5), np.int32(3), np.bool_(True)), "a": np.array([[1.0, np.nan]]),
             "inf": -math.inf, "path": Path("/x/y"), "f": Fraction(1, 4), "none": None}
    out = jsonable(value)
    assert out == {"1": [2.5, 3, True], "a": [[1.0, None]], "inf": None, "path": "/x/y",
                   "f": 0.25, "none": None}
    assert [type(v) for v in out["1"]] == [float, int, bool]
    json.dumps(out, allow_nan=False)  # strict JSON: would raise on a NaN left over
