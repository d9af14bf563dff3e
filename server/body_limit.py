"""Request body caps: every body is counted as it streams in (with or without Content-Length) and
refused with 413 naming the limit once it passes the cap of the endpoint that reads it.

JSON endpoints get `ROADLAB_MAX_JSON_BYTES`; the few file uploads (marked `@upload_endpoint`) get
`ROADLAB_MAX_UPLOAD_BYTES`. The cap is chosen at the first read of the body, when routing has
already picked the endpoint, so the route (not the client's Content-Type) decides the limit.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import anyio
from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from server.config import Settings, get_settings

_Endpoint = TypeVar("_Endpoint", bound=Callable[..., Any])
_UPLOAD_ENDPOINTS: set[Callable[..., Any]] = set()


def upload_endpoint(endpoint: _Endpoint) -> _Endpoint:
    """Mark a route function as a file upload: its body may be up to `max_upload_bytes`."""
    _UPLOAD_ENDPOINTS.add(endpoint)
    return endpoint


class BodyTooLarge(HTTPException):
    """413. An HTTPException (not a DomainError) so FastAPI's body parsing passes it on unchanged
    instead of turning it into its generic 400 "error parsing the body"."""

    def __init__(self, limit_bytes: int, setting: str, declared_bytes: int | None = None) -> None:
        size = f" of {declared_bytes} bytes" if declared_bytes is not None else ""
        super().__init__(
            status_code=413,
            detail=f"request body{size} exceeds the limit of {limit_bytes} bytes (ROADLAB_{setting.upper()})",
        )


class BodyTimeout(HTTPException):
    """408: the client paused longer than `body_idle_timeout_s` while sending the body."""

    def __init__(self, timeout_s: float) -> None:
        super().__init__(
            status_code=408,
            detail=f"request body not received: no data for {timeout_s:g} s (ROADLAB_BODY_IDLE_TIMEOUT_S)",
        )


def body_limit(endpoint: object, settings: Settings) -> tuple[int, str]:
    """(cap [bytes], name of the setting that sets it) for a request routed to `endpoint`."""
    if endpoint in _UPLOAD_ENDPOINTS:
        return settings.max_upload_bytes, "max_upload_bytes"
    return settings.max_json_bytes, "max_json_bytes"


def _declared_length(scope: Scope) -> int | None:
    for name, value in scope.get("headers", ()):
        if name == b"content-length":
            return int(value) if value.isdigit() else None
    return None


class BodySizeLimit:
    """ASGI middleware: wraps `receive` so that no endpoint ever reads more than its cap."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        cap: tuple[int, str] | None = None
        received = 0
        responding = False

        async def tracking_send(message: Message) -> None:
            nonlocal responding
            responding = responding or message["type"] == "http.response.start"
            await send(message)

        async def limited_receive() -> Message:
            nonlocal cap, received
            if responding:  # a streaming response listening for a disconnect, not an endpoint reading
                return await receive()
            if cap is None:  # first read: the router has put the endpoint into the scope by now
                cap = body_limit(scope.get("endpoint"), get_settings())
                declared = _declared_length(scope)
                if declared is not None and declared > cap[0]:
                    raise BodyTooLarge(*cap, declared_bytes=declared)  # refused before reading a byte
            try:  # a client that stops sending mid-body does not hold the request open forever
                with anyio.fail_after(get_settings().body_idle_timeout_s):
                    message = await receive()
            except TimeoutError:
                raise BodyTimeout(get_settings().body_idle_timeout_s) from None
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > cap[0]:
                    raise BodyTooLarge(*cap)
            return message

        await self.app(scope, limited_receive, tracking_send)
