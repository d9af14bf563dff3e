"""One run in flight as one object: its claim, lease, heartbeat, rig session, and how it ended.

The worker's steps (prepare, start, drive) only decide *how* the run ends (`RunContext.end`);
a single place (`Worker._settle`, called in the `finally` of `Worker.execute`) writes that
outcome to the server: upload the result, release the run to the queue, or nothing when the
lease is lost.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rig_worker.backends.base import RigSession, RunSpec
from rig_worker.lease import Heartbeat, LeaseClock
from rig_worker.safety import runtime as rt
from rig_worker.safety.trips import trip_record, trip_records
from roadlab_core.wire.claim import Claim
from roadlab_core.wire.run_recording import RunRecording

# how a run can end: written as the run's result ...
RESULT_STATUSES = ("completed", "failed", "aborted")
# ... or not written: handed back to the queue before it started / the lease is gone (nothing to write)
RELEASED = "released"
LEASE_LOST = "lease_lost"


def empty_recording() -> RunRecording:
    z = np.zeros((0, 2))
    return RunRecording(
        t_s=np.zeros(0), ref_x_m=z, ref_v_m_s=z, ref_a_m_s2=z, x_m=z, p_a_pa=z, p_b_pa=z, u_v=z
    )


@dataclass(frozen=True)
class RunEnd:
    """How a run ended: status (RESULT_STATUSES, RELEASED or LEASE_LOST), the reason, and what to upload."""

    status: str
    reason: str
    events: list[dict[str, Any]] = field(default_factory=list)
    recording: RunRecording = field(default_factory=empty_recording)
    metrics: dict[str, Any] = field(default_factory=dict)


@dataclass
class RunContext:
    """Everything about the run in flight; only the worker's main thread touches it."""

    run_id: int
    token: str  # the lease token
    lease: LeaseClock
    heartbeat: Heartbeat
    claim: Claim | None = None  # None until parsed (a malformed claim still ends the run, as failed)
    rig: dict[str, Any] = field(default_factory=dict)  # the registered rig with the claim's view on top
    session: RigSession | None = None
    spec: RunSpec | None = None
    ended: RunEnd | None = None

    def end(self, status: str, reason: str, **what: Any) -> None:
        """Decide how the run ends (the last decision wins: a bug found later overrides an earlier end)."""
        self.ended = RunEnd(status, reason, **what)

    def end_from_session(self, status: str, reason: str, metrics: dict[str, Any] | None = None) -> None:
        """End with the session's safety events and recording."""
        assert self.session is not None
        session = self.session
        self.end(
            status,
            reason,
            events=trip_records(session.state, session.limits),
            recording=session.recording(),
            metrics=metrics or {},
        )


def verdict(session: RigSession, stop_reason: str = "") -> tuple[str, str]:
    """(status, reason) from how the loop ended."""
    record = trip_record(session.state, session.limits)
    if record is None:
        if session.tick >= session.n_ticks:
            return "completed", ""
        why = session.end_reason() or "without a supervisor trip"
        return "failed", f"loop ended early at tick {session.tick} of {session.n_ticks}: {why}"
    code = record["code"]
    if code == rt.TRIP_OPERATOR_ABORT:
        return "aborted", f"operator abort: faded out to hold at t = {record['t_s']:.3f} s"
    if code == rt.TRIP_STOP_SIGNAL:
        why = "SIGTERM" if stop_reason in ("", "signal SIGTERM") else stop_reason
        return "aborted", f"worker stopped ({why}): faded out to hold at t = {record['t_s']:.3f} s"
    return "failed", f"safety trip: {record['message']}"
