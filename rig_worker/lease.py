"""The lease of the run in flight: a local estimate of its expiry and the heartbeat that renews it.

The heartbeat runs in its own thread and only raises flags for the main loop: an abort the
operator requested on the server, or a lease lost (a 409, or no renewal in time). A failure of
the thread itself is a failed side task, which stops the worker (`on_failure`).
"""

from __future__ import annotations

import logging
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

from rig_worker.client import GaveUp, LeaseLostError, WorkerClient

log = logging.getLogger("roadlab.worker")


class LeaseClock:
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


class Heartbeat(threading.Thread):
    """Heartbeats the run in flight; flags abort requests and lost leases for the main loop."""

    def __init__(
        self,
        client: WorkerClient,
        run_id: int,
        token: str,
        lease: LeaseClock,
        interval_s: float,
        on_failure: Callable[[str], None],
    ) -> None:
        super().__init__(name=f"heartbeat-run-{run_id}", daemon=True)
        self.client = client
        self.run_id = run_id
        self.token = token
        self.lease = lease
        self.interval_s = interval_s
        self.on_failure = on_failure
        self.progress: dict[str, Any] | None = None  # replaced whole by the main loop (atomic)
        self.finished = threading.Event()
        self.abort_requested = threading.Event()
        self.lease_lost = threading.Event()
        # set by the main loop while it uploads the result: the server ends the lease when it accepts
        # it, so a heartbeat refused meanwhile is expected, and the upload's own answer decides
        self.uploading = threading.Event()
        self.lease_lost_reason = ""
        self.error: BaseException | None = None

    def stop(self) -> None:
        """Stop heartbeating (idempotent); waits a moment for a request in flight."""
        self.finished.set()
        if self.is_alive():
            self.join(timeout=5.0)

    def run(self) -> None:
        try:
            while not self.finished.wait(self.interval_s):
                sent_at = time.monotonic()
                try:
                    resp = self.client.heartbeat(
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
            self.on_failure(f"heartbeat task failed: {exc.__class__.__name__}: {exc}")

    def _lost(self, reason: str) -> None:
        self.lease_lost_reason = reason
        self.lease_lost.set()
        if self.uploading.is_set():
            log.info("run %s: heartbeat refused while the result is uploaded (%s)", self.run_id, reason)
        else:
            log.warning("run %s: %s; stopping (fade out), nothing will be uploaded", self.run_id, reason)
