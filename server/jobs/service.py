"""Queue, read, cancel and await background jobs; `run_as_job` is what an endpoint calls.

An endpoint that does heavy work queues a job and, unless the client asked for an asynchronous
answer (`?async=true` or `Prefer: respond-async`), waits for it up to ROADLAB_JOB_INLINE_WAIT_S
without holding a thread, a connection or a lock: then it answers exactly as the synchronous
endpoint did (the record with 201, or the error's status and detail). Past the wait, or when asked,
it answers 202 with the job (Location: /api/jobs/{id}); poll that until it ends.
"""

from __future__ import annotations

import asyncio
import shutil
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

from fastapi import Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.audit import service as audit
from server.auth.principal import Principal
from server.config import get_settings
from server.db import new_session, utcnow
from server.errors import Conflict, DomainError, NotFound
from server.jobs.models import TERMINAL_STATES, Job
from server.jobs.runner import runner
from server.jobs.schemas import JobError, JobList, JobRead


def to_read(job: Job) -> JobRead:
    eta: float | None = None
    if job.state == "running" and job.started_at is not None and 0 < job.progress < 1:
        elapsed = (utcnow() - job.started_at).total_seconds()
        eta = max(elapsed * (1 - job.progress) / job.progress, 0.0)
    elif job.state in TERMINAL_STATES:
        eta = 0.0
    return JobRead(
        id=job.id,
        kind=job.kind,
        state=job.state,  # type: ignore[arg-type]
        progress=job.progress,
        eta_s=eta,
        message=job.message,
        result=job.result,
        error=JobError(**job.error) if job.error else None,
        attempts=job.attempts,
        url=f"/api/jobs/{job.id}",
        created_at=job.created_at,
        started_at=job.started_at,
        finished_at=job.finished_at,
    )


def submit(
    kind: str,
    params: dict[str, Any],
    *,
    input_bytes: bytes | None = None,
    input_file: BinaryIO | None = None,
    created_by: str | None = None,
    actor: Principal | None = None,
) -> Job:
    """Queue a job (its own short transaction) and wake the runner. Its input (bytes, or a file
    object copied from its start) is kept in `<data_dir>/jobs/` until the job ends."""
    input_path = None
    if input_bytes is not None or input_file is not None:
        spool = get_settings().data_dir / "jobs"
        spool.mkdir(parents=True, exist_ok=True)
        path = spool / f"{uuid.uuid4().hex}.bin"
        if input_file is not None:
            input_file.seek(0)
            with open(path, "wb") as out:
                shutil.copyfileobj(input_file, out, 1 << 20)
        else:
            assert input_bytes is not None
            path.write_bytes(input_bytes)
        input_path = str(path.resolve())
    with new_session() as session:
        job = queue_in(session, kind, params, created_by=created_by, input_path=input_path)
        if actor is not None:  # uploads (reference tables), fits and references start as jobs
            size = Path(input_path).stat().st_size if input_path else 0
            detail = {"kind": kind, "filename": params.get("filename"), "bytes": size}
            audit.record(session, actor, "job.submit", "job", job.id, detail)
        session.commit()
    runner().wake()
    return job


def queue_in(
    session: Session,
    kind: str,
    params: dict[str, Any],
    *,
    created_by: str | None = None,
    input_path: str | None = None,
) -> Job:
    """Queue a job inside the caller's transaction (flushed, not committed): it runs once that commits
    (the dispatcher looks every POLL_S; `wake` after the commit is quicker). For work that follows a
    change in the same transaction, e.g. the next step of a drive iteration after a run's result."""
    job = Job(
        kind=kind,
        state="queued",
        progress=0.0,
        message="queued",
        params=params,
        input_path=input_path,
        attempts=0,
        cancel_requested=False,
        created_by=created_by,
        created_at=utcnow(),
    )
    session.add(job)
    session.flush()
    return job


def get_job(session: Session, job_id: int) -> Job:
    job = session.get(Job, job_id)
    if job is None:
        raise NotFound(f"job {job_id} not found")
    return job


