"""ASGI middleware in front of the app: Host check (DNS rebinding), Origin check on state-changing
requests (cross-site forms and scripts), and an early 401 for API calls carrying no credentials at
all, before their body is read. The full check (which token, which role) is `server.auth.deps`."""

from __future__ import annotations

import json
from urllib.parse import urlsplit

from starlette.types import ASGIApp, Receive, Scope, Send

from server.config import Settings, get_settings

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
LOOPBACK_HOSTS = frozenset({"localhost", "127.0.0.1", "::1"})
PUBLIC_API_PATHS = frozenset({"/api/health", "/api/auth/login"})  # answered without credentials
SESSION_COOKIE = "roadlab_session"


def host_name(host_header: str) -> str:
    """The name part of a Host header value (no port, IPv6 brackets removed), lower case."""
    host = host_header.strip().lower()
    if host.startswith("["):
        return host[1 : host.find("]")] if "]" in host else host
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


def allowed_host(name: str, settings: Settings) -> bool:
    if name in LOOPBACK_HOSTS or name.endswith(".localhost"):
        return True
    allowed = {h.lower() for h in settings.allowed_hosts}
    if "*" in allowed or name in allowed:
        return True
    return settings.host not in ("0.0.0.0", "::", "") and name == settings.host.lower()


def allowed_origin(origin: str, scheme: str, host_header: str, settings: Settings) -> bool:
    """Same origin as the request (scheme and Host), or listed in ROADLAB_CORS_ORIGINS."""
    if origin.rstrip("/") in {o.rstrip("/") for o in settings.cors_origins}:
        return True
    parts = urlsplit(origin)
    return parts.scheme == scheme and parts.netloc.lower() == host_header.strip().lower()


def _headers(scope: Scope) -> dict[str, str]:
    return {k.decode("latin-1"): v.decode("latin-1") for k, v in scope.get("headers", ())}


def _has_credentials(headers: dict[str, str]) -> bool:
    if headers.get("authorization", "").strip():
        return True
    return any(part.strip().startswith(SESSION_COOKIE + "=") for part in headers.get("cookie", "").split(";"))


async def _refuse(send: Send, status: int, detail: str, extra: list[tuple[bytes, bytes]] = ()) -> None:  # type: ignore[assignment]
    body = json.dumps({"detail": detail}).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()), *extra]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


class RequestGuard:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        settings = get_settings()
        headers = _headers(scope)
        host = headers.get("host", "")
        if not allowed_host(host_name(host), settings):
            await _refuse(
                send, 400, f"Host {host[:100]!r} is not served here (ROADLAB_ALLOWED_HOSTS lists the names)"
            )
            return
        method = scope["method"]
        if method not in SAFE_METHODS:
            origin = headers.get("origin")
            if origin is not None and not allowed_origin(origin, scope.get("scheme", "http"), host, settings):
                await _refuse(send, 403, f"cross-origin request from {origin[:100]!r} refused")
                return
            if origin is None and headers.get("sec-fetch-site", "") in ("cross-site", "same-site"):
                await _refuse(send, 403, "cross-site request refused")
                return
        path = scope.get("path", "")
        if path.startswith("/api/") and path not in PUBLIC_API_PATHS and not _has_credentials(headers):
            if method == "OPTIONS":
                await self.app(scope, receive, send)  # no CORS configured: the app answers 405
                return
            await _refuse(
                send,
                401,
                "not signed in: sign in at /login.html, or send Authorization: Bearer <token>",
                [(b"www-authenticate", b"Bearer")],
            )
            return
        await self.app(scope, receive, send)
