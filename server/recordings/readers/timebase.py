"""Time columns: recognising them by name and converting s / ms / us / unix epochs to seconds."""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from server.errors import BadInput
from server.recordings.units import conversion_for, split_header

UNIX_EPOCH_MIN_S = 1e8  # a first timestamp above this (1973) is a unix epoch
UNITLESS_MS_MIN = 1e11  # a unitless time value above this can only be epoch milliseconds

TIME_NAMES = {
    "t",
    "time",
    "times",
    "timestamp",
    "timestamps",
    "zeit",
    "seconds",
    "sec",
    "elapsed",
    "elapsed_time",
    "time_s",
    "t_s",
    "time_sec",
    "time_ms",
    "t_ms",
    "timestamp_ms",
    "unix_ms",
    "epoch_ms",
    "millis",
    "milliseconds",
    "time_us",
    "timestamp_us",
    "unix_time",
    "epoch",
    "loggingtime",
    "logging_time",
}
_MS_HINT = re.compile(r"(^|_)(ms|millis|milliseconds)$")
_US_HINT = re.compile(r"(^|_)(us|micros)$")


def is_time_name(name: str) -> bool:
    """True for column/variable names that denote a time base (``t``, ``time``, ``time_ms``...)."""
    return name.strip().lower().replace(" ", "_") in TIME_NAMES


def time_to_seconds(values: np.ndarray, name: str, unit: str | None) -> tuple[np.ndarray, dict[str, Any]]:
    """Convert a time column to seconds; unix epochs are shifted to start at 0 (epoch kept in metadata).

    ``values`` is converted in place when it is a float64 array owning its memory (the
    readers' own parse buffers); pass a copy if you still need the original.
    """
    lname = name.strip().lower()
    meta: dict[str, Any] = {}
    if unit is None:
        unit = split_header(name, time_column=True).unit
    if unit is None:
        if _MS_HINT.search(lname):
            unit = "ms"
        elif _US_HINT.search(lname):
            unit = "us"
        elif values.size and abs(values[0]) > UNITLESS_MS_MIN:
            unit = "ms"
        else:
            unit = "s"
    conv = conversion_for(unit)
    if not conv.known or conv.si_unit != "s":
        raise BadInput(f"time column '{name}' has unit {unit!r}; expected s, ms, us or ns")
    meta["time_unit"] = conv.original_unit
    t = (
        values
        if values.dtype == np.float64 and values.flags.owndata and values.flags.writeable
        else values.astype(np.float64)
    )
    if t.size and t[0] * conv.factor > UNIX_EPOCH_MIN_S:
        # subtract in the file's unit first: epoch ms x 1e-3 would lose the sub-ms digits
        meta["start_unix_s"] = float(t[0] * conv.factor)
        t -= t[0]
    if conv.factor != 1.0:
        t *= conv.factor
    return t, meta
