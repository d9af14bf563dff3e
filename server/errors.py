"""Typed domain errors that carry their HTTP status; mapped to JSON in one handler."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from roadlab_core.errors import InvalidInput, RoadLabError
from roadlab_core.json_safe import json_safe
from server.config import get_settings


class DomainError(RoadLabError):
    status_code = 400
    headers: dict[str, str] | None = None  # sent with the error response (e.g. WWW-Authenticate)

    def __init__(self, detail: Any, status_code: int | None = None) -> None:
        super().__init__(detail)
        if status_code is not None:
            self.status_code = status_code


class BadInput(DomainError, InvalidInput):
    """The client sent something we understood but cannot accept (bad file, bad parameter).

    Also an `InvalidInput`, so a caller that catches the core's refusals catches the server's too.
    """

    status_code = 422


class TooLarge(BadInput):
    """An upload or a response that would decode to more than ROADLAB_MAX_DECODED_BYTES (413)."""

    status_code = 413


def check_decoded(values: int, what: str, limit_bytes: int | None = None) -> None:
    """Refuse (413) when `values` float64 values exceed the decoded-size cap; call BEFORE decoding."""
    if limit_bytes is None:
        limit_bytes = get_settings().max_decoded_bytes
    if values * 8 > limit_bytes:
        raise TooLarge(decoded_too_large(what, values * 8, limit_bytes))


def decoded_too_large(what: str, nbytes: float, limit_bytes: int) -> str:
    return (
        f"{what} decodes to {nbytes / 2**20:,.0f} MiB of float64 values, more than the limit of"
        f" {limit_bytes / 2**20:,.0f} MiB (ROADLAB_MAX_DECODED_BYTES)"
    )


class NotFound(DomainError):
    status_code = 404


class Conflict(DomainError):
    status_code = 409


class Unauthorized(DomainError):
    """No valid credentials: sign in, or send `Authorization: Bearer <token>`."""

    status_code = 401
    headers: dict[str, str] | None = {"WWW-Authenticate": "Bearer"}


class Forbidden(DomainError):
    """Signed in, but the role (or the worker token's rig) does not allow this."""

    status_code = 403


class TooManyRequests(DomainError):
    status_code = 429

    def __init__(self, detail: Any, retry_after_s: int) -> None:
        super().__init__(detail)
        self.headers = {"Retry-After": str(max(1, retry_after_s))}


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


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(RoadLabError)
    async def _domain_error(_request: Request, exc: RoadLabError) -> JSONResponse:
        # The core's errors (InvalidInput) carry no status: they are the client's input refused.
        status = exc.status_code if isinstance(exc, DomainError) else 422
        headers = exc.headers if isinstance(exc, DomainError) else None
        return JSONResponse(status_code=status, content={"detail": exc.detail}, headers=headers)

    @app.exception_handler(RequestValidationError)
    async def _validation_error(_request: Request, exc: RequestValidationError) -> JSONResponse:
        # FastAPI's default handler echoes the input; a NaN/inf input would make that a 500,
        # so the echo follows the one JSON rule (non-finite -> null).
        errors = [_echo(e) for e in jsonable_encoder(exc.errors())]
        return JSONResponse(status_code=422, content={"detail": json_safe(errors)})
