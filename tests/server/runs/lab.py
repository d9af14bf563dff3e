"""Test helpers for rigs/runs/campaigns/reports/workers: references in the DB, recordings, a worker driver."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from roadlab_core.wire.run_recording import RunRecording
from server.db import new_session, utcnow
from tests.auth_support import worker_headers, worker_headers_for_run

MID_M = 0.0625  # default rig mid-stroke [m]


def usage(
    *,
    x_min_m: float = MID_M - 0.02,
    x_max_m: float = MID_M + 0.02,
    v_m_s: float = 0.1,
    a_m_s2: float = 10.0,
    duration_s: float = 3.0,
) -> dict[str, Any]:
    """A ReferenceUsage-like dict with the peaks the envelope check reads."""
    return {
        "duration_s": duration_s,
        "x_min_m": [x_min_m, x_min_m],
        "x_max_m": [x_max_m, x_max_m],
        "peak_velocity_m_s": [v_m_s, v_m_s],
        "peak_acceleration_m_s2": [a_m_s2, a_m_s2],
    }


def make_reference(duration_s: float = 3.0, **peaks: float) -> int:
    """Insert a rig reference row directly (as the references service would store it); its id."""
    from server.references.models import RigReference

    session = new_session()
    try:
        ref = RigReference(
            name="test reference",
            kind="upload",
            rear_delay_s=0.0,
            envelope={},
            options={},
            parameters={},
            usage=usage(duration_s=duration_s, **peaks),
            duration_s=duration_s,
            created_at=utcnow(),
        )
        session.add(ref)
        session.commit()
        return ref.id
    finally:
        session.close()


def make_recording(
    n: int = 2000,
    rate_hz: float = 1000.0,
    error_amp_m: float = 1e-3,
    freq_hz: float = 2.0,
    theta: float = 1.0,
) -> RunRecording:
    """Sine reference about mid-stroke, measured = reference minus a cosine error of error_amp_m."""
    t = np.arange(n) / rate_hz
    s = np.sin(2 * np.pi * freq_hz * t)
    ref = MID_M + 0.01 * np.column_stack([s, 0.8 * s])
    x = ref - error_amp_m * np.column_stack([np.cos(2 * np.pi * freq_hz * t)] * 2)
    u = np.column_stack([0.5 * s, -0.25 * s])
    th = np.full((n, 2, 3), theta)
    th[:, :, 2] = np.linspace(1.0, theta, n)[:, None]
    return RunRecording(
        t_s=t,
        ref_x_m=ref,
        ref_v_m_s=np.gradient(ref, t, axis=0) if n > 1 else np.zeros((n, 2)),
        ref_a_m_s2=np.zeros((n, 2)),
        x_m=x,
        p_a_pa=np.full((n, 2), 5e6),
        p_b_pa=np.full((n, 2), 4e6),
        u_v=u,
        theta=th,
        theta_names=("f1", "f2", "f3"),
        theta_true=np.ones((2, 3)),
    )


def configure(monkeypatch: pytest.MonkeyPatch, **settings: Any) -> None:
    """Set ROADLAB_* settings before the app is built (use before requesting `client`)."""
    from server.config import get_settings

    for key, value in settings.items():
        monkeypatch.setenv(f"ROADLAB_{key.upper()}", str(value))
    get_settings.cache_clear()


class Lab:
    """A thin driver of the REST API: what an operator and a worker would send."""

    def __init__(self, client: Any) -> None:
        self.c = client
        self._worker_rigs: dict[int, str] = {}  # worker id -> its rig's name (for its worker token)

    def worker_headers(self, rig_name: str) -> dict[str, str]:
        """A worker token bound to `rig_name`: only such a token may call the worker protocol."""
        return worker_headers(rig_name)

    def adopt_worker(self, worker_id: int, rig_name: str) -> None:
        """A worker registered elsewhere: claim for it with its rig's worker token."""
        self._worker_rigs[worker_id] = rig_name

    def run_headers(self, run_id: int) -> dict[str, str]:
        """The worker token of the run's rig."""
        return worker_headers_for_run(self.c, run_id)

    def rig(self, name: str = "sim-1", kind: str = "sim", **fields: Any) -> dict[str, Any]:
        body = {"name": name, "kind": kind, **fields}
        if kind == "udp":
            body.setdefault("link_address", "127.0.0.1:9000")
        r = self.c.post("/api/rigs", json=body)
        assert r.status_code == 201, r.text
        return r.json()

    def run(self, rig_id: int, reference_id: int, **fields: Any) -> dict[str, Any]:
        r = self.c.post("/api/runs", json={"rig_id": rig_id, "reference_id": reference_id, **fields})
        assert r.status_code == 201, r.text
        return r.json()

    def get_run(self, run_id: int) -> dict[str, Any]:
        r = self.c.get(f"/api/runs/{run_id}")
        assert r.status_code == 200, r.text
        return r.json()

    def register(self, rig_name: str = "sim-1", kind: str = "sim") -> int:
        r = self.c.post(
            "/api/workers/register",
            json={
                "rig_name": rig_name,
                "rig_kind": kind,
                "hostname": "test",
                "pid": 1,
                "software_version": "t",
            },
            headers=self.worker_headers(rig_name),
        )
        assert r.status_code == 201, r.text
        worker_id = int(r.json()["worker_id"])
        self._worker_rigs[worker_id] = rig_name
        return worker_id

    def claim(self, worker_id: int) -> dict[str, Any] | None:
        rig_name = self._worker_rigs.get(worker_id)
        headers = self.worker_headers(rig_name) if rig_name else None
        r = self.c.post(f"/api/workers/{worker_id}/claim", headers=headers)
        assert r.status_code in (200, 204), r.text
        return None if r.status_code == 204 else r.json()

    def start(self, run_id: int, token: str) -> Any:
        return self.c.post(
            f"/api/runs/{run_id}/start", json={"lease_token": token}, headers=self.run_headers(run_id)
        )

    def heartbeat(self, run_id: int, token: str, **progress: Any) -> Any:
        body: dict[str, Any] = {"lease_token": token}
        if progress:
            body["progress"] = progress
        return self.c.post(f"/api/runs/{run_id}/heartbeat", json=body, headers=self.run_headers(run_id))

    def upload(
        self,
        run_id: int,
        token: str,
        status: str = "completed",
        recording: RunRecording | bytes | None = None,
        reason: str | None = None,
        safety_events: list[dict[str, Any]] | None = None,
    ) -> Any:
        rec = make_recording() if recording is None else recording
        data = rec if isinstance(rec, bytes) else rec.to_npz_bytes()
        meta = {
            "lease_token": token,
            "status": status,
            "reason": reason,
            "safety_events": safety_events or [],
        }
        return self.c.post(
            f"/api/runs/{run_id}/result",
            data={"meta": json.dumps(meta)},
            files={"recording": ("recording.npz", data, "application/octet-stream")},
            headers=self.run_headers(run_id),
        )

    def execute_next(
        self, worker_id: int, status: str = "completed", recording: RunRecording | None = None
    ) -> dict[str, Any] | None:
        """Claim, start and finish one run with `status`; the claim (None if nothing was claimable)."""
        claim = self.claim(worker_id)
        if claim is None:
            return None
        run_id, token = claim["run"]["id"], claim["lease_token"]
        assert self.start(run_id, token).status_code == 200
        r = self.upload(
            run_id,
            token,
            status=status,
            recording=recording,
            reason=None if status == "completed" else "test",
        )
        assert r.status_code == 200, r.text
        return claim
