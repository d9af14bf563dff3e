"""The one JSON sanitising rule: NaN/inf -> null, numpy -> Python, keys -> str, NUL removed."""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime
from enum import IntEnum

import numpy as np

from roadlab_core.json_safe import json_safe


def _strict(value: object) -> str:
    return json.dumps(value, allow_nan=False)


def test_non_finite_becomes_null_everywhere_and_ints_stay_ints() -> None:
    value = {
        "a": [1.0, math.nan, math.inf],
        "b": np.array([[1.0, -np.inf], [2.0, 3.0]]),
        "c": [1, 2, 3],
        "d": np.int64(4),
        "e": [{"x": np.float64("nan")}, "s", None],
        "f": np.array([True, False]),
        "g": (1, 2.5, -math.inf),
        7: math.nan,
    }
    out = json_safe(value)
    assert out == {
        "a": [1.0, None, None],
        "b": [[1.0, None], [2.0, 3.0]],
        "c": [1, 2, 3],
        "d": 4,
        "e": [{"x": None}, "s", None],
        "f": [True, False],
        "g": [1, 2.5, None],
        "7": None,
    }
    assert type(out["c"][0]) is int and type(out["g"][0]) is int and type(out["d"]) is int
    assert type(json_safe(np.float64(1.5))) is float
    _strict(out)


def test_strings_bytes_and_other_objects() -> None:
    class Level(IntEnum):
        HIGH = 2

    when = datetime(2026, 1, 2, tzinfo=UTC)
    out = json_safe(
        {"a\x00b": "x\x00y", "raw": b"\xe9t\xe9", "lvl": Level.HIGH, "when": when, "flag": np.bool_(True)}
    )
    assert out == {"ab": "xy", "raw": "\u00e9t\u00e9", "lvl": 2, "when": str(when), "flag": True}
    assert type(out["lvl"]) is int
    _strict(out)


def test_input_is_not_changed_and_scalars_pass() -> None:
    data = {"v": [math.nan]}
    json_safe(data)
    assert math.isnan(data["v"][0])
    assert json_safe(math.nan) is None and json_safe(np.float32(np.inf)) is None
    assert json_safe(None) is None and json_safe(True) is True and json_safe("s") == "s"
    assert json_safe(np.array(["a", "b"])) == ["a", "b"]
    assert json_safe([]) == []
