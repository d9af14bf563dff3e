"""Recording and reading the audit log. `record` writes in the caller's transaction, so an action
and its audit row commit (or roll back) together."""

from __future__ import annotations

from typing import Any

from fastapi import Request
from sqlalchemy.orm import Session

from roadlab_core.json_safe import json_safe
from server.audit import repository
from server.audit.models import AuditEvent
from server.audit.schemas import AuditEventRead, AuditList
from server.auth.principal import Principal
from server.db import utcnow

MAX_DETAIL_CHARS = 4000  # an audit row names what changed; it does not copy uploads


def record(
    session: Session,
    actor: Principal | None,
    action: str,
    target_type: str | None = None,
    target_id: int | None = None,
    detail: dict[str, Any] | None = None,
    *,
    client: str | None = None,
) -> None:
    """Append one event: `action` like "run.abort", the record acted on, a small JSON detail."""
    safe = json_safe(detail or {})
    if len(repr(safe)) > MAX_DETAIL_CHARS:
        safe = {"truncated": repr(safe)[:MAX_DETAIL_CHARS]}
    repository.add(
        session,
        AuditEvent(
            at=utcnow(),
            actor=actor.label if actor else "anonymous",
            user_id=actor.user_id if actor else None,
            role=actor.role if actor else None,
            client=(client if client is not None else actor.client if actor else "")[:100],
            action=action,
            target_type=target_type,
            target_id=target_id,
            detail=safe,
        ),
    )


def actor_of(request: Request) -> Principal | None:
    """The caller `server.auth.deps.authenticate` found for this request (None: anonymous)."""
    return getattr(request.state, "principal", None)


def record_request(
    session: Session,
    request: Request,
    action: str,
    target_type: str | None = None,
    target_id: int | None = None,
    detail: dict[str, Any] | None = None,
) -> None:
    """`record` for the caller of `request`, from its client address."""
    client = request.client.host if request.client else ""
    record(session, actor_of(request), action, target_type, target_id, detail, client=client)


def to_read(event: AuditEvent) -> AuditEventRead:
    return AuditEventRead.model_validate(event, from_attributes=True)


def list_events(session: Session, *, offset: int, limit: int, **filters: Any) -> AuditList:
    rows, total = repository.list_events(session, offset=offset, limit=limit, **filters)
    return AuditList(items=[to_read(e) for e in rows], total=total, offset=offset, limit=limit)
