"""HTTP routes of runs for people and scripts: create, list, read, abort."""

from __future__ import annotations

from fastapi import APIRouter

from server.audit import service as audit
from server.auth.deps import Engineer, Viewer, ViewerDep
from server.db import SessionDep
from server.ids import DbId, DbIdFilter, PageDep
from server.runs import service
from server.runs.schemas import RunCreate, RunList, RunRead, RunState

router = APIRouter(prefix="/runs", tags=["runs"], dependencies=[ViewerDep])


@router.post("", status_code=201, response_model=RunRead)
def create_run(body: RunCreate, actor: Engineer, session: SessionDep) -> RunRead:
    """Queue a run; 422 with the reason when the reference does not fit the rig's envelope.
    Engineers queue runs on simulated rigs; a physical (udp) rig needs an operator (403)."""
    run = service.create(session, body, actor)
    detail = {
        "rig_id": run.rig_id,
        "reference_id": run.reference_id,
        "limits_version": run.traceability.limits_version,
    }
    audit.record(session, actor, "run.create", "run", run.id, detail)
    return run


@router.get("", response_model=RunList)
def list_runs(
    session: SessionDep,
    page: PageDep,
    state: RunState | None = None,
    rig_id: DbIdFilter = None,
    campaign_id: DbIdFilter = None,
) -> RunList:
    return service.list_runs(
        session, state=state, rig_id=rig_id, campaign_id=campaign_id, offset=page.offset, limit=page.limit
    )


@router.get("/{run_id}", response_model=RunRead)
def read_run(run_id: DbId, session: SessionDep) -> RunRead:
    return service.read_run(session, run_id)


@router.post("/{run_id}/abort", response_model=RunRead)
def abort_run(run_id: DbId, actor: Viewer, session: SessionDep) -> RunRead:
    """Queued: aborted now. Claimed/running: the worker sees abort_requested, fades out, ends `aborted`.
    Anyone signed in may abort: stopping is always allowed."""
    run = service.abort(session, run_id)
    audit.record(session, actor, "run.abort", "run", run_id, {"state": run.state})
    return run
