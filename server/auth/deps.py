"""FastAPI dependencies of access control: who is calling (app-wide), and one per role for routers.

`authenticate` runs for every route (create_app's dependencies): it resolves a bearer token or a
session cookie, checks the CSRF header of a signed-in browser's state-changing requests, and
refuses (401) any route not marked `@public` when there is no valid credential. Routers then state
the least role they need: `dependencies=[ViewerDep]` on the router, `EngineerDep` etc. per route."""

from __future__ import annotations

import hmac
from collections.abc import Callable
from typing import Annotated, Any, TypeVar

from fastapi import Depends, Request
from sqlalchemy.orm import Session

from server.auth import service
from server.auth.guard import SAFE_METHODS, SESSION_COOKIE
from server.auth.principal import Principal
from server.db import new_session
from server.errors import Forbidden, Unauthorized

CSRF_HEADER = "X-CSRF-Token"
CSRF_COOKIE = "roadlab_csrf"  # readable by the page's script, which echoes it in CSRF_HEADER

_Endpoint = TypeVar("_Endpoint", bound=Callable[..., Any])
_PUBLIC: set[Callable[..., Any]] = set()


def public(endpoint: _Endpoint) -> _Endpoint:
    """Mark a route function as answering without credentials (health, sign-in)."""
    _PUBLIC.add(endpoint)
    return endpoint


def client_address(request: Request) -> str:
    return request.client.host if request.client else ""


def _bearer(request: Request) -> str | None:
    header = request.headers.get("authorization")
    if header is None:
        return None
    scheme, _, value = header.strip().partition(" ")
    if scheme.lower() != "bearer" or not value.strip():
        raise Unauthorized("the Authorization header must be 'Bearer <token>'")
    return value.strip()


def authenticate(request: Request) -> Principal | None:
    """The caller, or None on a public route without credentials; 401/403 otherwise (see module).

    Looks credentials up in its own short read-only session, closed before the endpoint runs: the
    request's session (which on SQLite takes the write lock at its first statement) is not opened
    by authentication, so endpoints that write through their own sessions (jobs) do not wait on it."""
    if hasattr(request.state, "principal"):
        return request.state.principal  # type: ignore[no-any-return]
    if request.scope.get("endpoint") in _PUBLIC:
        request.state.principal = None
        return None  # health, sign-in: no credential is looked at
    with new_session(read_only=True) as session:
        principal = _resolve(request, session)
    request.state.principal = principal
    return principal


def _resolve(request: Request, session: Session) -> Principal:
    client = client_address(request)
    principal: Principal | None = None
    token = _bearer(request)
    if token is not None:
        principal = service.principal_from_token(session, token, client)
        if principal is None:
            raise Unauthorized("the token is unknown, revoked or expired, or its user is disabled")
    elif (cookie := request.cookies.get(SESSION_COOKIE)) is not None:
        found = service.principal_from_session(session, cookie, client)
        if found is None:
            raise Unauthorized("the sign-in has expired: sign in again")
        else:
            principal, csrf = found
            if request.method not in SAFE_METHODS:
                sent = request.headers.get(CSRF_HEADER, "")
                if not hmac.compare_digest(sent.encode(), csrf.encode()):
                    raise Forbidden(f"missing or wrong {CSRF_HEADER} header (CSRF protection)")
    if principal is None:
        raise Unauthorized("not signed in: sign in at /login.html, or send Authorization: Bearer <token>")
    return principal


AuthDep = Depends(authenticate)


def _require(role: str) -> Callable[..., Principal]:
    def dependency(request: Request, principal: Annotated[Principal | None, AuthDep]) -> Principal:
        if principal is None:
            raise Unauthorized("not signed in")
        if principal.is_worker:
            if role == "viewer" and request.method in SAFE_METHODS:
                return principal  # a worker reads its reference and stored runs
            raise Forbidden("a worker token may only read and call the worker protocol for its rig")
        if not principal.at_least(role):
            raise Forbidden(f"this needs the {role} role; {principal.user_name} is {principal.role}")
        return principal

    dependency.__name__ = f"require_{role}"
    return dependency


def require_worker(principal: Annotated[Principal | None, AuthDep]) -> Principal:
    """Only a rig-bound worker token calls the worker protocol (the rig is checked per call)."""
    if principal is None:
        raise Unauthorized("not signed in")
    if not principal.is_worker:
        raise Forbidden("only a worker token (roadlab token create --rig RIG) may call the worker protocol")
    return principal


require_viewer = _require("viewer")
require_engineer = _require("engineer")
require_operator = _require("operator")
require_admin = _require("admin")

# For `dependencies=[...]` of routers and routes:
ViewerDep = Depends(require_viewer)
EngineerDep = Depends(require_engineer)
OperatorDep = Depends(require_operator)
AdminDep = Depends(require_admin)
WorkerDep = Depends(require_worker)
# For endpoints that need to know who calls (service checks, created_by, the audit log):
Viewer = Annotated[Principal, ViewerDep]
Engineer = Annotated[Principal, EngineerDep]
Operator = Annotated[Principal, OperatorDep]
Admin = Annotated[Principal, AdminDep]
Worker = Annotated[Principal, WorkerDep]
