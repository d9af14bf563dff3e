"""Queries of the fits domain."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.fits.models import Fit


def get(session: Session, fit_id: int) -> Fit | None:
    return session.get(Fit, fit_id)


def page(
    session: Session, recording_id: int, *, offset: int, limit: int, channel: str | None = None
) -> tuple[Sequence[Fit], int]:
    stmt = select(Fit).where(Fit.recording_id == recording_id)
    if channel is not None:
        stmt = stmt.where(Fit.channel_name == channel)
    total = session.scalar(select(func.count()).select_from(stmt.subquery())) or 0
    rows = session.scalars(stmt.order_by(Fit.id.desc()).offset(offset).limit(limit)).all()
    return rows, int(total)


def add(session: Session, fit: Fit) -> Fit:
    session.add(fit)
    session.flush()
    return fit


def delete(session: Session, fit: Fit) -> None:
    session.delete(fit)
    session.flush()
