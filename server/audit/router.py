"""HTTP route of the audit log (admins): newest first, filtered by action, record or user."""

from __future__ import annotations

from fastapi import APIRouter, Query

from server.audit import service
from server.audit.schemas import AuditList
from server.auth.deps import AdminDep
from server.db import SessionDep
from server.ids import DbIdFilter, PageDep

router = APIRouter(tags=["audit"], dependencies=[AdminDep])


@router.get("/audit", response_model=AuditList)
def list_audit(
    session: SessionDep,
    page: PageDep,
    action: str | None = Query(
        default=None, max_length=60, pattern=r"^[a-z_.]+$", description='"run" or "run.abort"'
    ),
    target_type: str | None = Query(default=None, max_length=40, pattern=r"^[a-z_]+$"),
    target_id: DbIdFilter = None,
    user_id: DbIdFilter = None,
) -> AuditList:
    """Who did what to which record, from where: uploads, deletes, runs started and aborted, limit
    and rig changes, users and tokens, sign-ins, the worker protocol's register/claim/start/result."""
    return service.list_events(
        session,
        offset=page.offset,
        limit=page.limit,
        action=action,
        target_type=target_type,
        target_id=target_id,
        user_id=user_id,
    )
