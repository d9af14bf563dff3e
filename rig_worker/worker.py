"""The rig worker: register, then claim -> pre-flight -> run in chunks -> upload, until told to stop.

In the spirit of procrastinate's worker: one main loop on the main thread, a heartbeat in
its own thread for the run in flight, a stop event set by SIGTERM/SIGINT that leads to a
graceful fade-out and an upload (or, for a run claimed but not yet started, its release back
to the queue), and a failed side task (heartbeat, live view) stops the worker. The loop
never waits on the live view. Lease rules (docs/worker-protocol.md): a 409 or a lease that
could not be renewed in time stops driving at once (fade) and nothing is uploaded; transport
errors and 5xx are retried until the lease would be lost.
"""

from __future__ import annotations

import logging
import math
import os
import socket
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from rig_worker.backends.base import BackendUnavailable, RigBackend, RigSession, RunSpec
from rig_worker.client import ApiError, GaveUp, LeaseLostError, WorkerClient
from rig_worker.safety import runtime as rt
from rig_worker.safety.config import preflight_envelope, supervisor_limits
from rig_worker.safety.preflight import ReferenceSamples, run_preflight
from rig_worker.safety.trips import ResetRefused, reset, trip_record, trip_records
from server.signal.run_recording import RunRecording

log = logging.getLogger("roadlab.worker")

LOOP_RATE_HZ = 1000.0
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


class _LeaseClock:
    """Local estimate of the lease: valid until (time of the last renewal request) + lease_seconds."""

    def __init__(self, lease_seconds: float, margin_s: float) -> None:
        self.lease_seconds = lease_seconds
        self.margin_s = min(margin_s, 0.25 * lease_seconds)
        self._renewed_at = time.monotonic()
        self._lock = threading.Lock()

    def reset(self, sent_at: float) -> None:
        with self._lock:
            self._renewed_at = sent_at

    def renewed(self, sent_at: float) -> None:
        with self._lock:
            self._renewed_at = max(self._renewed_at, sent_at)

    def deadline(self) -> float:
        with self._lock:
            return self._renewed_at + self.lease_seconds - self.margin_s


class _RunningMetrics:
    """Running tracking metrics per actuator from chunk windows: RMSE, max |e|, u_rms."""

    def __init__(self) -> None:
        self.n = 0
        self.sum_e2 = np.zeros(2)
        self.sum_u2 = np.zeros(2)
        self.max_e = np.zeros(2)

    def add(self, window: dict[str, np.ndarray]) -> None:
        e = window["ref_x_m"] - window["x_m"]
        u = window["u_v"]
        finite = np.isfinite(e).all(axis=1) & np.isfinite(u).all(axis=1)
        e, u = e[finite], u[finite]
        if e.shape[0] == 0:
            return
        self.n += e.shape[0]
        self.sum_e2 += np.sum(e * e, axis=0)
        self.sum_u2 += np.sum(u * u, axis=0)
        self.max_e = np.maximum(self.max_e, np.max(np.abs(e), axis=0))

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for i, name in enumerate(("front", "rear")):
            n = max(self.n, 1)
            out[name] = {
                "rmse_m": float(math.sqrt(self.sum_e2[i] / n)),
                "max_error_m": float(self.max_e[i]),
                "u_rms_v": float(math.sqrt(self.sum_u2[i] / n)),
            }
        return out


