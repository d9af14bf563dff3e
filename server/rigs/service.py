"""Rig logic: create, update, read with utilisation (busy/idle, current run, run hours)."""

from __future__ import annotations

from datetime import timedelta

from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from server.db import utcnow
from server.errors import BadInput, Conflict, NotFound
from server.rigs.models import Rig
from server.rigs.schemas import (
    RigCreate,
    RigGeometry,
    RigLimits,
    RigList,
    RigRead,
    RigUpdate,
    RigUtilisation,
    check_envelope,
)
from server.runs import repository as run_repository

RECENT_WORKER_S = 60.0  # a worker seen within this time counts as present [s]


def _name_taken(session: Session, name: str, exclude_id: int | None = None) -> bool:
    stmt = select(Rig.id).where(Rig.name == name)
    if exclude_id is not None:
        stmt = stmt.where(Rig.id != exclude_id)
    return session.execute(stmt).first() is not None


def create_rig(session: Session, body: RigCreate) -> Rig:
    if _name_taken(session, body.name):
        raise Conflict(f"a rig named {body.name!r} already exists")
    now = utcnow()
    rig = Rig(
        name=body.name,
        kind=body.kind,
        description=body.description,
        geometry=body.geometry.model_dump(),
        limits=body.limits.model_dump(exclude_none=True),
        plant=body.plant,
        imperfections=body.imperfections,
        link_address=body.link_address,
        created_at=now,
        updated_at=now,
    )
    session.add(rig)
    try:
        with session.begin_nested():
            session.flush()
    except IntegrityError:  # a concurrent request took the name between the check and the insert
        raise Conflict(f"a rig named {body.name!r} already exists") from None
    return rig


def get_rig(session: Session, rig_id: int) -> Rig:
    rig = session.get(Rig, rig_id)
    if rig is None:
        raise NotFound(f"rig {rig_id} not found")
    return rig


def update_rig(session: Session, rig_id: int, body: RigUpdate) -> Rig:
    """Change a rig. Runs keep the limits they were created with; queued ones are not re-checked."""
    rig = get_rig(session, rig_id)
    changes = body.model_dump(exclude_unset=True)
    if "name" in changes:
        name = (changes["name"] or "").strip()
        if not name:
            raise BadInput("name must not be blank")
        if _name_taken(session, name, exclude_id=rig.id):
            raise Conflict(f"a rig named {name!r} already exists")
        rig.name = name
    if "description" in changes:
        rig.description = changes["description"] or ""
    geometry = body.geometry or RigGeometry(**rig.geometry)
    limits = body.limits or RigLimits(**rig.limits)
    try:
        check_envelope(geometry, limits)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    rig.geometry = geometry.model_dump()
    rig.limits = limits.model_dump(exclude_none=True)
    if rig.kind == "sim":
        if "link_address" in changes and changes["link_address"]:
            raise BadInput("link_address applies to udp rigs only")
        if "plant" in changes:
            rig.plant = dict(body.plant or {})
        if "imperfections" in changes:
            rig.imperfections = dict(body.imperfections or {})
    else:
        if ("plant" in changes and body.plant) or ("imperfections" in changes and body.imperfections):
            raise BadInput("plant and imperfections apply to sim rigs only")
        if "link_address" in changes:
            if not body.link_address:
                raise BadInput("a udp rig needs link_address (host:port)")
            rig.link_address = body.link_address
    rig.updated_at = utcnow()
    try:
        session.flush()
    except IntegrityError:
        raise Conflict(f"a rig named {rig.name!r} already exists") from None
    return rig


def utilisation(session: Session, rig: Rig) -> RigUtilisation:
    from server.workers.models import Worker

    active = run_repository.active_runs_of_rig(session, rig.id)
    spans = run_repository.finished_run_spans(session, rig.id)
    seen_after = utcnow() - timedelta(seconds=RECENT_WORKER_S)
    workers = session.execute(
        select(func.count())
        .select_from(Worker)
        .where(Worker.rig_id == rig.id, Worker.last_seen_at >= seen_after)
    ).scalar_one()
    return RigUtilisation(
        busy=bool(active),
        current_run_id=active[0].id if active else None,
        active_run_ids=[r.id for r in active],
        queued_runs=run_repository.count_runs(session, rig.id, "queued"),
        workers_seen_recently=int(workers),
        completed_runs=run_repository.count_runs(session, rig.id, "completed"),
        run_hours=sum((end - start).total_seconds() for start, end in spans) / 3600.0,
    )


def to_read(session: Session, rig: Rig, *, with_utilisation: bool = True) -> RigRead:
    return RigRead(
        id=rig.id,
        name=rig.name,
        kind=rig.kind,  # type: ignore[arg-type]
        description=rig.description,
        geometry=RigGeometry(**rig.geometry),
        limits=RigLimits(**rig.limits),
        plant=rig.plant,
        imperfections=rig.imperfections,
        link_address=rig.link_address,
        created_at=rig.created_at,
        updated_at=rig.updated_at,
        utilisation=utilisation(session, rig) if with_utilisation else None,
    )


def list_rigs(session: Session, *, kind: str | None, offset: int, limit: int) -> RigList:
    conditions = [Rig.kind == kind] if kind else []
    total = session.execute(select(func.count()).select_from(Rig).where(*conditions)).scalar_one()
    rows = session.execute(
        select(Rig).where(*conditions).order_by(Rig.id).offset(offset).limit(limit)
    ).scalars()
    return RigList(items=[to_read(session, r) for r in rows], total=int(total), offset=offset, limit=limit)
