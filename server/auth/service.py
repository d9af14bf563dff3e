"""Access-control logic: users, tokens, sign-in; turns a presented secret into a Principal."""

from __future__ import annotations

import re
import secrets
from datetime import timedelta

from sqlalchemy.orm import Session

from server.auth import credentials, repository
from server.auth.models import ApiToken, BrowserSession, User
from server.auth.principal import ROLE_RANK, WORKER, Principal, lower_role
from server.auth.schemas import TokenRead, UserCreate, UserRead, UserUpdate
from server.config import get_settings
from server.db import new_session, utcnow
from server.errors import BadInput, Conflict, NotFound, Unauthorized

USER_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._@-]{0,63}$")
WORKER_TOKEN_OWNER_ROLES = ("operator", "admin")  # who may own (answer for) a worker token


# ---- users ------------------------------------------------------------------------------------
def _user(session: Session, name: str) -> User:
    user = repository.user_by_name(session, name)
    if user is None:
        raise NotFound(f"no user named {name!r}")
    return user


# argon2 (tens of ms, 64 MiB) runs before a function's first statement on `session`: on SQLite a
# request's write session takes the write lock at its first statement and holds it to the commit.
def _new_hash(password: str | None) -> str | None:
    if password is None:
        return None
    if problem := credentials.password_problem(password):
        raise BadInput(problem)
    return credentials.hash_password(password)


def create_user(session: Session, body: UserCreate, by: str | None) -> User:
    if not USER_NAME.match(body.name):
        raise BadInput("a user name is 1-64 letters, digits or ._@- and starts with a letter or digit")
    password_hash = _new_hash(body.password)  # before the write lock (above)
    if repository.user_by_name(session, body.name) is not None:
        raise Conflict(f"user {body.name!r} exists")
    user = User(
        name=body.name,
        role=body.role,
        password_hash=password_hash,
        active=True,
        created_at=utcnow(),
        created_by=by,
    )
    repository.add(session, user)
    return user


def update_user(session: Session, user_id: int, body: UserUpdate) -> User:
    password_hash = _new_hash(body.password)  # before the write lock (above)
    user = repository.get_user(session, user_id)
    if user is None:
        raise NotFound(f"user {user_id} does not exist")
    if password_hash is not None:
        user.password_hash = password_hash
        repository.delete_sessions_of(session, user.id)  # a new password signs every browser out
    if body.role is not None:
        user.role = body.role
    if body.active is not None:
        user.active = body.active
        if not body.active:
            repository.delete_sessions_of(session, user.id)
    session.flush()
    return user


def has_users(session: Session) -> bool:
    return repository.count_users(session) > 0


def to_user_read(user: User) -> UserRead:
    return UserRead(
        id=user.id,
        name=user.name,
        role=user.role,  # type: ignore[arg-type]
        active=user.active,
        has_password=user.password_hash is not None,
        created_at=user.created_at,
        created_by=user.created_by,
    )


# ---- tokens -----------------------------------------------------------------------------------
def create_token(
    session: Session,
    *,
    user_name: str,
    role: str | None = None,
    rig: str | None = None,
    name: str = "",
    expires_in_days: float | None = None,
) -> tuple[ApiToken, str]:
    """A new token for `user_name`; returns the row and the secret (shown once, stored hashed).

    With `rig`: a worker token for that rig (role "worker"), owned by an operator or admin.
    Otherwise the role is at most the owner's (default: the owner's)."""
    user = _user(session, user_name)
    if not user.active:
        raise Conflict(f"user {user_name!r} is disabled")
    if rig is not None:
        rig = rig.strip()
        if not rig:
            raise BadInput("--rig needs a rig name")
        if role not in (None, WORKER):
            raise BadInput(f"a rig-bound token is a worker token; role {role!r} cannot be bound to a rig")
        if user.role not in WORKER_TOKEN_OWNER_ROLES:
            raise BadInput(
                f"a worker token needs an operator or admin as owner; {user_name!r} is {user.role}"
            )
        role = WORKER
    elif role == WORKER:
        raise BadInput("a worker token is bound to one rig: give the rig")
    elif role is None:
        role = user.role
    elif ROLE_RANK[role] > ROLE_RANK[user.role]:
        raise BadInput(f"a token's role is at most its owner's: {user_name!r} is {user.role}, not {role}")
    secret = credentials.new_token()
    now = utcnow()
    token = ApiToken(
        token_hash=credentials.digest(secret),
        prefix=secret[:10],
        name=name,
        user_id=user.id,
        role=role,
        rig_name=rig,
        created_at=now,
        expires_at=now + timedelta(days=expires_in_days) if expires_in_days else None,
    )
    repository.add(session, token)
    return token, secret