class _Heartbeat(threading.Thread):
    """Heartbeats the run in flight; flags abort requests and lost leases for the main loop."""

    def __init__(
        self, worker: Worker, run_id: int, token: str, lease: _LeaseClock, interval_s: float
    ) -> None:
        super().__init__(name=f"heartbeat-run-{run_id}", daemon=True)
        self.worker = worker
        self.run_id = run_id
        self.token = token
        self.lease = lease
        self.interval_s = interval_s
        self.progress: dict[str, Any] | None = None  # replaced whole by the main loop (atomic)
        self.finished = threading.Event()
        self.abort_requested = threading.Event()
        self.lease_lost = threading.Event()
        self.lease_lost_reason = ""
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            while not self.finished.wait(self.interval_s):
                sent_at = time.monotonic()
                try:
                    resp = self.worker.client.heartbeat(
                        self.run_id, self.token, self.progress, deadline=self.lease.deadline
                    )
                except LeaseLostError as exc:
                    self._lost(f"server says the lease is lost: {exc.detail}")
                    return
                except GaveUp as exc:
                    self._lost(f"lease could not be renewed in time: {exc}")
                    return
                self.lease.renewed(sent_at)
                if resp.get("abort_requested"):
                    self.abort_requested.set()
        except BaseException as exc:  # a failed side task stops the worker
            self.error = exc
            log.error("heartbeat task failed: %s", "".join(traceback.format_exception(exc)))
            self.worker.side_task_failed(f"heartbeat task failed: {exc.__class__.__name__}: {exc}")

    def _lost(self, reason: str) -> None:
        self.lease_lost_reason = reason
        self.lease_lost.set()
        log.warning("run %s: %s; stopping (fade out), nothing will be uploaded", self.run_id, reason)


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
    def execute(self, claim: dict[str, Any], claimed_at: float | None = None) -> RunOutcome:
        """Execute one claimed run to its end, upload its result (unless the lease is lost).

        claimed_at: time.monotonic() when the claim request was sent (the lease's earliest start).
        """
        run = claim["run"]
        run_id = int(run["id"])
        token = str(claim["lease_token"])
        lease = _LeaseClock(self.lease_seconds, self.config.lease_margin_s)
        if claimed_at is not None:
            lease.reset(claimed_at)
        heartbeat = _Heartbeat(self, run_id, token, lease, self.heartbeat_interval_s)
        heartbeat.start()
        log.info("claimed run %s", run_id)
        self.on_event("claimed", {"run_id": run_id})
        self._gui_abort.clear()
        try:
            return self._execute(claim, run_id, token, lease, heartbeat)
        except Exception as exc:  # a bug here must not lose the run silently: fail it with the reason
            log.error("run %s: worker error: %s", run_id, "".join(traceback.format_exception(exc)))
            reason = f"worker error: {exc.__class__.__name__}: {exc}"
            return self._finish(run_id, token, lease, heartbeat, "failed", reason, [], _empty_recording(), {})
        finally:
            heartbeat.finished.set()
            heartbeat.join(timeout=5.0)

    def _execute(
        self, claim: dict[str, Any], run_id: int, token: str, lease: _LeaseClock, heartbeat: _Heartbeat
    ) -> RunOutcome:
        rig = dict(self.rig)
        for key in ("geometry", "limits", "plant", "imperfections"):
            if claim.get(key) is not None:
                rig[key] = claim[key]
        if self.stop_event.is_set():
            return self._release(run_id, token, lease, heartbeat)
        prepared = self._prepare(claim, run_id, rig, lease)
        if self.stop_event.is_set():  # a refusal now may just be the stop (a download given up)
            if not isinstance(prepared, str):
                prepared[0].close()
            return self._release(run_id, token, lease, heartbeat)
        if isinstance(prepared, str):  # refused before the rig moved
            return self._finish(
                run_id, token, lease, heartbeat, "failed", prepared, [], _empty_recording(), {}
            )
        session, spec = prepared
        try:
            if heartbeat.abort_requested.is_set():
                reason = "operator abort before the run started; the rig never moved"
                return self._finish(
                    run_id, token, lease, heartbeat, "aborted", reason, [], _empty_recording(), {}
                )
            try:
                self.client.start(run_id, token, deadline=lease.deadline)
            except (LeaseLostError, GaveUp) as exc:
                return RunOutcome(run_id, "lease_lost", f"could not start: {exc}", False)
            self.on_event("started", {"run_id": run_id})
            try:
                metrics = self._drive(session, spec, run_id, heartbeat)
            except Exception as exc:  # a backend/controller bug: the run fails, the worker goes on
                log.error("run %s: loop error: %s", run_id, "".join(traceback.format_exception(exc)))
                session.request(rt.TRIP_STOP_SIGNAL)
                reason = f"worker error during the run: {exc.__class__.__name__}: {exc}"
                events = trip_records(session.state, session.limits)
                return self._finish(
                    run_id, token, lease, heartbeat, "failed", reason, events, session.recording(), {}
                )
            if heartbeat.lease_lost.is_set():
                return RunOutcome(run_id, "lease_lost", heartbeat.lease_lost_reason, False)
            status, reason = _verdict(session, self.stop_reason)
            events = trip_records(session.state, session.limits)
            if int(session.state[rt.S_TRIP_CODE]) not in _NOT_RIG_FAULTS and events:
                self._latched = (session.state.copy(), session.limits.copy(), run_id)
            return self._finish(
                run_id, token, lease, heartbeat, status, reason, events, session.recording(), metrics
            )
        finally:
            session.close()

    def _release(self, run_id: int, token: str, lease: _LeaseClock, heartbeat: _Heartbeat) -> RunOutcome:
        """Stopping before the run started: hand it back to the queue (no retry is counted). A server
        without the release call gets the run ended `aborted` instead, as before it had one."""
        heartbeat.finished.set()  # a heartbeat after the release would only meet a 409
        heartbeat.join(timeout=5.0)
        if heartbeat.lease_lost.is_set():
            return RunOutcome(run_id, "lease_lost", heartbeat.lease_lost_reason, False)
        why = self.stop_reason or "stop requested"
        try:
            self.client.release(run_id, token, deadline=lease.deadline)
        except LeaseLostError as exc:
            log.warning("run %s: release refused, lease lost: %s", run_id, exc.detail)
            return RunOutcome(run_id, "lease_lost", f"release refused: {exc.detail}", False)
        except GaveUp as exc:  # the lease runs out and the server interrupts (and retries) the run
            log.warning("run %s: release gave up: %s", run_id, exc)
            return RunOutcome(run_id, "lease_lost", str(exc), False)
        except ApiError as exc:
            log.warning("run %s: release refused (%s); ending it aborted instead", run_id, exc)
            reason = f"worker stopped before the run started ({why}); the rig never moved"
            return self._finish(
                run_id, token, lease, heartbeat, "aborted", reason, [], _empty_recording(), {}
            )
        log.info("run %s released back to the queue before it started (%s)", run_id, why)
        self.on_event("released", {"run_id": run_id})
        return RunOutcome(run_id, "released", f"released to the queue before it started ({why})", False)

    def _prepare(
        self, claim: dict[str, Any], run_id: int, rig: dict[str, Any], lease: _LeaseClock
    ) -> tuple[RigSession, RunSpec] | str:
        """Download the reference, open the session, pre-flight; a string is the refusal reason."""
        try:
            data = self.client.download(claim["reference_samples_url"], deadline=lease.deadline)
            reference = ReferenceSamples.from_npz_bytes(data)
        except ApiError as exc:
            return f"pre-flight: reference could not be downloaded: {exc}"
        except GaveUp as exc:
            return f"pre-flight: reference could not be downloaded: {exc}"
        except ValueError as exc:
            return f"pre-flight: {exc}"
        run_limits = claim.get("limits") or (claim.get("run") or {}).get("limits")
        try:
            limits = supervisor_limits(rig, run_limits)
        except ValueError as exc:
            return f"pre-flight: invalid limits: {exc}"
        controller = claim.get("controller") or {}
        spec = RunSpec(
            run_id=run_id,
            reference=reference,
            rig=rig,
            controller_kind=str(
                controller.get("kind", (claim.get("run") or {}).get("controller_kind", "adaptive"))
            ),
            gains=dict(controller.get("gains") or {}),
            limits=limits,
            plant=claim.get("plant"),
            imperfections=dict(rig.get("imperfections") or {}),
        )
        try:
            session = self.backend.open(spec)
        except BackendUnavailable as exc:
            return f"pre-flight: rig not available: {exc}"
        except ValueError as exc:
            return f"pre-flight: the rig backend refused the run: {exc}"
        if self._latched is not None:
            refusal = self._reset_latch(session)
            if refusal:
                session.close()
                return refusal
        report = run_preflight(
            reference,
            preflight_envelope(rig, run_limits, LOOP_RATE_HZ),
            session.readiness(),
            session.measure(),
        )
        self.on_event("preflight", {"run_id": run_id, "checks": report.as_dict()})
        if not report.ok:
            session.close()
            return f"pre-flight refused: {report.reason}"
        return session, spec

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

    def _drive(
        self, session: RigSession, spec: RunSpec, run_id: int, heartbeat: _Heartbeat
    ) -> dict[str, Any]:
        """Run the loop in chunks until it ends; requests fade-outs on abort/stop/lease loss."""
        chunk = max(1, int(round(self.config.chunk_s / session.dt_s)))
        metrics = _RunningMetrics()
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
            self._publish(session, spec, run_id, fraction, elapsed, eta, live)
            if ran == 0 and session.tick == before and not session.done:
                raise RuntimeError("rig session made no progress")  # a backend bug; never spin
            if self.config.real_time:
                ahead = wall0 + session.tick * session.dt_s - time.monotonic()
                if ahead > 0:
                    time.sleep(ahead)
        return metrics.as_dict()

    def _publish(
        self,
        session: RigSession,
        spec: RunSpec,
        run_id: int,
        fraction: float,
        elapsed: float,
        eta: float | None,
        live: dict[str, Any],
    ) -> None:
        if self.live_view is None:
            return
        window = session.window(min(session.tick, 2000))
        self.live_view.publish(
            {
                "run_id": run_id,
                "rig_name": self.config.rig_name,
                "mid_stroke_m": float(spec.reference.x_m[0].mean()),
                "stroke_m": float((spec.rig.get("geometry") or {}).get("stroke_m", 0.125)),
                "wheelbase_m": float((spec.rig.get("geometry") or {}).get("wheelbase_m", 1.145)),
                "fraction": fraction,
                "elapsed_s": elapsed,
                "eta_s": eta,
                "metrics": live,
                "window": window,
            }
        )

    def _finish(
        self,
        run_id: int,
        token: str,
        lease: _LeaseClock,
        heartbeat: _Heartbeat,
        status: str,
        reason: str,
        events: list[dict[str, Any]],
        recording: RunRecording,
        metrics: dict[str, Any],
    ) -> RunOutcome:
        """Upload the result with retries while the heartbeat keeps the lease alive."""
        if heartbeat.lease_lost.is_set():
            return RunOutcome(run_id, "lease_lost", heartbeat.lease_lost_reason, False)
        meta = {
            "lease_token": token,
            "status": status,
            "reason": reason,
            "safety_events": events,
            "live_metrics": _json_safe(metrics),
        }
        log.info("run %s %s%s", run_id, status, f": {reason}" if reason else "")
        try:
            self.client.upload_result(run_id, meta, recording.to_npz_bytes(), deadline=lease.deadline)
        except LeaseLostError as exc:
            log.warning("run %s: upload rejected, lease lost: %s", run_id, exc.detail)
            return RunOutcome(run_id, "lease_lost", f"upload rejected: {exc.detail}", False)
        except GaveUp as exc:
            log.warning("run %s: upload gave up: %s", run_id, exc)
            return RunOutcome(run_id, "lease_lost", str(exc), False)
        except ApiError as exc:
            if status == "completed" and exc.status == 422:
                # the recording contradicts `completed` (no ticks, non-finite feedback): keep it, as failed
                log.error("run %s: server refused the result as completed: %s", run_id, exc.detail)
                why = f"the server refused the result as completed: {exc.detail}"
                return self._finish(
                    run_id, token, lease, heartbeat, "failed", why, events, recording, metrics
                )
            log.error("run %s: upload refused: %s", run_id, exc)
            return RunOutcome(run_id, status, f"upload refused: {exc}", False)
        self.on_event("uploaded", {"run_id": run_id, "status": status, "reason": reason})
        return RunOutcome(run_id, status, reason, True)


def _verdict(session: RigSession, stop_reason: str = "") -> tuple[str, str]:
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


def _empty_recording() -> RunRecording:
    z = np.zeros((0, 2))
    return RunRecording(
        t_s=np.zeros(0), ref_x_m=z, ref_v_m_s=z, ref_a_m_s2=z, x_m=z, p_a_pa=z, p_b_pa=z, u_v=z
    )


def _json_safe(value: Any) -> Any:
    """NaN/inf -> None so the meta is valid JSON."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
