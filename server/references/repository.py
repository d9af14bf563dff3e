"""Queries of the references domain (table rig_references)."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import or_, select
from sqlalchemy.orm import Session, undefer

from server.kit import repository as kit
from server.references.models import RigReference


def get(session: Session, reference_id: int, *, with_samples: bool = False) -> RigReference | None:
    return kit.get(
        session,
        RigReference,
        reference_id,
        options=[undefer(RigReference.samples_npz)] if with_samples else [],
    )


def page(
    session: Session, *, offset: int, limit: int, fit_id: int | None = None, kind: str | None = None
) -> tuple[Sequence[RigReference], int]:
    stmt = select(RigReference)
    if fit_id is not None:
        stmt = stmt.where(or_(RigReference.front_fit_id == fit_id, RigReference.rear_fit_id == fit_id))
    if kind is not None:
        stmt = stmt.where(RigReference.kind == kind)
    return kit.page(session, stmt, order_by=RigReference.id.desc(), offset=offset, limit=limit)


def add(session: Session, reference: RigReference) -> RigReference:
    return kit.add(session, reference)


def delete(session: Session, reference: RigReference) -> None:
    kit.delete(session, reference)
