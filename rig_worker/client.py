"""REST client of the worker protocol (docs/worker-protocol.md) with retries and backoff.

Transport errors and 5xx are retried with exponential backoff until a deadline (for calls
fenced by a lease: until the lease would be lost; otherwise until the worker stops), so a
server restart mid-run does not lose the run. A 409 on a fenced call raises `LeaseLostError`;
any other 4xx raises `ApiError` with the server's reason and is never retried.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import httpx

log = logging.getLogger("roadlab.worker.client")


UPLOAD_CONFIRM_S = 600.0  # keep retrying a result upload this long for the server's answer [s]
# ... but only this long (or to the lease's end) once the worker is stopping: past the lease's end
# (15 s by default) the server ends the run `interrupted` and refuses the upload anyway, and a
# worker whose demo or service manager is gone must not linger [s]
STOPPING_UPLOAD_CONFIRM_S = 20.0
UPLOAD_TIMEOUT_S = 120.0  # one upload attempt may take this long (a large recording, a busy server) [s]


class ApiError(Exception):
    """The server refused a request (4xx): `status` and the server's `detail`."""

    def __init__(self, status: int, detail: Any, what: str) -> None:
        super().__init__(f"{what}: HTTP {status}: {detail}")
        self.status = status
        self.detail = detail


class LeaseLostError(ApiError):
    """409 on a lease-fenced call: stop driving, upload nothing."""


class GaveUp(Exception):
    """Retries ran out (deadline passed or the worker is stopping) without an answer from the server."""


@dataclass(frozen=True)
class Backoff:
    """Exponential backoff between retries [s]."""

    first_s: float = 0.1
    factor: float = 2.0
    max_s: float = 2.0

    def delays(self) -> Any:
        d = self.first_s
        while True:
            yield d
            d = min(d * self.factor, self.max_s)


def _detail(resp: httpx.Response) -> Any:
    try:
        body = resp.json()
    except (json.JSONDecodeError, ValueError):
        return resp.text[:500]
    return body.get("detail", body) if isinstance(body, dict) else body


