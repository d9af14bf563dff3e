"""Queries on runs: the atomic claim, the lease reaper's update, listings and rig utilisation."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from functools import lru_cache

from sqlalchemy import Integer, String, Update, bindparam, exists, func, or_, select, update
from sqlalchemy.orm import Session, aliased

from server.campaigns.models import Campaign
from server.db import UTCDateTime
from server.rigs.models import Rig
from server.runs.models import ACTIVE_STATES, Run

LEASE_EXPIRED_REASON = "lease expired (worker lost)"


def _is_postgres(session: Session) -> bool:
    return session.get_bind().dialect.name == "postgresql"


def rig_has_active_run(session: Session, rig_id: int) -> bool:
    return bool(
        session.execute(select(exists().where(Run.rig_id == rig_id, Run.state.in_(ACTIVE_STATES)))).scalar()
    )


def claim_next_run(
    session: Session, rig: Rig, *, worker_id: int, lease_token: str, now: datetime, lease_expires_at: datetime
) -> int | None:
    """Atomically turn the best claimable queued run of `rig` into `claimed`; its id, or None.

    One UPDATE ... WHERE id = (SELECT ... LIMIT 1) RETURNING statement; on PostgreSQL the inner
    SELECT takes FOR UPDATE SKIP LOCKED so concurrent claimers pick different rows, on SQLite
    the transaction already holds the database write lock (BEGIN IMMEDIATE). Order: priority
    (high first), then fair share (the campaign with the fewest runs in flight on this rig;
    stand-alone runs count as one group), then age. A udp rig serves one run at a time: its
    row is locked first so two claimers cannot both find it free.
    """
    postgres = _is_postgres(session)
    if rig.kind == "udp":
        if postgres:
            session.execute(select(Rig.id).where(Rig.id == rig.id).with_for_update())
        if rig_has_active_run(session, rig.id):
            return None
    params = {
        "p_rig_id": rig.id,
        "p_now": now,
        "p_worker_id": worker_id,
        "p_lease_token": lease_token,
        "p_lease_expires_at": lease_expires_at,
    }
    return session.execute(_claim_statement(postgres), params).scalar_one_or_none()


@lru_cache(maxsize=2)
def _claim_statement(postgres: bool) -> Update:
    """The claim UPDATE, built once per dialect (bound parameters p_rig_id, p_now, p_worker_id,
    p_lease_token, p_lease_expires_at); building it per call cost more than running it."""
    rig_id = bindparam("p_rig_id", type_=Integer())
    now = bindparam("p_now", type_=UTCDateTime())
    other = aliased(Run)
    in_flight = (
        select(func.count())
        .select_from(other)
        .where(
            other.rig_id == rig_id,
            other.state.in_(ACTIVE_STATES),
            other.campaign_id.is_not_distinct_from(Run.campaign_id),
        )
        .correlate(Run)
        .scalar_subquery()
    )
    campaign_active = exists().where(Campaign.id == Run.campaign_id, Campaign.state == "active")
    candidate = (
        select(Run.id)
        .where(
            Run.rig_id == rig_id,
            Run.state == "queued",
            or_(Run.not_before.is_(None), Run.not_before <= now),
            or_(Run.campaign_id.is_(None), campaign_active),
        )
        .order_by(Run.priority.desc(), in_flight.asc(), Run.created_at.asc(), Run.id.asc())
        .limit(1)
    )
    if postgres:
        candidate = candidate.with_for_update(skip_locked=True, of=Run)
    return (
        update(Run)
        .where(Run.id == candidate.scalar_subquery(), Run.state == "queued")
        .values(
            state="claimed",
            claimed_at=now,
            worker_id=bindparam("p_worker_id", type_=Integer()),
            lease_token=bindparam("p_lease_token", type_=String()),
            lease_expires_at=bindparam("p_lease_expires_at", type_=UTCDateTime()),
            heartbeat_at=now,
        )
        .returning(Run.id)
        .execution_options(synchronize_session=False)
    )


def interrupt_expired_leases(session: Session, now: datetime) -> list[int]:
    """Mark every claimed/running run whose lease has passed `interrupted`; their ids.

    One UPDATE ... RETURNING. On PostgreSQL the rows are picked FOR UPDATE SKIP LOCKED: when
    several reapers (server processes, claims) run at once each row goes to exactly one of
    them and none waits for (or deadlocks with) another.
    """
    return list(session.execute(_reap_statement(_is_postgres(session)), {"p_now": now}).scalars())


@lru_cache(maxsize=2)
def _reap_statement(postgres: bool) -> Update:
    now = bindparam("p_now", type_=UTCDateTime())
    expired = select(Run.id).where(Run.state.in_(ACTIVE_STATES), Run.lease_expires_at < now)
    if postgres:
        expired = expired.with_for_update(skip_locked=True)
    return (
        update(Run)
        .where(
            Run.id.in_(expired.scalar_subquery()), Run.state.in_(ACTIVE_STATES), Run.lease_expires_at < now
        )
        .values(
            state="interrupted", finished_at=now, terminal_reason=LEASE_EXPIRED_REASON, lease_expires_at=None
        )
        .returning(Run.id)
        .execution_options(synchronize_session=False)
    )


def extend_active_leases(session: Session, until: datetime) -> list[int]:
    """Give every claimed/running run a lease until at least `until`; the ids extended."""
    stmt = (
        update(Run)
        .where(
            Run.state.in_(ACTIVE_STATES), or_(Run.lease_expires_at.is_(None), Run.lease_expires_at < until)
        )
        .values(lease_expires_at=until)
        .returning(Run.id)
        .execution_options(synchronize_session=False)
    )
    return list(session.execute(stmt).scalars())


def get_run(session: Session, run_id: int, *, for_update: bool = False) -> Run | None:
    stmt = select(Run).where(Run.id == run_id).execution_options(populate_existing=True)
    if for_update and _is_postgres(session):
        stmt = stmt.with_for_update()
    return session.execute(stmt).scalar_one_or_none()


def list_runs(
    session: Session,
    *,
    state: str | None,
    rig_id: int | None,
    campaign_id: int | None,
    offset: int,
    limit: int,
) -> tuple[Sequence[Run], int]:
    conditions = []
    if state is not None:
        conditions.append(Run.state == state)
    if rig_id is not None:
        conditions.append(Run.rig_id == rig_id)
    if campaign_id is not None:
        conditions.append(Run.campaign_id == campaign_id)
    total = session.execute(select(func.count()).select_from(Run).where(*conditions)).scalar_one()
    rows = (
        session.execute(select(Run).where(*conditions).order_by(Run.id.desc()).offset(offset).limit(limit))
        .scalars()
        .all()
    )
    return rows, int(total)


def runs_of_campaign(session: Session, campaign_id: int) -> Sequence[Run]:
    return session.execute(select(Run).where(Run.campaign_id == campaign_id).order_by(Run.id)).scalars().all()


def active_runs_of_rig(session: Session, rig_id: int) -> Sequence[Run]:
    return (
        session.execute(
            select(Run).where(Run.rig_id == rig_id, Run.state.in_(ACTIVE_STATES)).order_by(Run.id)
        )
        .scalars()
        .all()
    )


def count_runs(session: Session, rig_id: int, state: str) -> int:
    return int(
        session.execute(
            select(func.count()).select_from(Run).where(Run.rig_id == rig_id, Run.state == state)
        ).scalar_one()
    )


def finished_run_spans(session: Session, rig_id: int) -> Sequence[tuple[datetime, datetime]]:
    """(started_at, finished_at) of every run on the rig that started and finished."""
    rows = session.execute(
        select(Run.started_at, Run.finished_at).where(
            Run.rig_id == rig_id, Run.started_at.is_not(None), Run.finished_at.is_not(None)
        )
    ).all()
    return [(r[0], r[1]) for r in rows if r[0] is not None and r[1] is not None]
