"""What a job's process and a child computation (server/jobs/child.py) share: priority, dying with
the server, the environment they inherit, and their resident memory as seen from the server."""

from __future__ import annotations

import contextlib
import os


def _die_with_the_server() -> None:
    """Linux: end this job's process when its server ends (killed or stopped), so a job does not
    compute on unsupervised (its re-run by the next server would race it; the attempt fence in
    `_store` keeps that harmless, this keeps it from taking a core for minutes).

    A job's parent is the forkserver, which exits once every holder of its "alive" pipe has closed
    it: the server and, by multiprocessing's design, every process forked from it. A job closes its
    copy (it starts no processes itself), so the forkserver ends with the server, and the kernel
    then kills the job (PR_SET_PDEATHSIG; no Python code has to run, so a computation holding the
    GIL cannot delay it)."""
    try:
        from multiprocessing import forkserver  # function-local: only a job's process needs it

        alive_fd = getattr(forkserver._forkserver, "_forkserver_alive_fd", None)  # noqa: SLF001
        if alive_fd is not None:
            os.close(alive_fd)
            forkserver._forkserver._forkserver_alive_fd = None  # type: ignore[attr-defined]  # noqa: SLF001
    except (OSError, AttributeError):
        pass
    parent = os.getppid()
    try:
        import ctypes  # function-local: Linux only, only in a job's process

        ctypes.CDLL(None, use_errno=True).prctl(1, 9)  # PR_SET_PDEATHSIG = 1, SIGKILL = 9
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the forkserver ended before prctl took effect
        os._exit(3)


def _lower_priority(nice: int) -> None:
    """The server's request threads come first: a job runs at `nice` (ROADLAB_JOB_NICE) and, on
    Linux, as SCHED_BATCH (a CPU-bound task that never preempts a waking request thread)."""
    with contextlib.suppress(OSError):
        os.nice(nice)
    if hasattr(os, "SCHED_BATCH"):
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))


def _rss_bytes(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError):
        pass
    return 0


def _env_snapshot() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k.startswith("ROADLAB_")}