def revoke_token(session: Session, token_id: int) -> ApiToken:
    token = repository.get_token(session, token_id)
    if token is None:
        raise NotFound(f"token {token_id} does not exist")
    if token.revoked_at is None:
        token.revoked_at = utcnow()
        session.flush()
    return token


def to_token_read(session: Session, token: ApiToken) -> TokenRead:
    user = repository.get_user(session, token.user_id)
    return TokenRead(
        id=token.id,
        prefix=token.prefix,
        name=token.name,
        user=user.name if user else "?",
        role=token.role,  # type: ignore[arg-type]
        rig_name=token.rig_name,
        created_at=token.created_at,
        expires_at=token.expires_at,
        revoked_at=token.revoked_at,
    )


def principal_from_token(session: Session, secret: str, client: str) -> Principal | None:
    """The caller a bearer token stands for, or None (unknown, revoked, expired, owner disabled)."""
    if not secret.startswith(credentials.TOKEN_PREFIX) or len(secret) > 100:
        return None
    token = repository.token_by_digest(session, credentials.digest(secret))
    if token is None or token.revoked_at is not None:
        return None
    now = utcnow()
    if token.expires_at is not None and token.expires_at <= now:
        return None
    user = repository.get_user(session, token.user_id)
    if user is None or not user.active:
        return None
    if token.role == WORKER:
        if user.role not in WORKER_TOKEN_OWNER_ROLES:
            return None  # its owner was demoted: the worker token stops with it
        role = WORKER
    else:
        role = lower_role(token.role, user.role)  # a demoted owner demotes the token at once
    return Principal(
        user_id=user.id,
        user_name=user.name,
        role=role,
        via="token",
        token_id=token.id,
        rig_name=token.rig_name,
        client=client,
    )


# ---- browser sessions -------------------------------------------------------------------------
def login(session: Session, user_name: str, password: str, client: str) -> tuple[Principal, str, str]:
    """Check the password; a new browser session: (principal, cookie secret, CSRF token).

    The hash is looked up on a read-only session of its own and verified (and renewed when the
    hasher's parameters changed) before `session`'s first statement, so the write lock is held
    only for the few rows written."""
    with new_session(read_only=True) as lookup:
        found = repository.user_by_name(lookup, user_name)
        known = (found.id, found.password_hash, found.active) if found is not None else None
    ok = credentials.verify_password(known[1] if known else None, password)
    if known is None or not ok or not known[2]:
        raise Unauthorized("wrong user name or password")
    verified = known[1]
    assert verified is not None  # verify_password is False without one
    rehash = credentials.hash_password(password) if credentials.needs_rehash(verified) else None
    user = repository.get_user(session, known[0])  # the write lock from here
    if user is None or not user.active or user.password_hash != verified:
        raise Unauthorized("wrong user name or password")  # changed, disabled or deleted meanwhile
    if rehash is not None:
        user.password_hash = rehash
    now = utcnow()
    repository.delete_expired_sessions(session, now)
    secret, csrf = credentials.new_token(), secrets.token_urlsafe(32)
    row = BrowserSession(
        token_hash=credentials.digest(secret),
        csrf_token=csrf,
        user_id=user.id,
        created_at=now,
        expires_at=now + timedelta(hours=get_settings().session_hours),
        client=client[:100],
    )
    repository.add(session, row)
    principal = Principal(
        user_id=user.id, user_name=user.name, role=user.role, via="session", session_id=row.id, client=client
    )
    return principal, secret, csrf


def principal_from_session(session: Session, secret: str, client: str) -> tuple[Principal, str] | None:
    """The signed-in user of a session cookie and the session's CSRF token, or None."""
    if not secret.startswith(credentials.TOKEN_PREFIX) or len(secret) > 100:
        return None
    row = repository.session_by_digest(session, credentials.digest(secret))
    if row is None or row.expires_at <= utcnow():
        return None
    user = repository.get_user(session, row.user_id)
    if user is None or not user.active:
        return None
    principal = Principal(
        user_id=user.id, user_name=user.name, role=user.role, via="session", session_id=row.id, client=client
    )
    return principal, row.csrf_token


def logout(session: Session, session_id: int) -> None:
    row = session.get(BrowserSession, session_id)
    if row is not None:
        session.delete(row)
        session.flush()
