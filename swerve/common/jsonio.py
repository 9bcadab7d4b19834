"""Strict JSON for every file swerve writes: no NaN or Infinity, which strict parsers reject.

A non-finite float is written as null; the field's documentation says what
null means there (for example "did not run to the end").
"""

from __future__ import annotations

import json
import math

import numpy as np


def json_ready(value):
    """`value` with numpy scalars and arrays turned into Python ones and non-finite floats into None."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.generic):
        return json_ready(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps(value, indent: int | None = 2) -> str:
    """Strict JSON text of `value` (`json_ready` first; raises ValueError if anything non-finite remains)."""
    return json.dumps(json_ready(value), indent=indent, allow_nan=False)
