"""The core's exception types: ValueError subclasses that know no web framework.

The server maps `InvalidInput` to 422 in one handler (`server/errors.py`); the command line
prints its message as one line; the worker treats it as a refusal of the run.
"""

from __future__ import annotations

from typing import Any


class RoadLabError(Exception):
    """Root of RoadLab's own errors; `detail` is what the user is told (a string or a JSON value)."""

    def __init__(self, detail: Any) -> None:
        super().__init__(detail if isinstance(detail, str) else repr(detail))
        self.detail = detail


class InvalidInput(RoadLabError, ValueError):
    """Input a core function cannot accept (bad signal, bad parameter); the message says why."""


class TooLarge(InvalidInput):
    """Input that would decode to more than a configured size (refused before it is decoded)."""
