"""Queries of the rigs domain."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import select
from sqlalchemy.orm import Session

from server.kit import repository as kit
from server.rigs.models import Rig, RigLimitVersion


def get(session: Session, rig_id: int, *, for_update: bool = False) -> Rig | None:
    return kit.get(session, Rig, rig_id, for_update=for_update)


def by_name(session: Session, name: str) -> Rig | None:
    return session.execute(select(Rig).where(Rig.name == name)).scalar_one_or_none()


def name_taken(session: Session, name: str, exclude_id: int | None = None) -> bool:
    stmt = select(Rig.id).where(Rig.name == name)
    if exclude_id is not None:
        stmt = stmt.where(Rig.id != exclude_id)
    return session.execute(stmt).first() is not None


def page(session: Session, *, kind: str | None, offset: int, limit: int) -> tuple[Sequence[Rig], int]:
    stmt = select(Rig)
    if kind:
        stmt = stmt.where(Rig.kind == kind)
    return kit.page(session, stmt, order_by=Rig.id, offset=offset, limit=limit)


def add_limit_version(session: Session, row: RigLimitVersion) -> None:
    session.add(row)
    session.flush()


def limit_version(session: Session, rig_id: int, version: int) -> RigLimitVersion | None:
    stmt = select(RigLimitVersion).where(RigLimitVersion.rig_id == rig_id, RigLimitVersion.version == version)
    return session.execute(stmt).scalar_one_or_none()


def current_limit_versions(session: Session, rigs: Sequence[Rig]) -> dict[int, RigLimitVersion]:
    """The current limits version of each rig, by rig id (one query for a page of rigs)."""
    if not rigs:
        return {}
    wanted = {(rig.id, rig.limits_version) for rig in rigs}
    stmt = select(RigLimitVersion).where(RigLimitVersion.rig_id.in_({rig_id for rig_id, _ in wanted}))
    stmt = stmt.where(RigLimitVersion.version.in_({version for _, version in wanted}))
    return {row.rig_id: row for row in session.execute(stmt).scalars() if (row.rig_id, row.version) in wanted}


def limit_versions(session: Session, rig_id: int) -> Sequence[RigLimitVersion]:
    stmt = (
        select(RigLimitVersion)
        .where(RigLimitVersion.rig_id == rig_id)
        .order_by(RigLimitVersion.version.desc())
    )
    return session.execute(stmt).scalars().all()
