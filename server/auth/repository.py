"""All queries of access control."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from server.auth.models import ApiToken, BrowserSession, User


def user_by_name(session: Session, name: str) -> User | None:
    return session.scalar(select(User).where(User.name == name))


def get_user(session: Session, user_id: int) -> User | None:
    return session.get(User, user_id)


def count_users(session: Session) -> int:
    return int(session.scalar(select(func.count()).select_from(User)) or 0)


def list_users(session: Session, offset: int, limit: int) -> tuple[list[User], int]:
    total = int(session.scalar(select(func.count()).select_from(User)) or 0)
    rows = session.scalars(select(User).order_by(User.id).offset(offset).limit(limit)).all()
    return list(rows), total


def token_by_digest(session: Session, token_hash: str) -> ApiToken | None:
    return session.scalar(select(ApiToken).where(ApiToken.token_hash == token_hash))


def get_token(session: Session, token_id: int) -> ApiToken | None:
    return session.get(ApiToken, token_id)


def list_tokens(
    session: Session, offset: int, limit: int, user_id: int | None = None
) -> tuple[list[ApiToken], int]:
    query = select(ApiToken)
    if user_id is not None:
        query = query.where(ApiToken.user_id == user_id)
    total = int(session.scalar(select(func.count()).select_from(query.subquery())) or 0)
    rows = session.scalars(query.order_by(ApiToken.id.desc()).offset(offset).limit(limit)).all()
    return list(rows), total


def session_by_digest(session: Session, token_hash: str) -> BrowserSession | None:
    return session.scalar(select(BrowserSession).where(BrowserSession.token_hash == token_hash))


def delete_sessions_of(session: Session, user_id: int) -> None:
    session.execute(delete(BrowserSession).where(BrowserSession.user_id == user_id))


def delete_expired_sessions(session: Session, now: datetime) -> None:
    session.execute(delete(BrowserSession).where(BrowserSession.expires_at < now))


def add(session: Session, row: object) -> None:
    session.add(row)
    session.flush()
