"""Runs queued jobs, each in its own child process, a few at a time, with time and memory limits.

A thin layer over `multiprocessing` (forkserver: the numerics are imported once, each job forks
from there in milliseconds) and a thread per running job that supervises its child:

- the child reads through a read-only compute session, computes, then stores the new record and
  marks the job succeeded in ONE short write transaction (no half-written records; no request or
  other writer waits while it computes);
- the supervisor forwards the child's progress to the job row, renews the job's lease, and kills
  the child when the job is cancelled, runs past ROADLAB_JOB_TIMEOUT_S or its resident memory
  passes ROADLAB_JOB_MEMORY_MB; the job then ends failed (or cancelled) with the reason;
- a job whose server stopped while it ran (its lease passed) is queued again and re-run from the
  start (its inputs are kept until it ends), at most MAX_ATTEMPTS times, then failed with the reason.

One runner per server process, started on first use; `wake()` after queueing a job.
"""

from __future__ import annotations

import logging
import multiprocessing
import multiprocessing.connection
import os
import threading
import time
import traceback
from datetime import timedelta
from pathlib import Path
from typing import Any

from sqlalchemy import inspect as sa_inspect
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from roadlab_core.errors import RoadLabError
from server.config import get_settings
from server.db import READ_ONLY_OPTION, engine_for, new_session, session_for, utcnow
from server.errors import DomainError
from server.jobs.models import Job
from server.jobs.process import _die_with_the_server, _env_snapshot, _lower_priority, _rss_bytes

log = logging.getLogger("roadlab.jobs")

MAX_ATTEMPTS = 3  # runs of one job (server restarts included) before it is failed
# A running job's lease (ROADLAB_JOB_LEASE_S, default 10 s) is renewed every quarter of it by its supervisor.
POLL_S = 0.5  # how often the dispatcher looks for queued jobs when not woken
PROGRESS_WRITE_S = 0.5  # at most one progress write per job this often


class _ComputeSession(Session):
    """Reads like any session; `flush` keeps new rows pending, so a service function that adds and
    flushes its row does no write here. The rows are stored later by `_store`."""

    def flush(self, objects: Any = None) -> None:
        # A service may build its answer from the new row (e.g. to_read): give each new row a
        # provisional negative id; `_store` clears it so the database assigns the real one.
        for obj in self.new:
            if getattr(obj, "id", 0) is None:
                self._provisional -= 1
                obj.id = self._provisional
            _apply_python_defaults(obj)
        return None

    _provisional = 0


def _apply_python_defaults(obj: Any) -> None:
    """What a flush would fill in from the columns' Python-side defaults (e.g. created_at=utcnow)."""
    for column in sa_inspect(type(obj)).columns:
        default = column.default
        if default is None or getattr(obj, column.key, None) is not None or column.key == "id":
            continue
        arg = getattr(default, "arg", None)
        if getattr(default, "is_callable", False):
            setattr(obj, column.key, arg(None))  # type: ignore[misc]
        elif getattr(default, "is_scalar", False):
            setattr(obj, column.key, arg)


def _compute_session(url: str) -> Session:
    engine = engine_for(url).execution_options(**{READ_ONLY_OPTION: True})
    return _ComputeSession(bind=engine, autoflush=False, expire_on_commit=False)


# ---- child process ------------------------------------------------------------------------------


