"""Typed domain errors that carry their HTTP status; mapped to JSON in one handler."""

from __future__ import annotations

import math
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse


class DomainError(Exception):
    status_code = 400

    def __init__(self, detail: Any, status_code: int | None = None) -> None:
        super().__init__(detail if isinstance(detail, str) else repr(detail))
        self.detail = detail
        if status_code is not None:
            self.status_code = status_code


class BadInput(DomainError):
    """The client sent something we understood but cannot accept (bad file, bad parameter)."""

    status_code = 422


class NotFound(DomainError):
    status_code = 404


class Conflict(DomainError):
    status_code = 409


class UnsupportedMedia(DomainError):
    status_code = 415


class LeaseLost(DomainError):
    """A worker acted on a run whose lease it no longer holds."""

    status_code = 409


MAX_ECHOED_INPUT_CHARS = 200  # a 422 names the bad input, it does not send megabytes back


def _echo(error: dict[str, Any]) -> dict[str, Any]:
    """One validation error with a short, JSON-safe echo of the offending input."""
    out = dict(error)
    if "input" in out:
        text = repr(out["input"])
        if len(text) > MAX_ECHOED_INPUT_CHARS:
            out["input"] = text[:MAX_ECHOED_INPUT_CHARS] + f"... ({len(text)} characters)"
    return out


def _json_safe(value: Any) -> Any:
    """NaN/inf (which JSON cannot carry) as their repr, recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(DomainError)
    async def _domain_error(_request: Request, exc: DomainError) -> JSONResponse:
        return JSONResponse(status_code=exc.status_code, content={"detail": exc.detail})

    @app.exception_handler(RequestValidationError)
    async def _validation_error(_request: Request, exc: RequestValidationError) -> JSONResponse:
        # FastAPI's default handler echoes the input; a NaN/inf input would make that a 500.
        errors = [_echo(e) for e in jsonable_encoder(exc.errors())]
        return JSONResponse(status_code=422, content={"detail": _json_safe(errors)})
