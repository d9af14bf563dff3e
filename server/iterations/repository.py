"""Queries of the drive-iterations domain (tables drive_iterations, drive_iteration_steps)."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import select
from sqlalchemy.orm import Session, undefer

from server.iterations.models import DriveIteration, DriveIterationStep
from server.kit import repository as kit


def get(
    session: Session, iteration_id: int, *, for_update: bool = False, with_arrays: bool = False
) -> DriveIteration | None:
    options = [undefer(DriveIteration.target_npz), undefer(DriveIteration.frf_npz)] if with_arrays else []
    return kit.get(session, DriveIteration, iteration_id, for_update=for_update, options=options)


def page(
    session: Session, *, offset: int, limit: int, rig_id: int | None = None, state: str | None = None
) -> tuple[Sequence[DriveIteration], int]:
    stmt = select(DriveIteration)
    if rig_id is not None:
        stmt = stmt.where(DriveIteration.rig_id == rig_id)
    if state is not None:
        stmt = stmt.where(DriveIteration.state == state)
    return kit.page(session, stmt, order_by=DriveIteration.id.desc(), offset=offset, limit=limit)


def add(session: Session, row: DriveIteration) -> DriveIteration:
    return kit.add(session, row)


def steps_of(
    session: Session, iteration_id: int, *, with_arrays: bool = False
) -> Sequence[DriveIterationStep]:
    stmt = select(DriveIterationStep).where(DriveIterationStep.iteration_id == iteration_id)
    if with_arrays:
        stmt = stmt.options(undefer(DriveIterationStep.drive_npz), undefer(DriveIterationStep.response_npz))
    return session.scalars(stmt.order_by(DriveIterationStep.position)).all()


def steps_of_many(session: Session, iteration_ids: Sequence[int]) -> Sequence[DriveIterationStep]:
    if not iteration_ids:
        return []
    stmt = select(DriveIterationStep).where(DriveIterationStep.iteration_id.in_(iteration_ids))
    return session.scalars(stmt.order_by(DriveIterationStep.position)).all()


def step_of_run(session: Session, run_id: int) -> DriveIterationStep | None:
    stmt = select(DriveIterationStep).where(DriveIterationStep.run_id == run_id)
    return session.scalars(stmt.limit(1)).first()
