"""Synthetic recordings for the fits/references API tests: known sinusoids, uploaded through the real API."""

from __future__ import annotations

import io
import time
from typing import Any

import numpy as np

RATE_HZ = 256.0
DURATION_S = 20.0
# (frequency Hz, amplitude m/s^2, phase rad) per channel: a rig-safe road-like acceleration
FRONT = ((3.0, 2.0, 0.3), (7.3, 1.0, 1.1), (13.1, 0.5, 2.0))
REAR = ((2.6, 1.5, 0.7), (9.2, 0.8, 0.4))


def acceleration(t: np.ndarray, parts: tuple[tuple[float, float, float], ...]) -> np.ndarray:
    return sum(a * np.cos(2 * np.pi * f * t + ph) for f, a, ph in parts)


def displacement(t: np.ndarray, parts: tuple[tuple[float, float, float], ...]) -> np.ndarray:
    """The analytic double integral (no constant or linear term)."""
    return sum(-a / (2 * np.pi * f) ** 2 * np.cos(2 * np.pi * f * t + ph) for f, a, ph in parts)


def recording_csv(seed: int = 0, gain: float = 1.0) -> bytes:
    rng = np.random.default_rng(seed)
    t = np.arange(int(DURATION_S * RATE_HZ)) / RATE_HZ
    front = gain * acceleration(t, FRONT) + rng.normal(0, 0.02, t.size)
    rear = gain * acceleration(t, REAR) + rng.normal(0, 0.02, t.size)
    force = 100 * np.sin(2 * np.pi * 1.5 * t)
    buf = io.StringIO()
    buf.write("t [s],az_front [m/s^2],az_rear [m/s^2],force [N]\n")
    for row in zip(t, front, rear, force, strict=True):
        buf.write(",".join(f"{v:.9g}" for v in row) + "\n")
    return buf.getvalue().encode()


def upload_recording(
    client: Any, *, speed_m_s: float | None = 11.45, seed: int = 0, gain: float = 1.0
) -> int:
    data: dict[str, str] = {"name": f"synthetic {seed}", "road_surface": "cobblestone"}
    if speed_m_s is not None:
        data["speed_m_s"] = str(speed_m_s)
    r = client.post(
        "/api/recordings",
        files={"file": (f"synthetic-{seed}-{gain}.csv", recording_csv(seed, gain), "text/csv")},
        data=data,
    )
    assert r.status_code == 201, r.text
    return int(r.json()["id"])


def create_fit(client: Any, recording_id: int, **params: Any) -> dict[str, Any]:
    body = {"channel": "az_front", "k": 3, **params}
    r = client.post(f"/api/recordings/{recording_id}/fits", json=body)
    return created(client, r)


def created(client: Any, r: Any, timeout_s: float = 300.0) -> dict[str, Any]:
    """The record a job-backed POST created: its 201 body, or (202: still computing, e.g. on a
    loaded machine past ROADLAB_JOB_INLINE_WAIT_S) the record once the job succeeded."""
    if r.status_code == 202:
        deadline = time.monotonic() + timeout_s
        job = r.json()
        while job["state"] in ("queued", "running"):
            assert time.monotonic() < deadline, job
            time.sleep(0.2)
            job = client.get(job["url"]).json()
        assert job["state"] == "succeeded", job
        r = client.get(job["result"]["url"])
        assert r.status_code == 200, r.text
        return r.json()  # type: ignore[no-any-return]
    assert r.status_code == 201, r.text
    return r.json()  # type: ignore[no-any-return]