def _child_main(
    job_id: int,
    attempt: int,
    kind: str,
    params: dict[str, Any],
    input_path: str | None,
    env: dict[str, str],
    conn: multiprocessing.connection.Connection,
) -> None:
    """Entry point of a job's process: compute, then store the record and the success together."""
    _die_with_the_server()
    os.environ.update(env)
    get_settings.cache_clear()
    _lower_priority(get_settings().job_nice)
    from server.jobs.tasks import TASKS  # imported here: the tasks load every domain's service

    url = get_settings().resolved_database_url

    def progress(fraction: float, message: str) -> None:
        conn.send(("progress", float(fraction), message[:500]))

    try:
        session = _compute_session(url)
        try:
            output = TASKS[kind](session, params, Path(input_path) if input_path else None, progress)
            pending = list(session.new)
            session.expunge_all()
        finally:
            session.rollback()
            session.close()
        progress(0.95, "storing")
        stored = _store(job_id, attempt, pending, output)
        conn.send(("stored", stored))
    except (DomainError, RoadLabError) as exc:
        status = exc.status_code if isinstance(exc, DomainError) else 422
        conn.send(("error", status, exc.detail))
    except MemoryError:
        conn.send(("error", 507, "the job ran out of memory"))
    except Exception as exc:  # a bug: the job fails with the reason, the server stays up
        conn.send(("error", 500, f"{exc.__class__.__name__}: {exc}", traceback.format_exc()[-4000:]))
    finally:
        conn.close()


def _store(job_id: int, attempt: int, pending: list[Any], output: Any) -> bool:
    """Insert the computed rows and mark the job succeeded in one transaction; False when the job
    was cancelled (or taken away: another attempt runs it now) meanwhile, in which case nothing is
    stored. A task without a row (`output.row is None`) stores its `output.result` on the job alone;
    one with `output.write` stores its rows itself in this transaction and returns the new id."""
    for obj in pending:
        if isinstance(getattr(obj, "id", None), int) and obj.id < 0:
            obj.id = None
    with new_session() as session:
        session.add_all(pending)
        session.flush()
        if output.write is not None:  # a task that stores its own rows (e.g. a recording's chunks)
            new_id = output.write(session)
            result = {"id": new_id, "url": output.url.format(id=new_id)}
        elif output.row is None:
            result = output.result
        else:
            result = {"id": output.row.id, "url": output.url.format(id=output.row.id)}
        done = session.execute(
            update(Job)
            .where(
                Job.id == job_id,
                Job.state == "running",
                Job.attempts == attempt,
                Job.cancel_requested.is_(False),
            )
            .values(state="succeeded", progress=1.0, message="done", result=result, finished_at=utcnow())
        )
        if done.rowcount != 1:  # type: ignore[attr-defined]
            session.rollback()
            return False
        session.commit()
        return True


# ---- server side --------------------------------------------------------------------------------


