"""Queries of the workers domain (registered worker processes)."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.kit import repository as kit
from server.workers.models import Worker


def get(session: Session, worker_id: int) -> Worker | None:
    return kit.get(session, Worker, worker_id)


def add(session: Session, worker: Worker) -> Worker:
    return kit.add(session, worker)


def seen_since(session: Session, rig_ids: Sequence[int], since: datetime) -> dict[int, int]:
    """How many workers of each rig were seen at or after `since` (rigs with none are absent)."""
    if not rig_ids:
        return {}
    stmt = (
        select(Worker.rig_id, func.count())
        .where(Worker.rig_id.in_(rig_ids), Worker.last_seen_at >= since)
        .group_by(Worker.rig_id)
    )
    return {rig_id: int(n) for rig_id, n in session.execute(stmt).all()}
