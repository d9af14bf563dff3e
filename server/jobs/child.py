"""Run one CPU-heavy function in a child process, with the jobs' time and memory limits.

For work a request waits for but that must not run in the server's process (it would hold the GIL
and the request threads' CPU): parsing an uploaded recording. The same forkserver as the jobs
(server/jobs/runner.py: the numerics are imported once), the same limits (ROADLAB_JOB_TIMEOUT_S,
ROADLAB_JOB_MEMORY_MB, ROADLAB_JOB_NICE); a refusal the function raises (a DomainError or the
core's InvalidInput) is raised again in the caller with its status and detail.

    result = call_in_child(parse_upload, path, ...)   # from a worker thread, never the event loop
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import time
import traceback
from collections.abc import Callable
from typing import Any, TypeVar

from roadlab_core.errors import RoadLabError
from server.config import get_settings
from server.errors import DomainError
from server.jobs.process import _die_with_the_server, _env_snapshot, _lower_priority, _rss_bytes

T = TypeVar("T")


def _child(fn: Callable[..., Any], args: tuple[Any, ...], env: dict[str, str], conn: Any) -> None:
    _die_with_the_server()
    os.environ.update(env)
    get_settings.cache_clear()
    _lower_priority(get_settings().job_nice)
    try:
        conn.send(("ok", fn(*args)))
    except DomainError as exc:
        conn.send(("error", exc.status_code, exc.detail))
    except RoadLabError as exc:  # the core's InvalidInput and TooLarge
        conn.send(("error", 413 if type(exc).__name__ == "TooLarge" else 422, exc.detail))
    except MemoryError:
        conn.send(("error", 413, "the input does not fit in the memory of its process"))
    except Exception as exc:  # a bug: the caller answers 500 with the reason, the server stays up
        conn.send(("bug", f"{exc.__class__.__name__}: {exc}", traceback.format_exc()[-4000:]))
    finally:
        conn.close()


def call_in_child(fn: Callable[..., T], *args: Any, what: str = "the computation") -> T:
    """`fn(*args)` computed in a child process; blocks the calling (worker) thread until it ends."""
    settings = get_settings()
    ctx = multiprocessing.get_context("forkserver")
    receiver, sender = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(fn, args, _env_snapshot(), sender), daemon=True)
    proc.start()
    sender.close()
    started = time.monotonic()
    outcome: tuple[Any, ...] | None = None
    try:
        while outcome is None:
            ready = multiprocessing.connection.wait([receiver, proc.sentinel], timeout=0.1)
            if receiver in ready:
                try:
                    outcome = receiver.recv()
                except EOFError:
                    outcome = ("died",)
                break
            if proc.sentinel in ready:
                outcome = ("died",)
                break
            if time.monotonic() - started > settings.job_timeout_s:
                raise DomainError(
                    f"{what} ran longer than its time limit of {settings.job_timeout_s:g} s"
                    " (ROADLAB_JOB_TIMEOUT_S)",
                    status_code=422,
                )
            rss = _rss_bytes(proc.pid or 0)
            if rss > settings.job_memory_mb * 2**20:
                raise DomainError(
                    f"{what} used {rss / 2**20:.0f} MiB, more than its memory limit of"
                    f" {settings.job_memory_mb} MiB (ROADLAB_JOB_MEMORY_MB)",
                    status_code=413,
                )
    finally:
        if proc.is_alive() and outcome is None:
            proc.kill()
        proc.join(timeout=10)
        receiver.close()
    assert outcome is not None  # the loop ends with one or raises
    if outcome[0] == "ok":
        return outcome[1]  # type: ignore[no-any-return]
    if outcome[0] == "error":
        raise DomainError(outcome[2], status_code=int(outcome[1]))
    if outcome[0] == "bug":
        raise RuntimeError(f"{what} failed in its process: {outcome[1]}\n{outcome[2]}")
    if proc.exitcode == -9:  # killed, as the kernel does when memory runs out
        raise DomainError(f"{what} was killed (out of memory?) before it ended", status_code=413)
    raise RuntimeError(f"{what} ended without a result (its process exited with {proc.exitcode})")
