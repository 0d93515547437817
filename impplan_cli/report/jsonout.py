"""Strict JSON of results: numpy values to plain ones, non-finite floats to ``null``."""

from __future__ import annotations

import json
import math
from typing import Any


def to_jsonable(value: Any) -> Any:
    """Convert numpy scalars and arrays, tuples and non-finite floats to JSON values."""
    import numpy as np

    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        f = float(value)
        return f if math.isfinite(f) else None
    return value


def dumps(value: Any) -> str:
    """Strict JSON text of ``value``, indented."""
    return json.dumps(to_jsonable(value), indent=2, allow_nan=False)


def json_object(value: dict[str, Any]) -> dict[str, Any]:
    """:func:`to_jsonable` of a JSON object: what ``json.dumps(..., allow_nan=False)`` takes
    (non-finite numbers become null)."""
    out: dict[str, Any] = to_jsonable(value)
    return out