class JobRunner:
    def __init__(self, url: str) -> None:
        self.url = url
        self._ctx = multiprocessing.get_context("forkserver")
        self._ctx.set_forkserver_preload(
            [
                "server.jobs.tasks",
                "server.fits.service",
                "server.references.service",
                "server.workers.result_prep",  # a large run result's report (0.2 s of overhead, not 2.5 s)
                "server.jobs.preload",
            ]
        )
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._running: dict[int, threading.Thread] = {}
        self._cancel: set[int] = set()
        self._lock = threading.Lock()
        self.done = threading.Condition()
        self._thread = threading.Thread(target=self._dispatch, name="job-dispatcher", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float = 10.0) -> None:
        """Stop dispatching and kill running jobs' processes, then wait for the threads: a job
        cut short keeps its lease and is run again when a server starts on this database."""
        self._stop.set()
        self._wake.set()
        with self._lock:
            threads = [self._thread, *self._running.values()]
        deadline = time.monotonic() + timeout_s
        for t in threads:
            if t.is_alive() and t is not threading.current_thread():
                t.join(max(0.0, deadline - time.monotonic()))

    def wake(self) -> None:
        self._wake.set()

    def request_cancel(self, job_id: int) -> None:
        with self._lock:
            self._cancel.add(job_id)

    # -- dispatcher --
    def _dispatch(self) -> None:
        while not self._stop.is_set():
            try:
                self._requeue_expired()
                while self._free_slots() > 0:
                    job = self._claim_next()
                    if job is None:
                        break
                    t = threading.Thread(
                        target=self._supervise, args=(job,), name=f"job-{job.id}", daemon=True
                    )
                    with self._lock:
                        self._running[job.id] = t
                    t.start()
            except Exception:  # the database is briefly unavailable: try again
                log.exception("job dispatcher")
            self._wake.wait(POLL_S)
            self._wake.clear()

    def _free_slots(self) -> int:
        with self._lock:
            return get_settings().job_workers - len(self._running)

    def _requeue_expired(self) -> None:
        now = utcnow()
        with session_for(self.url) as session:
            expired = session.scalars(
                select(Job).where(Job.state == "running", Job.lease_expires_at < now)
            ).all()
            for job in expired:
                if job.id in self._running:
                    continue
                if job.attempts >= MAX_ATTEMPTS:
                    _finish(job, "failed", 500, f"the server stopped while the job ran, {job.attempts} times")
                else:
                    job.state, job.message, job.lease_expires_at = (
                        "queued",
                        "re-queued: its server stopped",
                        None,
                    )
            session.commit()

    def _claim_next(self) -> Job | None:
        with session_for(self.url) as session:
            job = session.scalars(select(Job).where(Job.state == "queued").order_by(Job.id).limit(1)).first()
            if job is None:
                return None
            claimed = session.execute(
                update(Job)
                .where(Job.id == job.id, Job.state == "queued")
                .values(
                    state="running",
                    attempts=Job.attempts + 1,
                    started_at=utcnow(),
                    lease_expires_at=utcnow() + timedelta(seconds=_lease_s()),
                    message="started",
                )
            )
            session.commit()
            if claimed.rowcount != 1:  # type: ignore[attr-defined]
                return None
            session.refresh(job)
            session.expunge(job)
            return job

    # -- supervisor of one job --
    def _supervise(self, job: Job) -> None:
        try:
            self._run_child(job)
        except Exception:
            log.exception("job %s supervisor", job.id)
            _update(self.url, job.id, lambda j: _finish(j, "failed", 500, "the job's supervisor failed"))
        finally:
            with self._lock:
                self._running.pop(job.id, None)
                self._cancel.discard(job.id)
            with self.done:
                self.done.notify_all()
            self._wake.set()

    def _run_child(self, job: Job) -> None:
        settings = get_settings()
        receiver, sender = self._ctx.Pipe(duplex=False)
        proc = self._ctx.Process(
            target=_child_main,
            args=(job.id, job.attempts, job.kind, job.params, job.input_path, _env_snapshot(), sender),
            name=f"roadlab-job-{job.id}",
            daemon=True,
        )
        proc.start()
        sender.close()
        started = time.monotonic()
        lease_s = _lease_s()
        last_renew = last_progress_write = 0.0
        outcome: tuple[Any, ...] | None = None
        killed: tuple[str, int, str] | None = None
        pending_progress: tuple[float, str] | None = None
        while True:
            ready = multiprocessing.connection.wait([receiver, proc.sentinel], timeout=0.1)
            if receiver in ready:
                try:
                    msg = receiver.recv()
                except EOFError:
                    msg = None
                if msg is None:
                    pass
                elif msg[0] == "progress":
                    pending_progress = (msg[1], msg[2])
                else:
                    outcome = msg
            if outcome is not None or (proc.sentinel in ready and not receiver.poll()):
                break
            if self._stop.is_set():  # the server stops: the expired lease re-queues the job
                proc.kill()
                proc.join(timeout=10)
                receiver.close()
                return
            now = time.monotonic()
            elapsed = now - started
            if self._cancel_requested(job.id, now - last_renew >= lease_s / 4):
                killed = ("cancelled", 499, "cancelled")
            elif elapsed > settings.job_timeout_s:
                killed = (
                    "failed",
                    504,
                    f"the job ran longer than its time limit of {settings.job_timeout_s:g} s"
                    " (ROADLAB_JOB_TIMEOUT_S); nothing was stored",
                )
            elif (rss := _rss_bytes(proc.pid or 0)) > settings.job_memory_mb * 1024 * 1024:
                killed = (
                    "failed",
                    507,
                    f"the job used {rss / 2**20:.0f} MiB, more than its memory limit of"
                    f" {settings.job_memory_mb} MiB (ROADLAB_JOB_MEMORY_MB); nothing was stored",
                )
            if killed:
                proc.kill()
                break
            if now - last_renew >= lease_s / 4 or (
                pending_progress and now - last_progress_write >= PROGRESS_WRITE_S
            ):
                _renew(self.url, job.id, pending_progress, elapsed)
                last_renew = last_progress_write = now
                pending_progress = None
        proc.join(timeout=10)
        receiver.close()
        if killed:
            state, status, detail = killed
            _update(self.url, job.id, lambda j: _finish(j, state, status, detail))
        elif outcome is not None and outcome[0] == "stored":
            if not outcome[1]:  # cancelled while storing: nothing stored
                _update(self.url, job.id, lambda j: _finish(j, "cancelled", 499, "cancelled"))
        elif outcome is not None and outcome[0] == "error":
            status, detail = outcome[1], outcome[2]
            if len(outcome) > 3:
                log.error("job %s (%s) failed:\n%s", job.id, job.kind, outcome[3])
            _update(self.url, job.id, lambda j: _finish(j, "failed", status, detail))
        else:
            code = proc.exitcode
            _update(
                self.url,
                job.id,
                lambda j: _finish(
                    j, "failed", 500, f"the job's process ended without a result (exit code {code})"
                ),
            )
        _update(self.url, job.id, _drop_input)

    def _cancel_requested(self, job_id: int, check_db: bool) -> bool:
        with self._lock:
            if job_id in self._cancel:
                return True
        if not check_db:
            return False
        with session_for(self.url, read_only=True) as session:
            return bool(session.scalar(select(Job.cancel_requested).where(Job.id == job_id)))


