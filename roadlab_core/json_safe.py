"""One rule for turning Python/numpy values into plain JSON that every backend can store.

The rule (the one the API documents: "null if a value is not finite"):

- NaN, +inf and -inf become ``None`` (JSON ``null``), wherever they are, numpy or not;
- numpy scalars become Python numbers, numpy arrays nested lists, tuples lists;
- mapping keys become strings; ``bytes`` are decoded as latin-1 (file headers);
- NUL characters are removed from strings and keys (PostgreSQL's JSON types cannot hold them);
- anything else that is not a JSON type becomes its ``str``.

The server applies it to stored metadata, reports and echoed 422 input; the worker to the
metadata it uploads.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["json_safe"]


def _text(value: str) -> str:
    return value.replace("\x00", "") if "\x00" in value else value


def _numeric_array(arr: NDArray[Any]) -> list[Any]:
    """A bool/int/float array as nested lists, non-finite entries as None."""
    if arr.dtype.kind != "f" or np.isfinite(arr).all():
        out: list[Any] = arr.tolist()
        return out
    return np.where(np.isfinite(arr), arr.astype(object), np.array(None, dtype=object)).tolist()  # type: ignore[no-any-return]


def json_safe(value: Any) -> Any:
    """``value`` as plain JSON types under the rule above (a new object; the input is not changed)."""
    if value is None or type(value) is bool or type(value) is int:
        return value
    if isinstance(value, bool | int):  # an IntEnum or other int subclass: its number
        return bool(value) if isinstance(value, bool) else int(value)
    if isinstance(value, float):  # np.float64 too: a Python float comes back
        return float(value) if math.isfinite(value) else None
    if isinstance(value, str):
        return _text(value)
    if isinstance(value, Mapping):
        return {_text(str(k)): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        if value and all(type(v) is float for v in value):  # fast path: a long flat signal
            return _numeric_array(np.asarray(value, dtype=np.float64))
        if all(type(v) is int for v in value):
            return list(value)
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return _numeric_array(value) if value.dtype.kind in "biuf" else json_safe(value.tolist())
    if isinstance(value, np.generic):
        return json_safe(value.item())
    if isinstance(value, bytes):
        return _text(value.decode("latin-1", "replace"))
    return _text(str(value))
