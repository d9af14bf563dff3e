"""The run state machine: legal transitions and the timestamp each one sets.

queued --claim--> claimed --start--> running --result--> completed | failed | aborted
   |  ^              |                  |
   |  +--release-----+                  +--lease expired--> interrupted
   +--abort--> aborted
                     +--result (failed | aborted) / lease expired--> failed | aborted | interrupted

`release` hands a claimed run that never started back to the queue (the worker is stopping):
not an attempt, so no retry is counted.
"""

from __future__ import annotations

from datetime import datetime

from server.errors import Conflict
from server.runs.models import TERMINAL_STATES, Run

LEGAL_TRANSITIONS: dict[str, frozenset[str]] = {
    "queued": frozenset({"claimed", "aborted"}),
    "claimed": frozenset({"queued", "running", "failed", "aborted", "interrupted"}),
    "running": frozenset({"completed", "failed", "aborted", "interrupted"}),
    "completed": frozenset(),
    "failed": frozenset(),
    "aborted": frozenset(),
    "interrupted": frozenset(),
}


def is_legal(current: str, new: str) -> bool:
    return new in LEGAL_TRANSITIONS.get(current, frozenset())


def transition(run: Run, new_state: str, now: datetime, reason: str | None = None) -> None:
    """Move `run` to `new_state`, stamping the matching timestamp; Conflict (409) if illegal.

    Leaving an active state clears the lease so no token can act on the run again; back in the
    queue the run also forgets its claim (worker, heartbeat, progress).
    """
    if not is_legal(run.state, new_state):
        raise Conflict(f"run {run.id} is {run.state}; it cannot become {new_state}")
    run.state = new_state
    if new_state == "queued":
        run.lease_token = None
        run.lease_expires_at = None
        run.claimed_at = None
        run.heartbeat_at = None
        run.worker_id = None
        run.worker_software_version = None
        run.progress = None
    elif new_state == "claimed":
        run.claimed_at = now
    elif new_state == "running":
        run.started_at = now
    elif new_state in TERMINAL_STATES:
        run.finished_at = now
        run.terminal_reason = reason
        run.lease_expires_at = None