def _lease_s() -> float:
    return float(get_settings().job_lease_s)


def _update(url: str, job_id: int, change: Any) -> None:
    with session_for(url) as session:
        job = session.get(Job, job_id)
        if job is not None:
            change(job)
        session.commit()


def _renew(url: str, job_id: int, progress: tuple[float, str] | None, elapsed_s: float) -> None:
    values: dict[str, Any] = {"lease_expires_at": utcnow() + timedelta(seconds=_lease_s())}
    if progress is not None:
        values["progress"] = min(max(progress[0], 0.0), 1.0)
        values["message"] = progress[1]
    with session_for(url) as session:
        session.execute(update(Job).where(Job.id == job_id, Job.state == "running").values(**values))
        session.commit()


def _finish(job: Job, state: str, status: int, detail: Any) -> None:
    if job.state != "running" and job.state != "queued":
        return  # already ended (e.g. succeeded just before a cancel arrived)
    job.state = state
    job.finished_at = utcnow()
    job.lease_expires_at = None
    job.message = state if state == "cancelled" else "failed"
    job.error = {"status_code": status, "detail": detail}


def _drop_input(job: Job) -> None:
    if job.state in ("succeeded", "failed", "cancelled") and job.input_path:
        Path(job.input_path).unlink(missing_ok=True)


_runners: dict[str, JobRunner] = {}
_holders: dict[str, int] = {}  # lifespans holding each runner: the last one out stops it
_runners_lock = threading.Lock()


def runner() -> JobRunner:
    """This process's runner for the configured database (started on first use)."""
    url = get_settings().resolved_database_url
    with _runners_lock:
        current = _runners.get(url)
        if current is None:
            current = _runners[url] = JobRunner(url)
            current.start()
        return current


def hold_runner() -> str:
    """Start (or share) the runner of the configured database for a server's lifespan."""
    runner()
    url = get_settings().resolved_database_url
    with _runners_lock:
        _holders[url] = _holders.get(url, 0) + 1
    return url


def stop_runner(url: str) -> None:
    """Release a lifespan's hold; the last one stops the runner and waits for its threads."""
    with _runners_lock:
        _holders[url] = _holders.get(url, 1) - 1
        if _holders[url] > 0:
            return
        del _holders[url]
        current = _runners.pop(url, None)
    if current is not None:
        current.stop()
