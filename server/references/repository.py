"""Queries of the references domain (table rig_references)."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import func, or_, select
from sqlalchemy.orm import Session, undefer

from server.references.models import RigReference


def get(session: Session, reference_id: int, *, with_samples: bool = False) -> RigReference | None:
    stmt = select(RigReference).where(RigReference.id == reference_id)
    if with_samples:
        stmt = stmt.options(undefer(RigReference.samples_npz))
    return session.scalars(stmt).one_or_none()


def page(
    session: Session, *, offset: int, limit: int, fit_id: int | None = None, kind: str | None = None
) -> tuple[Sequence[RigReference], int]:
    stmt = select(RigReference)
    if fit_id is not None:
        stmt = stmt.where(or_(RigReference.front_fit_id == fit_id, RigReference.rear_fit_id == fit_id))
    if kind is not None:
        stmt = stmt.where(RigReference.kind == kind)
    total = session.scalar(select(func.count()).select_from(stmt.subquery())) or 0
    rows = session.scalars(stmt.order_by(RigReference.id.desc()).offset(offset).limit(limit)).all()
    return rows, int(total)


def add(session: Session, reference: RigReference) -> RigReference:
    session.add(reference)
    session.flush()
    return reference


def delete(session: Session, reference: RigReference) -> None:
    session.delete(reference)
    session.flush()
