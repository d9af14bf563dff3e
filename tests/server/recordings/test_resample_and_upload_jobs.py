"""Resampling a stored recording into a new one (POST /api/recordings/{id}/resample), the 409 of a
re-upload with resample=true pointing there, and uploads read as background jobs (?async=true, or
files past ROADLAB_UPLOAD_JOB_MIN_BYTES) with the same answers as the synchronous upload."""

from __future__ import annotations

import io
import time
from typing import Any

import numpy as np
import pytest

from server.recordings.readers import read_recording
from tests.server.recordings.test_api import csv_bytes, upload


def _poll(client: Any, url: str, timeout_s: float = 120.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    seen: list[float] = []
    while time.monotonic() < deadline:
        job = client.get(url).json()
        seen.append(job["progress"])
        if job["state"] in ("succeeded", "failed", "cancelled"):
            job["progress_seen"] = seen
            return job
        time.sleep(0.05)
    raise AssertionError(f"{url} did not end within {timeout_s} s")


def _samples(client: Any, rid: int, name: str) -> dict[str, Any]:
    return client.get(f"/api/recordings/{rid}/channels/{name}/samples?max_points=100000").json()


def test_resample_a_stored_irregular_recording_into_a_new_one(client) -> None:  # type: ignore[no-untyped-def]
    raw = csv_bytes(n=600, irregular=True, seed=4)
    src = upload(client, raw, "phone.csv", road_surface="cobblestones", speed_m_s="5.5").json()
    assert not src["channels"][0]["uniform"]
    # the identical file again with resample=true: 409, and the answer says where to resample it
    again = upload(client, raw, "phone.csv", resample="true")
    assert again.status_code == 409
    detail = again.json()["detail"]
    assert (
        detail["existing_id"] == src["id"]
        and detail["resample_url"] == f"/api/recordings/{src['id']}/resample"
    )
    assert "resample" in detail["message"]

    r = client.post(f"/api/recordings/{src['id']}/resample", json={})
    assert r.status_code == 201, r.text
    copy = r.json()
    assert copy["id"] != src["id"] and copy["name"] == "phone (resampled to its median rate)"
    assert copy["road_surface"] == "cobblestones" and copy["speed_m_s"] == 5.5
    assert {"resampled", "irregular_time"} <= set(copy["quality"]["flags"])
    assert copy["file_metadata"]["resampled_from"] == {"recording_id": src["id"], "rate_hz": None}
    t_src = np.loadtxt(io.BytesIO(raw), delimiter=",", skiprows=1)[:, 0]
    native = 1 / np.median(np.diff(t_src))
    for ch_src, ch in zip(src["channels"], copy["channels"], strict=True):
        assert (
            ch["uniform"] and ch["unit"] == ch_src["unit"] and ch["original_unit"] == ch_src["original_unit"]
        )
        assert ch["sample_rate_hz"] == pytest.approx(native, rel=1e-9)
        # oracle: linear interpolation of the stored (float32, SI) samples on the uniform grid
        before = _samples(client, src["id"], ch["name"])
        after = _samples(client, copy["id"], ch["name"])
        grid = np.asarray(after["t"])
        np.testing.assert_allclose(np.diff(grid), 1 / native, rtol=1e-6)
        expected = np.interp(grid, before["t"], before["value"])
        np.testing.assert_allclose(after["value"], expected, rtol=1e-6, atol=1e-5)
    # the source is unchanged and still there
    assert client.get(f"/api/recordings/{src['id']}").json()["channels"] == src["channels"]
    # the same copy twice: 409 naming it; a uniform copy has nothing to resample
    twice = client.post(f"/api/recordings/{src['id']}/resample", json={})
    assert twice.status_code == 409 and twice.json()["detail"]["existing_id"] == copy["id"]
    nothing = client.post(f"/api/recordings/{copy['id']}/resample", json={})
    assert nothing.status_code == 422 and "uniform time base already" in nothing.json()["detail"]
    # another rate: polyphase; the rear channel is an exact 10 Hz cosine in m/s^2
    r = client.post(f"/api/recordings/{src['id']}/resample", json={"rate_hz": 500, "name": "at 500 Hz"})
    assert r.status_code == 201, r.text
    at500 = r.json()
    assert at500["name"] == "at 500 Hz" and at500["channels"][1]["sample_rate_hz"] == pytest.approx(
        500, rel=1e-3
    )
    rear = _samples(client, at500["id"], "az_rear")
    t, v = np.asarray(rear["t"]), np.asarray(rear["value"])
    inner = slice(40, -40)  # polyphase edge effects
    np.testing.assert_allclose(v[inner], np.cos(2 * np.pi * 10 * t[inner]), atol=0.03)
    for bad, status in (({"rate_hz": 0}, 422), ({"rate_hz": "x"}, 422), ({"bogus": 1}, 422)):
        assert client.post(f"/api/recordings/{src['id']}/resample", json=bad).status_code == status
    assert client.post("/api/recordings/999999/resample", json={}).status_code == 404


def test_upload_as_a_job_answers_like_the_synchronous_upload(client, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    raw = csv_bytes(n=2000, seed=8)
    r = client.post(
        "/api/recordings?async=true", files={"file": ("ride.csv", raw)}, data={"units": '{"*": "g"}'}
    )
    assert r.status_code == 202, r.text
    job = r.json()
    assert job["kind"] == "recording_upload" and r.headers["location"] == job["url"]
    done = _poll(client, job["url"])
    assert done["state"] == "succeeded", done
    rec = client.get(done["result"]["url"]).json()
    assert rec["name"] == "ride" and rec["original_filename"] == "ride.csv" and rec["size_bytes"] == len(raw)
    parsed = read_recording(io.BytesIO(raw), "ride.csv")
    for ch, ref in zip(rec["channels"], parsed.channels, strict=True):
        assert ch["name"] == ref.name and ch["unit"] == ref.unit and ch["n_samples"] == ref.n_samples
        got = np.asarray(_samples(client, rec["id"], ch["name"])["value"])
        np.testing.assert_allclose(got, ref.samples.astype(np.float32), rtol=0, atol=0)
    # the same file again: 409 at once (before any job), with the recording's id
    dup = client.post("/api/recordings?async=true", files={"file": ("ride.csv", raw)})
    assert dup.status_code == 409 and dup.json()["detail"]["existing_id"] == rec["id"]
    # a refusal while reading: the job fails with what the synchronous upload answers
    sync = upload(client, b"AccZ\n1\n2\n3\n", "one.csv")
    assert sync.status_code == 422
    r = client.post("/api/recordings?async=true", files={"file": ("one.csv", b"AccZ\n1\n2\n3\n")})
    failed = _poll(client, r.json()["url"])
    assert failed["state"] == "failed" and failed["error"] == {
        "status_code": 422,
        "detail": sync.json()["detail"],
    }
    # a large file (here: past a lowered threshold) is a job even without ?async=true; the request
    # still answers 201 with the recording when the job ends within the inline wait
    from server.config import get_settings

    monkeypatch.setenv("ROADLAB_UPLOAD_JOB_MIN_BYTES", "1000")
    get_settings.cache_clear()
    big = upload(client, csv_bytes(n=3000, seed=9), "big.csv")
    assert big.status_code == 201, big.text
    jobs = client.get("/api/jobs", params={"state": "succeeded"}).json()["items"]
    assert any(j["kind"] == "recording_upload" and j["result"]["id"] == big.json()["id"] for j in jobs)
