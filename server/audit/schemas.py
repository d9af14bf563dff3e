"""Pydantic schemas of the audit log."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel


class AuditEventRead(BaseModel):
    id: int
    at: datetime
    actor: str
    user_id: int | None
    role: str | None
    client: str
    action: str
    target_type: str | None
    target_id: int | None
    detail: dict[str, Any]


class AuditList(BaseModel):
    items: list[AuditEventRead]
    total: int
    offset: int
    limit: int
