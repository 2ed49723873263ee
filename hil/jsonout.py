"""Strict JSON at the output boundary: what `--json` prints and what a recording's `.json` holds.

RFC 8259 has no NaN or Infinity, and strict parsers (JavaScript's JSON.parse, jq, Go, Rust's serde_json)
reject Python's `NaN` tokens. Every non-finite number becomes `null`, and the reason is written beside it
as `<key>_null_reason` (in a list: one reason for the list's key), so that a reader knows why a value is
missing instead of guessing. `json.dumps(allow_nan=False)` then guarantees that nothing slipped through.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from enum import Enum
from pathlib import Path
from typing import Any

NAN_REASON = "not a number: no valid value (e.g. the run ended before it was measured)"
INF_REASON = "infinite: no finite value (e.g. no bound applies)"


def _reason(x: float) -> str:
    return NAN_REASON if math.isnan(x) else INF_REASON


def _scalar(obj: Any) -> Any:
    if hasattr(obj, "item") and not isinstance(obj, Mapping | list | tuple):  # a numpy scalar
        try:
            return obj.item()
        except (TypeError, ValueError):
            return obj
    return obj


def strict(obj: Any) -> tuple[Any, str | None]:
    """`obj` with every non-finite float as None, and the reason for the first one found (or None)."""
    obj = _scalar(obj)
    if isinstance(obj, float):
        return (obj, None) if math.isfinite(obj) else (None, _reason(obj))
    if isinstance(obj, Mapping):
        out: dict[str, Any] = {}
        for k, v in obj.items():
            val, why = strict(v)
            out[str(k)] = val
            if why is not None and f"{k}_null_reason" not in obj:
                out[f"{k}_null_reason"] = why
        return out, None
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return strict(dataclasses.asdict(obj))
    if isinstance(obj, list | tuple) or type(obj).__name__ == "ndarray":
        items = [strict(v) for v in (obj.tolist() if hasattr(obj, "tolist") else obj)]
        return [v for v, _ in items], next((w for _, w in items if w is not None), None)
    if isinstance(obj, Enum):
        return obj.value, None
    if isinstance(obj, Path):
        return str(obj), None
    if obj is None or isinstance(obj, bool | int | str):
        return obj, None
    return str(obj), None


def dumps(obj: Any, **kwargs: Any) -> str:
    """Strict JSON text of `obj` (module docstring); never NaN or Infinity."""
    value, _ = strict(obj)
    return json.dumps(value, allow_nan=False, **kwargs)
