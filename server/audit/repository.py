"""Queries of the audit log."""

from __future__ import annotations

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.audit.models import AuditEvent


def add(session: Session, event: AuditEvent) -> None:
    session.add(event)
    session.flush()


def list_events(
    session: Session,
    *,
    offset: int,
    limit: int,
    action: str | None = None,
    target_type: str | None = None,
    target_id: int | None = None,
    user_id: int | None = None,
) -> tuple[list[AuditEvent], int]:
    query = select(AuditEvent)
    if action is not None:
        # "run" matches run.create, run.abort, ...; "run.abort" only itself
        query = query.where((AuditEvent.action == action) | AuditEvent.action.startswith(action + "."))
    if target_type is not None:
        query = query.where(AuditEvent.target_type == target_type)
    if target_id is not None:
        query = query.where(AuditEvent.target_id == target_id)
    if user_id is not None:
        query = query.where(AuditEvent.user_id == user_id)
    total = int(session.scalar(select(func.count()).select_from(query.subquery())) or 0)
    rows = session.scalars(query.order_by(AuditEvent.id.desc()).offset(offset).limit(limit)).all()
    return list(rows), total
