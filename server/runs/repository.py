"""Queries on runs: the atomic claim, the lease reaper's update, listings and rig utilisation."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from datetime import datetime
from functools import lru_cache
from typing import TYPE_CHECKING

from sqlalchemy import Integer, String, Update, bindparam, column, exists, func, or_, select, table, update
from sqlalchemy.orm import Session, aliased

from server.db import UTCDateTime
from server.kit import repository as kit
from server.kit.repository import is_postgres
from server.runs.models import ACTIVE_STATES, Run, RunResult

if TYPE_CHECKING:
    from server.rigs.models import Rig

LEASE_EXPIRED_REASON = "lease expired (worker lost)"

# The claim is one statement, so it reads a campaign's state itself (a paused campaign's runs
# are held); by table name, so runs do not import the campaigns domain that builds on them.
_campaigns = table("campaigns", column("id", Integer()), column("state", String()))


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
    row is locked first (by the caller: `rigs.service.lock_rig`) so two claimers cannot both find it free.
    """
    postgres = is_postgres(session)
    if rig.kind == "udp" and rig_has_active_run(session, rig.id):  # the caller locked the rig's row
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
    campaign_active = exists().where(_campaigns.c.id == Run.campaign_id, _campaigns.c.state == "active")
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
    return list(session.execute(_reap_statement(is_postgres(session)), {"p_now": now}).scalars())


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
    return kit.get(session, Run, run_id, for_update=for_update)


def list_runs(
    session: Session,
    *,
    state: str | None,
    rig_id: int | None,
    campaign_id: int | None,
    offset: int,
    limit: int,
) -> tuple[Sequence[Run], int]:
    stmt = select(Run)
    if state is not None:
        stmt = stmt.where(Run.state == state)
    if rig_id is not None:
        stmt = stmt.where(Run.rig_id == rig_id)
    if campaign_id is not None:
        stmt = stmt.where(Run.campaign_id == campaign_id)
    return kit.page(session, stmt, order_by=Run.id.desc(), offset=offset, limit=limit)


def add(session: Session, row: Run | RunResult) -> None:
    kit.add(session, row)


def result_of(session: Session, run_id: int) -> RunResult | None:
    return session.get(RunResult, run_id)


def with_result(session: Session, run_ids: Sequence[int]) -> set[int]:
    """Those of `run_ids` that have an accepted result."""
    if not run_ids:
        return set()
    return set(session.execute(select(RunResult.run_id).where(RunResult.run_id.in_(run_ids))).scalars())


def results_of(session: Session, run_ids: Sequence[int]) -> dict[int, RunResult]:
    if not run_ids:
        return {}
    rows = session.execute(select(RunResult).where(RunResult.run_id.in_(run_ids))).scalars()
    return {r.run_id: r for r in rows}


def completed_per_block(session: Session, campaign_id: int) -> Counter[int]:
    """Completed runs of a campaign per block id."""
    rows = session.execute(
        select(Run.block_id, func.count())
        .where(Run.campaign_id == campaign_id, Run.state == "completed")
        .group_by(Run.block_id)
    ).all()
    return Counter({int(block_id): int(n) for block_id, n in rows if block_id is not None})


def pending_run_of_campaign(session: Session, campaign_id: int) -> Run | None:
    """The campaign's oldest run that is queued, claimed or running."""
    return (
        session.execute(
            select(Run)
            .where(Run.campaign_id == campaign_id, Run.state.in_(("queued", *ACTIVE_STATES)))
            .order_by(Run.id)
            .limit(1)
        )
        .scalars()
        .first()
    )


def runs_of_campaign(session: Session, campaign_id: int) -> Sequence[Run]:
    return session.execute(select(Run).where(Run.campaign_id == campaign_id).order_by(Run.id)).scalars().all()


def active_run_ids_of_rigs(session: Session, rig_ids: Sequence[int]) -> dict[int, list[int]]:
    """Claimed or running runs of each rig, oldest first (rigs without any are absent)."""
    out: dict[int, list[int]] = {}
    if not rig_ids:
        return out
    rows = session.execute(
        select(Run.rig_id, Run.id)
        .where(Run.rig_id.in_(rig_ids), Run.state.in_(ACTIVE_STATES))
        .order_by(Run.rig_id, Run.id)
    ).all()
    for rig_id, run_id in rows:
        out.setdefault(rig_id, []).append(run_id)
    return out


def count_runs_of_rigs(
    session: Session, rig_ids: Sequence[int], states: Sequence[str]
) -> Counter[tuple[int, str]]:
    """How many runs of each rig are in each of `states`: one grouped query for a page of rigs."""
    counts: Counter[tuple[int, str]] = Counter()
    if not rig_ids:
        return counts
    rows = session.execute(
        select(Run.rig_id, Run.state, func.count())
        .where(Run.rig_id.in_(rig_ids), Run.state.in_(states))
        .group_by(Run.rig_id, Run.state)
    ).all()
    for rig_id, state, n in rows:
        counts[(rig_id, state)] = int(n)
    return counts


def run_seconds_of_rigs(session: Session, rig_ids: Sequence[int]) -> dict[int, float]:
    """Sum of started -> finished over each rig's runs that started and finished [s]."""
    out: dict[int, float] = {}
    if not rig_ids:
        return out
    rows = session.execute(
        select(Run.rig_id, Run.started_at, Run.finished_at).where(
            Run.rig_id.in_(rig_ids), Run.started_at.is_not(None), Run.finished_at.is_not(None)
        )
    ).all()
    for rig_id, started, finished in rows:
        if started is not None and finished is not None:
            out[rig_id] = out.get(rig_id, 0.0) + (finished - started).total_seconds()
    return out


def states_of(session: Session, run_ids: Sequence[int]) -> dict[int, str]:
    if not run_ids:
        return {}
    rows = session.execute(select(Run.id, Run.state).where(Run.id.in_(list(run_ids)))).all()
    return {int(run_id): str(state) for run_id, state in rows}
