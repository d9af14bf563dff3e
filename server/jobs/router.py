"""REST endpoints of background jobs (thin): list, read (poll), cancel."""

from __future__ import annotations

from fastapi import APIRouter

from server.auth.deps import EngineerDep, ViewerDep
from server.db import SessionDep
from server.ids import DbId, PageDep
from server.jobs import service
from server.jobs.schemas import JobList, JobRead, JobState

router = APIRouter(tags=["jobs"], dependencies=[ViewerDep])


@router.get("/jobs", response_model=JobList)
def list_jobs(session: SessionDep, page: PageDep, state: JobState | None = None) -> JobList:
    """Newest first."""
    return service.list_jobs(session, offset=page.offset, limit=page.limit, state=state)


@router.get("/jobs/{job_id}", response_model=JobRead)
def read_job(job_id: DbId, session: SessionDep) -> JobRead:
    """State, progress (0..1), eta_s, message; on success `result` = {id, url} of the new record,
    on failure `error` = {status_code, detail} as the synchronous call would have answered."""
    return service.to_read(service.get_job(session, job_id))


@router.post("/jobs/{job_id}/cancel", dependencies=[EngineerDep], response_model=JobRead)
def cancel_job(job_id: DbId, session: SessionDep) -> JobRead:
    """Queued: cancelled at once. Running: its process is killed, nothing is stored. 409 if it ended."""
    return service.to_read(service.cancel(session, job_id))