class WorkerClient:
    """One worker's view of the server. Thread-safe (httpx.Client is)."""

    def __init__(
        self,
        base_url: str,
        *,
        http: httpx.Client | None = None,
        timeout_s: float = 10.0,
        backoff: Backoff = Backoff(),
        stop: threading.Event | None = None,
        token: str | None = None,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self.http = http or httpx.Client(base_url=self.base_url, timeout=timeout_s)
        # the worker token (rig-bound): sent with every request, also on a shared `http` client
        self.auth_headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.backoff = backoff
        self.stop = stop or threading.Event()

    def close(self) -> None:
        self.http.close()

    # ---- plumbing ----------------------------------------------------------------------------
    def _request(
        self,
        what: str,
        method: str,
        url: str,
        *,
        deadline: Callable[[], float] | None = None,
        fenced: bool = False,
        stoppable: bool = True,
        **kwargs: Any,
    ) -> httpx.Response:
        """Send with retries on transport errors and 5xx until `deadline()` (monotonic s) passes.

        stoppable: give up as soon as the worker's stop event is set (not for uploads of a
        finished run, which must still get through).
        """
        delays = self.backoff.delays()
        attempt = 0
        while True:
            attempt += 1
            try:
                resp = self.http.request(method, url, headers=self.auth_headers, **kwargs)
            except httpx.TransportError as exc:
                problem = f"{exc.__class__.__name__}: {exc}"
            else:
                if resp.status_code < 400:
                    return resp
                if resp.status_code < 500:
                    cls = LeaseLostError if (fenced and resp.status_code == 409) else ApiError
                    raise cls(resp.status_code, _detail(resp), what)
                problem = f"HTTP {resp.status_code}: {_detail(resp)}"
            delay = next(delays)
            limit = deadline() if deadline else float("inf")
            remaining = limit - time.monotonic()
            if remaining <= 0.0:
                raise GaveUp(f"{what}: no answer before the deadline after {attempt} attempts ({problem})")
            delay = min(delay, remaining)  # one last attempt right at the deadline
            if stoppable and self.stop.is_set():
                raise GaveUp(f"{what}: worker stopping ({problem})")
            log.warning("%s failed (%s); retrying in %.2f s", what, problem, delay)
            if stoppable:
                self.stop.wait(delay)
            else:
                time.sleep(delay)

    # ---- protocol ----------------------------------------------------------------------------
    def register(
        self, rig_name: str, rig_kind: str, hostname: str, pid: int, software_version: str
    ) -> dict[str, Any]:
        body = {
            "rig_name": rig_name,
            "rig_kind": rig_kind,
            "hostname": hostname,
            "pid": pid,
            "software_version": software_version,
        }
        return self._request("register", "POST", "/api/workers/register", json=body).json()

    def claim(self, worker_id: int) -> dict[str, Any] | None:
        resp = self._request("claim", "POST", f"/api/workers/{worker_id}/claim")
        if resp.status_code == 204 or not resp.content:
            return None
        return resp.json()

    def download(self, url: str, *, deadline: Callable[[], float]) -> bytes:
        return self._request("download reference", "GET", url, deadline=deadline, fenced=False).content

    def start(self, run_id: int, token: str, *, deadline: Callable[[], float]) -> dict[str, Any]:
        return self._request(
            "start",
            "POST",
            f"/api/runs/{run_id}/start",
            json={"lease_token": token},
            deadline=deadline,
            fenced=True,
        ).json()

    def release(self, run_id: int, token: str, *, deadline: Callable[[], float]) -> dict[str, Any]:
        """Hand a claimed, never started run back to the queue. Not stoppable: it is what a
        stopping worker sends, and without it the run would wait out its lease."""
        return self._request(
            "release",
            "POST",
            f"/api/runs/{run_id}/release",
            json={"lease_token": token},
            deadline=deadline,
            fenced=True,
            stoppable=False,
        ).json()

    def heartbeat(
        self, run_id: int, token: str, progress: dict[str, Any] | None, *, deadline: Callable[[], float]
    ) -> dict[str, Any]:
        body: dict[str, Any] = {"lease_token": token}
        if progress is not None:
            body["progress"] = progress
        return self._request(
            "heartbeat",
            "POST",
            f"/api/runs/{run_id}/heartbeat",
            json=body,
            deadline=deadline,
            fenced=True,
            stoppable=False,
        ).json()

    def upload_result(
        self, run_id: int, meta: dict[str, Any], recording: bytes, *, deadline: Callable[[], float]
    ) -> dict[str, Any]:
        """Upload until the server answers: a timed-out attempt may have been stored, and the server
        treats a repeat with the same lease token and content as the same upload (`duplicate`), so
        retrying is safe. Transport errors and 5xx are retried past the lease deadline, for up to
        UPLOAD_CONFIRM_S: only the server can say whether the lease is gone (409) or the result is in;
        once the worker is stopping, for up to STOPPING_UPLOAD_CONFIRM_S after the stop (or the lease's end)."""
        files = {"recording": ("recording.npz", recording, "application/octet-stream")}
        confirm_until = time.monotonic() + UPLOAD_CONFIRM_S
        stop_seen: list[float] = []

        def until() -> float:
            # a stopping worker (SIGTERM, its parent gone: roadlab_core.cli) gives the server
            # STOPPING_UPLOAD_CONFIRM_S more, not ten minutes: then the lease expires and the server
            # ends the run `interrupted` (a physical rig's is never retried), and no worker lingers
            limit = max(deadline(), confirm_until)
            if self.stop.is_set():
                if not stop_seen:
                    stop_seen.append(time.monotonic())
                limit = min(limit, max(deadline(), stop_seen[0] + STOPPING_UPLOAD_CONFIRM_S))
            return limit

        resp = self._request(
            "upload result",
            "POST",
            f"/api/runs/{run_id}/result",
            data={"meta": json.dumps(meta, allow_nan=False)},
            files=files,
            deadline=until,
            fenced=True,
            stoppable=False,
            timeout=httpx.Timeout(UPLOAD_TIMEOUT_S, connect=10.0),
        )
        return resp.json() if resp.content else {}