def list_jobs(session: Session, *, offset: int, limit: int, state: str | None = None) -> JobList:
    query = select(Job)
    if state is not None:
        query = query.where(Job.state == state)
    total = session.scalar(select(func.count()).select_from(query.subquery())) or 0
    rows = session.scalars(query.order_by(Job.id.desc()).offset(offset).limit(limit)).all()
    return JobList(items=[to_read(j) for j in rows], total=total, offset=offset, limit=limit)


def cancel(session: Session, job_id: int) -> Job:
    """A queued job ends cancelled at once; a running one is killed by its supervisor (nothing is
    stored). Cancelling a cancelled job is a no-op; a finished one is 409."""
    job = get_job(session, job_id)
    if job.state == "cancelled":
        return job
    if job.state in TERMINAL_STATES:
        raise Conflict(f"job {job_id} already {job.state}")
    job.cancel_requested = True
    if job.state == "queued":
        job.state, job.message, job.finished_at = "cancelled", "cancelled", utcnow()
        job.error = {"status_code": 409, "detail": "cancelled"}
    session.flush()
    runner().request_cancel(job_id)
    return job


def _read(job_id: int) -> Job:
    with new_session(read_only=True) as session:
        return get_job(session, job_id)


async def wait_for(job_id: int, timeout_s: float) -> Job:
    """The job once it ended, or as it is when `timeout_s` passed (no thread is held while waiting)."""
    deadline = time.monotonic() + timeout_s
    delay = 0.02
    while True:
        job = await run_in_threadpool(_read, job_id)
        if job.state in TERMINAL_STATES or time.monotonic() >= deadline:
            return job
        await asyncio.sleep(min(delay, max(deadline - time.monotonic(), 0.0)))
        delay = min(delay * 1.5, 0.25)


def wants_async(request: Request) -> bool:
    prefer = request.headers.get("prefer", "").lower()
    return request.query_params.get("async", "").lower() in ("true", "1") or "respond-async" in prefer


def accepted(job: Job) -> JSONResponse:
    body = to_read(job).model_dump(mode="json")
    return JSONResponse(status_code=202, content=body, headers={"Location": f"/api/jobs/{job.id}"})


# A job failed for one of these reasons: the client asked for too much; a 422 says so.
_CLIENT_LIMITS = {504: 422, 507: 422, 499: 409}


async def run_as_job(
    request: Request,
    kind: str,
    params: dict[str, Any],
    read: Callable[[Session, int], Any],
    *,
    input_bytes: bytes | None = None,
    input_file: BinaryIO | None = None,
    precheck: Callable[[Session], None] | None = None,
) -> Any:
    """Queue `kind`; answer like the synchronous endpoint (read(session, new_id)) or 202 + job.

    `precheck` (a read-only session) raises the cheap refusals (404, 422) at once, without a job."""
    if precheck is not None:

        def check() -> None:
            with new_session(read_only=True) as session:
                precheck(session)

        await run_in_threadpool(check)
    actor = audit.actor_of(request)
    job = await run_in_threadpool(
        lambda: submit(
            kind,
            params,
            input_bytes=input_bytes,
            input_file=input_file,
            created_by=actor.label if actor else None,
            actor=actor,
        )
    )
    if wants_async(request):
        return accepted(job)
    job = await wait_for(job.id, get_settings().job_inline_wait_s)
    if job.state == "succeeded":
        assert job.result is not None
        if "preview" in job.result:  # a task that stored no record: its result is the answer
            return job.result["preview"]
        new_id = int(job.result["id"])

        def read_result() -> Any:
            with new_session(read_only=True) as session:
                return read(session, new_id)

        return await run_in_threadpool(read_result)
    if job.state in ("failed", "cancelled"):
        error = job.error or {"status_code": 500, "detail": "the job failed"}
        status = int(error["status_code"])
        raise DomainError(error["detail"], status_code=_CLIENT_LIMITS.get(status, status))
    return accepted(job)
