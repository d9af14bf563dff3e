"""Queries of the fits domain."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import select
from sqlalchemy.orm import Session

from server.fits.models import Fit
from server.kit import repository as kit


def get(session: Session, fit_id: int) -> Fit | None:
    return kit.get(session, Fit, fit_id)


def page(
    session: Session, recording_id: int, *, offset: int, limit: int, channel: str | None = None
) -> tuple[Sequence[Fit], int]:
    stmt = select(Fit).where(Fit.recording_id == recording_id)
    if channel is not None:
        stmt = stmt.where(Fit.channel_name == channel)
    return kit.page(session, stmt, order_by=Fit.id.desc(), offset=offset, limit=limit)


def add(session: Session, fit: Fit) -> Fit:
    return kit.add(session, fit)


def delete(session: Session, fit: Fit) -> None:
    kit.delete(session, fit)


def of_channel(session: Session, recording_id: int, channel_name: str) -> Sequence[Fit]:
    return session.scalars(
        select(Fit).where(Fit.recording_id == recording_id, Fit.channel_name == channel_name)
    ).all()
