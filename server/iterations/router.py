"""HTTP routes of drive iterations (thin): create, list, read, FRF, abort."""

from __future__ import annotations

from fastapi import APIRouter

from server.audit import service as audit
from server.auth.deps import Engineer, Viewer, ViewerDep
from server.db import SessionDep
from server.ids import DbId, DbIdFilter, PageDep
from server.iterations import service
from server.iterations.schemas import FrfRead, IterationCreate, IterationList, IterationRead, IterationState

router = APIRouter(prefix="/iterations", tags=["iterations"], dependencies=[ViewerDep])


@router.post("", status_code=201, response_model=IterationRead)
def create_iteration(body: IterationCreate, actor: Engineer, session: SessionDep) -> IterationRead:
    """Start a drive iteration: the target (recording channels mapped to the rig's response channels,
    in m/s^2), the rig, the controller, the settings. Its runs (probe, identification, drives) are
    queued one after the other and played by the rig's worker; poll it. 422 with the reason for a
    target or rig it cannot iterate on; a physical rig needs an operator (403)."""
    row = service.create(session, body, actor)
    detail = {"rig_id": row.rig_id, "recording_id": row.recording_id, "channels": row.channels}
    audit.record(session, actor, "iteration.create", "iteration", row.id, detail)
    return row


@router.get("", response_model=IterationList)
def list_iterations(
    session: SessionDep, page: PageDep, state: IterationState | None = None, rig_id: DbIdFilter = None
) -> IterationList:
    """Newest first, without the steps (read one for those)."""
    return service.list_iterations(session, offset=page.offset, limit=page.limit, rig_id=rig_id, state=state)


@router.get("/{iteration_id}", response_model=IterationRead)
def read_iteration(iteration_id: DbId, session: SessionDep) -> IterationRead:
    """State, progress, steps (runs, references, scores per channel), convergence series, outcome."""
    return service.read(session, iteration_id)


@router.get("/{iteration_id}/frf", response_model=FrfRead)
def read_frf(iteration_id: DbId, session: SessionDep) -> FrfRead:
    """The current FRF estimate (magnitude (m/s^2)/m, phase deg, coherence, per response and drive,
    frequencies in Hz); 409 before the identification run is analysed."""
    return service.frf(session, iteration_id)


@router.post("/{iteration_id}/abort", response_model=IterationRead)
def abort_iteration(iteration_id: DbId, actor: Viewer, session: SessionDep) -> IterationRead:
    """Stop it: its queued or playing run is aborted. Anyone signed in may abort: stopping is always allowed."""
    row = service.abort(session, iteration_id, actor)
    audit.record(session, actor, "iteration.abort", "iteration", iteration_id, {"state": row.state})
    return row
