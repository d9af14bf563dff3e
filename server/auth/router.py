"""HTTP routes of access control: sign-in/out and who am I; users and tokens (admins)."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from server.audit import service as audit
from server.auth import service
from server.auth.deps import CSRF_COOKIE, Admin, AdminDep, Viewer, client_address, public
from server.auth.guard import SESSION_COOKIE
from server.auth.principal import Principal
from server.auth.ratelimit import limiter
from server.auth.schemas import (
    LoginBody,
    Me,
    TokenCreate,
    TokenCreated,
    TokenList,
    TokenRead,
    UserCreate,
    UserList,
    UserRead,
    UserUpdate,
)
from server.config import get_settings
from server.db import SessionDep, transaction
from server.errors import TooManyRequests, Unauthorized
from server.ids import DbId, DbIdFilter, PageDep

router = APIRouter(tags=["auth"])


def _me(principal: Principal, csrf: str | None = None) -> Me:
    return Me(
        user_id=principal.user_id,
        user=principal.user_name,
        role=principal.role,  # type: ignore[arg-type]
        via=principal.via,
        rig_name=principal.rig_name,
        csrf_token=csrf,
    )


def _secure(request: Request) -> bool:
    mode = get_settings().cookie_secure
    return mode == "always" or (mode == "auto" and request.url.scheme == "https")


@router.post("/auth/login", response_model=Me)
@public
def login(body: LoginBody, request: Request, response: Response, session: SessionDep) -> Me:
    """Browser sign-in: sets the HttpOnly session cookie and the CSRF cookie (send its value as
    X-CSRF-Token on every change). 429 with Retry-After after too many failures."""
    settings = get_settings()
    client = client_address(request)
    wait_s = limiter.retry_after(body.username, client, settings.login_max_failures, settings.login_window_s)
    if wait_s > 0:
        if limiter.first_refusal(client, settings.login_window_s):
            _audit_failed_sign_in(body.username, client, "auth.login_refused", "rate limited")
        raise TooManyRequests(f"too many failed sign-ins: try again in {wait_s:.0f} s", int(wait_s) + 1)
    try:
        principal, secret, csrf = service.login(session, body.username, body.password, client)
    except Unauthorized:
        limiter.failed(body.username, client)
        session.rollback()  # end the request's write transaction first (SQLite: one writer at a time)
        _audit_failed_sign_in(body.username, client, "auth.login_failed", "wrong user name or password")
        raise
    limiter.succeeded(body.username, client)
    audit.record(session, principal, "auth.login", "user", principal.user_id)
    max_age = int(settings.session_hours * 3600)
    secure = _secure(request)
    response.set_cookie(
        SESSION_COOKIE, secret, max_age=max_age, path="/", httponly=True, secure=secure, samesite="strict"
    )
    response.set_cookie(
        CSRF_COOKIE, csrf, max_age=max_age, path="/", httponly=False, secure=secure, samesite="strict"
    )
    return _me(principal, csrf)


def _audit_failed_sign_in(user_name: str, client: str, action: str, reason: str) -> None:
    """A failed or refused sign-in, in its own short transaction (the request's rolls back with the
    401). Bounded by the rate limiter: failures are logged while it lets them through (at most
    ROADLAB_LOGIN_MAX_FAILURES per name and client, four times that per client, per window); of
    the refusals that follow, the first per client and window. The name tried and the client,
    never the password."""
    with transaction() as session:
        detail = {"user_name": user_name[:64], "reason": reason}
        audit.record(session, None, action, "user", None, detail, client=client)


@router.post("/auth/logout", status_code=204)
def logout(principal: Viewer, response: Response, session: SessionDep) -> Response:
    """Ends this browser's sign-in (a token caller: nothing to end)."""
    if principal.session_id is not None:
        service.logout(session, principal.session_id)
    out = Response(status_code=204)
    out.delete_cookie(SESSION_COOKIE, path="/")
    out.delete_cookie(CSRF_COOKIE, path="/")
    return out


@router.get("/auth/me", response_model=Me)
def me(principal: Viewer, request: Request) -> Me:
    """Who is calling; a browser session also gets its CSRF token back (to send as X-CSRF-Token)."""
    csrf = request.cookies.get(CSRF_COOKIE) if principal.via == "session" else None
    return _me(principal, csrf)


# ---- users (admins) ---------------------------------------------------------------------------
@router.get("/users", response_model=UserList, dependencies=[AdminDep])
def list_users(session: SessionDep, page: PageDep) -> UserList:
    users, total = service.repository.list_users(session, page.offset, page.limit)
    return UserList(
        items=[service.to_user_read(u) for u in users], total=total, offset=page.offset, limit=page.limit
    )


@router.post("/users", status_code=201, response_model=UserRead)
def create_user(body: UserCreate, admin: Admin, session: SessionDep) -> UserRead:
    user = service.create_user(session, body, by=admin.user_name)
    audit.record(session, admin, "user.create", "user", user.id, {"name": user.name, "role": user.role})
    return service.to_user_read(user)


@router.patch("/users/{user_id}", response_model=UserRead)
def update_user(user_id: DbId, body: UserUpdate, admin: Admin, session: SessionDep) -> UserRead:
    """Role, active (false: every session and token of the user stops at once), password."""
    user = service.update_user(session, user_id, body)
    detail = body.model_dump(mode="json", exclude_unset=True, exclude={"password"})
    if body.password is not None:
        detail["password"] = "changed"
    audit.record(session, admin, "user.update", "user", user_id, detail)
    return service.to_user_read(user)


# ---- tokens (admins) --------------------------------------------------------------------------
@router.get("/tokens", response_model=TokenList, dependencies=[AdminDep])
def list_tokens(session: SessionDep, page: PageDep, user_id: DbIdFilter = None) -> TokenList:
    """Never the secrets: only their first characters (`prefix`)."""
    tokens, total = service.repository.list_tokens(session, page.offset, page.limit, user_id)
    return TokenList(
        items=[service.to_token_read(session, t) for t in tokens],
        total=total,
        offset=page.offset,
        limit=page.limit,
    )


@router.post("/tokens", status_code=201, response_model=TokenCreated)
def create_token(body: TokenCreate, admin: Admin, session: SessionDep) -> TokenCreated:
    """The secret is in `token`, this once; only its hash is stored."""
    token, secret = service.create_token(
        session,
        user_name=body.user,
        role=body.role,
        rig=body.rig,
        name=body.name,
        expires_in_days=body.expires_in_days,
    )
    read = service.to_token_read(session, token)
    detail = {"user": read.user, "role": read.role, "rig": read.rig_name, "prefix": read.prefix}
    audit.record(session, admin, "token.create", "token", token.id, detail)
    return TokenCreated(**read.model_dump(), token=secret)


@router.post("/tokens/{token_id}/revoke", response_model=TokenRead)
def revoke_token(token_id: DbId, admin: Admin, session: SessionDep) -> TokenRead:
    """With immediate effect: the next request with it gets 401."""
    read = service.to_token_read(session, service.revoke_token(session, token_id))
    audit.record(
        session, admin, "token.revoke", "token", token_id, {"user": read.user, "prefix": read.prefix}
    )
    return read
