"""The rig worker: register, then claim -> pre-flight -> run in chunks -> upload, until told to stop.

In the spirit of procrastinate's worker: one main loop on the main thread, a heartbeat in
its own thread for the run in flight (`rig_worker.lease`), a stop event set by SIGTERM/SIGINT
that leads to a graceful fade-out and an upload (or, for a run claimed but not yet started,
its release back to the queue), and a failed side task (heartbeat, live view) stops the
worker. The loop never waits on the live view. Lease rules (docs/worker-protocol.md): a 409
or a lease that could not be renewed in time stops driving at once (fade) and nothing is
uploaded; transport errors and 5xx are retried until the lease would be lost.

One run is one `RunContext` (rig_worker.run_context): the claim parsed once into a typed
`Claim`, the lease, the heartbeat, the rig session. The steps of a run (prepare, start,
drive) only decide how it ends; `_settle`, in the `finally` of `execute`, is the one place
that writes the outcome (upload, release, or nothing when the lease is lost).
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from rig_worker.backends.base import BackendUnavailable, RigBackend, RigSession, RunSpec
from rig_worker.client import ApiError, GaveUp, LeaseLostError, WorkerClient
from rig_worker.lease import Heartbeat, LeaseClock
from rig_worker.run_context import LEASE_LOST, RELEASED, RunContext, RunEnd, verdict
from rig_worker.run_metrics import RunningMetrics
from rig_worker.safety import runtime as rt
from rig_worker.safety.config import preflight_envelope, supervisor_limits
from rig_worker.safety.preflight import run_preflight
from rig_worker.safety.trips import ResetRefused, reset, trip_record
from roadlab_core.errors import InvalidInput
from roadlab_core.json_safe import json_safe
from roadlab_core.loop_rate import LOOP_RATE_HZ
from roadlab_core.wire.claim import Claim
from roadlab_core.wire.reference_samples import ReferenceSamples

log = logging.getLogger("roadlab.worker")

# trips that say nothing about the rig's health: they do not latch across runs
_NOT_RIG_FAULTS = frozenset({rt.TRIP_OPERATOR_ABORT, rt.TRIP_STOP_SIGNAL, rt.TRIP_LEASE_LOST})


class LiveViewSink(Protocol):
    """What the worker publishes to (rig_worker.live_view.LiveView); must never block."""

    def publish(self, snapshot: dict[str, Any]) -> None: ...

    def failure(self) -> BaseException | None: ...


@dataclass(frozen=True)
class WorkerConfig:
    rig_name: str
    rig_kind: str  # "sim" | "udp"
    real_time: bool = False  # pace simulated runs to the wall clock (physical rigs always are)
    chunk_s: float = 0.1  # simulated time advanced between checks of abort/stop/lease [s]
    max_runs: int | None = None  # exit after this many runs (None: forever)
    idle_poll_min_s: float = 0.1  # claim poll interval after a 204, doubling ...
    idle_poll_max_s: float = 1.0  # ... up to this [s]
    lease_margin_s: float = 0.5  # stop trusting the lease this long before it would expire [s]
    software_version: str = ""
    hostname: str = field(default_factory=socket.gethostname)


@dataclass(frozen=True)
class RunOutcome:
    run_id: int
    status: str  # completed | failed | aborted | lease_lost | released (back to the queue, never started)
    reason: str
    uploaded: bool


class Worker:
    """One worker process serving one rig (see module docstring)."""

    def __init__(
        self,
        config: WorkerConfig,
        backend: RigBackend,
        client: WorkerClient,
        live_view: LiveViewSink | None = None,
        on_event: Callable[[str, dict[str, Any]], None] | None = None,
    ) -> None:
        self.config = config
        self.backend = backend
        self.client = client
        self.live_view = live_view
        self.on_event = on_event or (lambda _kind, _data: None)
        self.stop_event = client.stop
        self.stop_reason = ""
        self._side_failure: str | None = None
        # the last rig-fault trip (state, limits, run id), latched across runs until `reset` accepts
        self._latched: tuple[np.ndarray, np.ndarray, int] | None = None
        self._gui_abort = threading.Event()
        self.worker_id: int | None = None
        self.lease_seconds = 15.0
        self.heartbeat_interval_s = 1.0
        self.outcomes: list[RunOutcome] = []

    # ---- control from outside (signal handlers, GUI callbacks) -----------------------------------
    def request_stop(self, reason: str = "stop requested") -> None:
        """Graceful stop: fade out the run in flight, upload it, exit. Safe from a signal handler."""
        if not self.stop_event.is_set():
            self.stop_reason = reason
        self.stop_event.set()

    def request_abort(self) -> None:
        """Operator abort from the live view: fade out the run in flight (the worker keeps serving)."""
        self._gui_abort.set()

    def side_task_failed(self, reason: str) -> None:
        if self._side_failure is None:
            self._side_failure = reason
        self.request_stop(reason)

    def _check_side_tasks(self) -> None:
        if self.live_view is not None:
            failure = self.live_view.failure()
            if failure is not None:
                self.side_task_failed(f"live view failed: {failure.__class__.__name__}: {failure}")

    # ---- main loop --------------------------------------------------------------------------
    def run(self) -> int:
        """Serve until stopped or `max_runs` done. Exit code: 0 clean stop, 1 a side task failed."""
        try:
            self._register()
        except GaveUp:
            log.info("stopped before registering")
            return 0 if self._side_failure is None else 1
        delay = self.config.idle_poll_min_s
        runs = 0
        while not self.stop_event.is_set():
            self._check_side_tasks()
            if self.stop_event.is_set():
                break
            sent_at = time.monotonic()  # the lease runs from (no earlier than) this moment
            try:
                claim = self.client.claim(self._worker_id())
            except GaveUp:
                break
            except ApiError as exc:
                if exc.status == 409:  # the run vanished while it was claimed: nothing claimed, poll on
                    log.warning("%s", exc)
                    self.stop_event.wait(self.config.idle_poll_min_s)
                    continue
                if exc.status != 404:
                    raise
                # the server does not know this worker (a restart on a fresh or restored database): the
                # rig is still here, so register again (a udp rig the server no longer has ends the worker)
                log.warning("%s: registering again", exc)
                self.stop_event.wait(self.config.idle_poll_min_s)
                try:
                    self._register()
                except GaveUp:
                    break
                continue
            if claim is None:
                self.stop_event.wait(delay)
                delay = min(delay * 2.0, self.config.idle_poll_max_s)
                continue
            delay = self.config.idle_poll_min_s
            outcome = self.execute(claim, claimed_at=sent_at)
            self.outcomes.append(outcome)
            runs += 1
            if self.config.max_runs is not None and runs >= self.config.max_runs:
                break
        log.info("worker stopping%s", f": {self.stop_reason}" if self.stop_reason else "")
        return 1 if self._side_failure is not None else 0

    def _worker_id(self) -> int:
        assert self.worker_id is not None
        return self.worker_id

    def _register(self) -> None:
        info = self.client.register(
            self.config.rig_name,
            self.config.rig_kind,
            self.config.hostname,
            os.getpid(),
            self.config.software_version,
        )
        self.worker_id = int(info["worker_id"])
        self.rig = info.get("rig") or {}
        self.lease_seconds = float(info.get("lease_seconds", self.lease_seconds))
        self.heartbeat_interval_s = float(info.get("heartbeat_interval_s", self.heartbeat_interval_s))
        # heartbeat well inside the lease even if the server hands out short leases
        self.heartbeat_interval_s = min(self.heartbeat_interval_s, self.lease_seconds / 4.0)
        log.info(
            "registered as worker %s for rig %r (lease %.1f s, heartbeat every %.2f s)",
            self.worker_id,
            self.config.rig_name,
            self.lease_seconds,
            self.heartbeat_interval_s,
        )
        self.on_event("registered", info)

    # ---- one run ----------------------------------------------------------------------------
    def execute(self, claim: dict[str, Any] | Claim, claimed_at: float | None = None) -> RunOutcome:
        """Execute one claimed run to its end and write its outcome (unless the lease is lost).

        claim: the claim response (JSON) or an already parsed Claim.
        claimed_at: time.monotonic() when the claim request was sent (the lease's earliest start).
        """
        lease_of = (claim.run_id, claim.lease_token) if isinstance(claim, Claim) else Claim.lease_of(claim)
        if lease_of is None:  # not even whose lease it is: nothing can be written, the lease runs out
            log.error("claim could not be read (no run id / lease token): %r", claim)
            return RunOutcome(-1, LEASE_LOST, "claim could not be read: no run id or lease token", False)
        run_id, token = lease_of
        lease = LeaseClock(self.lease_seconds, self.config.lease_margin_s)
        if claimed_at is not None:
            lease.reset(claimed_at)
        heartbeat = Heartbeat(
            self.client, run_id, token, lease, self.heartbeat_interval_s, self.side_task_failed
        )
        ctx = RunContext(run_id, token, lease, heartbeat)
        heartbeat.start()
        log.info("claimed run %s", run_id)
        self.on_event("claimed", {"run_id": run_id})
        self._gui_abort.clear()
        try:
            try:
                ctx.claim = claim if isinstance(claim, Claim) else Claim.from_json(claim)
            except InvalidInput as exc:
                ctx.end("failed", f"worker could not read the claim: {exc}")
            else:
                ctx.rig = self._rig_for(ctx.claim)
                self._run(ctx)
        except Exception as exc:  # a bug here must not lose the run silently: fail it with the reason
            log.error("run %s: worker error: %s", run_id, "".join(traceback.format_exception(exc)))
            ctx.end("failed", f"worker error: {exc.__class__.__name__}: {exc}")
        finally:
            try:
                outcome = self._settle(ctx)
            finally:
                heartbeat.stop()
        return outcome

    def _rig_for(self, claim: Claim) -> dict[str, Any]:
        """The registered rig record with the claim's view of it on top (the claim is newer)."""
        rig = dict(self.rig)
        rig["geometry"] = dict(claim.geometry)
        rig["limits"] = dict(claim.limits)
        if claim.plant is not None:
            rig["plant"] = dict(claim.plant)
        if claim.imperfections is not None:
            rig["imperfections"] = dict(claim.imperfections)
        return rig

    def _run(self, ctx: RunContext) -> None:
        """Prepare, start and drive the run; decides how it ends (ctx.end), writes nothing."""
        assert ctx.claim is not None
        if self.stop_event.is_set():
            ctx.end(RELEASED, self.stop_reason or "stop requested")
            return
        refusal = self._prepare(ctx)
        try:
            if self.stop_event.is_set():  # a refusal now may just be the stop (a download given up)
                ctx.end(RELEASED, self.stop_reason or "stop requested")
            elif refusal is not None:  # refused before the rig moved
                ctx.end("failed", refusal)
            elif ctx.heartbeat.abort_requested.is_set():
                ctx.end("aborted", "operator abort before the run started; the rig never moved")
            else:
                self._start_and_drive(ctx)
        finally:
            if ctx.session is not None:
                ctx.session.close()  # the rig is left safe before anything is uploaded

    def _start_and_drive(self, ctx: RunContext) -> None:
        assert ctx.session is not None and ctx.spec is not None
        session = ctx.session
        try:
            self.client.start(ctx.run_id, ctx.token, deadline=ctx.lease.deadline)
        except (LeaseLostError, GaveUp) as exc:
            ctx.end(LEASE_LOST, f"could not start: {exc}")
            return
        self.on_event("started", {"run_id": ctx.run_id})
        try:
            metrics = self._drive(ctx)
        except Exception as exc:  # a backend/controller bug: the run fails, the worker goes on
            log.error("run %s: loop error: %s", ctx.run_id, "".join(traceback.format_exception(exc)))
            session.request(rt.TRIP_STOP_SIGNAL)
            ctx.end_from_session("failed", f"worker error during the run: {exc.__class__.__name__}: {exc}")
            return
        metrics.update(session.diagnostics())  # e.g. a physical rig's loop timing and link counters
        status, reason = verdict(session, self.stop_reason)
        ctx.end_from_session(status, reason, metrics)
        if int(session.state[rt.S_TRIP_CODE]) not in _NOT_RIG_FAULTS and ctx.ended and ctx.ended.events:
            self._latched = (session.state.copy(), session.limits.copy(), ctx.run_id)

    def _prepare(self, ctx: RunContext) -> str | None:
        """Download the reference, open the session (ctx.session), pre-flight; the refusal reason or None."""
        claim = ctx.claim
        assert claim is not None
        try:
            data = self.client.download(claim.reference_samples_url, deadline=ctx.lease.deadline)
            reference = ReferenceSamples.from_npz_bytes(data)
        except (ApiError, GaveUp) as exc:
            return f"pre-flight: reference could not be downloaded: {exc}"
        except ValueError as exc:
            return f"pre-flight: {exc}"
        try:
            limits = supervisor_limits(ctx.rig, claim.limits)
        except ValueError as exc:
            return f"pre-flight: invalid limits: {exc}"
        ctx.spec = RunSpec(
            run_id=ctx.run_id,
            reference=reference,
            rig=ctx.rig,
            controller_kind=claim.controller.kind,
            gains=dict(claim.controller.gains),
            limits=limits,
            plant=None if claim.plant is None else dict(claim.plant),
            imperfections=dict(ctx.rig.get("imperfections") or {}),
        )
        try:
            ctx.session = self.backend.open(ctx.spec)
        except BackendUnavailable as exc:
            return f"pre-flight: rig not available: {exc}"
        except ValueError as exc:
            return f"pre-flight: the rig backend refused the run: {exc}"
        if self._latched is not None:
            refusal = self._reset_latch(ctx.session)
            if refusal:
                return refusal
        report = run_preflight(
            reference,
            preflight_envelope(ctx.rig, claim.limits, LOOP_RATE_HZ),
            ctx.session.readiness(),
            ctx.session.measure(),
        )
        self.on_event("preflight", {"run_id": ctx.run_id, "checks": report.as_dict()})
        if not report.ok:
            return f"pre-flight refused: {report.reason}"
        return None

    def _reset_latch(self, session: RigSession) -> str | None:
        """Clear the latched trip of an earlier run if its cause is gone; else the refusal reason."""
        assert self._latched is not None
        state, limits, from_run = self._latched
        record = trip_record(state, limits)
        try:
            reset(state, limits, session.measure())
        except ResetRefused as exc:
            log.warning("latched trip of run %s not reset: %s", from_run, exc)
            return f"pre-flight refused: latched trip of run {from_run} ({record['name'] if record else '?'}): {exc}"
        log.info(
            "latched %s trip of run %s reset: its cause is gone", record["name"] if record else "", from_run
        )
        self._latched = None
        return None

    def _drive(self, ctx: RunContext) -> dict[str, Any]:
        """Run the loop in chunks until it ends; requests fade-outs on abort/stop/lease loss."""
        session, heartbeat = ctx.session, ctx.heartbeat
        assert session is not None
        chunk = max(1, int(round(self.config.chunk_s / session.dt_s)))
        metrics = RunningMetrics()
        wall0 = time.monotonic()
        while not session.done:
            self._check_side_tasks()
            if heartbeat.lease_lost.is_set():
                session.request(rt.TRIP_LEASE_LOST)
            elif heartbeat.abort_requested.is_set() or self._gui_abort.is_set():
                session.request(rt.TRIP_OPERATOR_ABORT)
            elif self.stop_event.is_set():
                session.request(rt.TRIP_STOP_SIGNAL)
            before = session.tick
            ran = session.advance(chunk)
            if ran > 0:
                metrics.add(session.window(ran))
            elapsed = time.monotonic() - wall0
            fraction = session.tick / max(session.n_ticks, 1)
            live = metrics.as_dict()
            record = trip_record(session.state, session.limits)
            live["trip"] = record["name"] if record else None
            live["simulated_s"] = session.tick * session.dt_s
            eta = elapsed * (1.0 - fraction) / fraction if fraction > 0 else None
            heartbeat.progress = {"fraction": fraction, "elapsed_s": elapsed, "eta_s": eta, "metrics": live}
            self._publish(ctx, fraction, elapsed, eta, live)
            if ran == 0 and session.tick == before and not session.done:
                raise RuntimeError("rig session made no progress")  # a backend bug; never spin
            if self.config.real_time:
                ahead = wall0 + session.tick * session.dt_s - time.monotonic()
                if ahead > 0:
                    time.sleep(ahead)
        return metrics.as_dict()

    def _publish(
        self, ctx: RunContext, fraction: float, elapsed: float, eta: float | None, live: dict[str, Any]
    ) -> None:
        if self.live_view is None:
            return
        session, spec = ctx.session, ctx.spec
        assert session is not None and spec is not None
        geometry = spec.rig.get("geometry") or {}
        self.live_view.publish(
            {
                "run_id": ctx.run_id,
                "rig_name": self.config.rig_name,
                "mid_stroke_m": float(spec.reference.x_m[0].mean()),
                "stroke_m": float(geometry.get("stroke_m", 0.125)),
                "wheelbase_m": float(geometry.get("wheelbase_m", 1.145)),
                "fraction": fraction,
                "elapsed_s": elapsed,
                "eta_s": eta,
                "metrics": live,
                "window": session.window(min(session.tick, 2000)),
            }
        )

    # ---- the one outcome path -----------------------------------------------------------------
    def _settle(self, ctx: RunContext) -> RunOutcome:
        """Write how the run ended: release it, upload its result, or nothing when the lease is gone."""
        end = ctx.ended or RunEnd("failed", "worker error: the run ended without an outcome")
        if end.status == RELEASED:
            ctx.heartbeat.stop()  # a heartbeat after the release would only meet a 409
            released = self._release(ctx, end.reason)
            if released is not None:
                return released
            end = RunEnd(
                "aborted", f"worker stopped before the run started ({end.reason}); the rig never moved"
            )
        if ctx.heartbeat.lease_lost.is_set():
            return RunOutcome(ctx.run_id, LEASE_LOST, ctx.heartbeat.lease_lost_reason, False)
        if end.status == LEASE_LOST:
            return RunOutcome(ctx.run_id, LEASE_LOST, end.reason, False)
        return self._upload(ctx, end)

    def _release(self, ctx: RunContext, why: str) -> RunOutcome | None:
        """Stopping before the run started: hand it back to the queue (no retry is counted). None: a
        server without the release call refused it; the run is then ended `aborted`, as before it had one."""
        run_id = ctx.run_id
        if ctx.heartbeat.lease_lost.is_set():
            return RunOutcome(run_id, LEASE_LOST, ctx.heartbeat.lease_lost_reason, False)
        try:
            self.client.release(run_id, ctx.token, deadline=ctx.lease.deadline)
        except LeaseLostError as exc:
            log.warning("run %s: release refused, lease lost: %s", run_id, exc.detail)
            return RunOutcome(run_id, LEASE_LOST, f"release refused: {exc.detail}", False)
        except GaveUp as exc:  # the lease runs out and the server interrupts (and retries) the run
            log.warning("run %s: release gave up: %s", run_id, exc)
            return RunOutcome(run_id, LEASE_LOST, str(exc), False)
        except ApiError as exc:
            log.warning("run %s: release refused (%s); ending it aborted instead", run_id, exc)
            return None
        log.info("run %s released back to the queue before it started (%s)", run_id, why)
        self.on_event("released", {"run_id": run_id})
        return RunOutcome(run_id, RELEASED, f"released to the queue before it started ({why})", False)

    def _upload(self, ctx: RunContext, end: RunEnd) -> RunOutcome:
        """Upload the result with retries while the heartbeat keeps the lease alive."""
        run_id = ctx.run_id
        while True:
            if ctx.heartbeat.lease_lost.is_set():
                return RunOutcome(run_id, LEASE_LOST, ctx.heartbeat.lease_lost_reason, False)
            meta = {
                "lease_token": ctx.token,
                "status": end.status,
                "reason": end.reason,
                "safety_events": end.events,
                "live_metrics": json_safe(end.metrics),
            }
            log.info("run %s %s%s", run_id, end.status, f": {end.reason}" if end.reason else "")
            ctx.heartbeat.uploading.set()
            try:
                self.client.upload_result(
                    run_id, meta, end.recording.to_npz_bytes(), deadline=ctx.lease.deadline
                )
            except LeaseLostError as exc:
                log.warning("run %s: upload rejected, lease lost: %s", run_id, exc.detail)
                return RunOutcome(run_id, LEASE_LOST, f"upload rejected: {exc.detail}", False)
            except GaveUp as exc:
                log.warning("run %s: upload gave up: %s", run_id, exc)
                return RunOutcome(run_id, LEASE_LOST, str(exc), False)
            except ApiError as exc:
                if end.status == "completed" and exc.status == 422:
                    # the recording contradicts `completed` (no ticks, non-finite feedback): keep it, as failed
                    log.error("run %s: server refused the result as completed: %s", run_id, exc.detail)
                    end = replace(
                        end,
                        status="failed",
                        reason=f"the server refused the result as completed: {exc.detail}",
                    )
                    continue
                log.error("run %s: upload refused: %s", run_id, exc)
                return RunOutcome(run_id, end.status, f"upload refused: {exc}", False)
            self.on_event("uploaded", {"run_id": run_id, "status": end.status, "reason": end.reason})
            return RunOutcome(run_id, end.status, end.reason, True)
