"""Background jobs (issue 15): fits and references computed in a child process, polled, cancelled,
killed at their time and memory limits, with the synchronous answers unchanged."""

from __future__ import annotations

import time
from typing import Any

import pytest

from tests.server.fits.recording_helpers import create_fit, upload_recording

SLOW_FIT = {"channel": "az_front", "k": 900}  # minutes of CPU on 20 s at 256 Hz (k = 300: 12 s)


def _poll(client: Any, url: str, timeout_s: float = 60.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        job = client.get(url).json()
        if job["state"] in ("succeeded", "failed", "cancelled"):
            return job
        time.sleep(0.05)
    raise AssertionError(f"job {url} did not end within {timeout_s} s: {job}")


def _fits(client: Any, recording_id: int) -> list[dict[str, Any]]:
    return client.get(f"/api/recordings/{recording_id}/fits").json()["items"]


def test_async_fit_is_a_job_whose_result_is_the_same_fit(client) -> None:
    rec = upload_recording(client)
    inline = create_fit(client, rec)  # no async: 201 with the fit, as before jobs existed
    r = client.post(f"/api/recordings/{rec}/fits?async=true", json={"channel": "az_front", "k": 3})
    assert r.status_code == 202, r.text
    job = r.json()
    assert r.headers["location"] == job["url"] == f"/api/jobs/{job['id']}"
    assert job["kind"] == "fit" and job["state"] in ("queued", "running", "succeeded")
    done = _poll(client, job["url"])
    assert done["state"] == "succeeded" and done["progress"] == 1.0 and done["eta_s"] == 0.0
    assert done["error"] is None
    fit = client.get(done["result"]["url"]).json()
    assert done["result"]["url"] == f"/api/fits/{done['result']['id']}"
    assert fit["r2"] == pytest.approx(inline["r2"], rel=1e-12)
    assert fit["frequencies_hz"] == pytest.approx(inline["frequencies_hz"], rel=1e-12)
    # Prefer: respond-async works the same
    r = client.post(
        f"/api/recordings/{rec}/fits",
        json={"channel": "az_rear", "k": 2},
        headers={"Prefer": "respond-async"},
    )
    assert r.status_code == 202 and _poll(client, r.json()["url"])["state"] == "succeeded"
    listed = client.get("/api/jobs", params={"state": "succeeded"}).json()
    assert {j["id"] for j in listed["items"]} >= {job["id"], r.json()["id"]}


def test_a_failing_job_answers_the_synchronous_error_and_records_it(client) -> None:
    rec = upload_recording(client)
    # an unknown channel is refused before any job is queued, also when asked for a job
    for suffix in ("", "?async=true"):
        r = client.post(f"/api/recordings/{rec}/fits{suffix}", json={"channel": "nope", "k": 3})
        assert r.status_code == 404 and "nope" in r.text, r.text
    assert client.get("/api/jobs").json()["total"] == 0
    # a refusal found while computing (windows of 1e-9 s): the synchronous error, and the job's record
    tiny = {"channel": "az_front", "segmented": True, "window_s": 1e-9, "overlap_s": 1e-10}
    r = client.post(f"/api/recordings/{rec}/fits", json=tiny)
    assert r.status_code == 422 and "window" in r.text, r.text
    r = client.post(f"/api/recordings/{rec}/fits?async=true", json=tiny)
    done = _poll(client, r.json()["url"])
    assert done["state"] == "failed"
    assert done["error"]["status_code"] == 422 and "window" in str(done["error"]["detail"])
    assert client.get("/api/jobs/999999").status_code == 404


@pytest.mark.serial  # a job process killed within seconds
def test_cancel_kills_a_running_fit_and_stores_nothing(client) -> None:
    rec = upload_recording(client)
    job = client.post(f"/api/recordings/{rec}/fits?async=true", json=SLOW_FIT).json()
    deadline = time.monotonic() + 30
    while client.get(job["url"]).json()["state"] != "running":
        assert time.monotonic() < deadline
        time.sleep(0.05)
    started = time.monotonic()
    r = client.post(f"{job['url']}/cancel")
    assert r.status_code == 200, r.text
    done = _poll(client, job["url"], timeout_s=15)
    assert done["state"] == "cancelled" and time.monotonic() - started < 10
    assert _fits(client, rec) == []
    assert client.post(f"{job['url']}/cancel").json()["state"] == "cancelled"  # idempotent
    # while it ran the API answered at once
    assert client.get("/api/health").status_code == 200


def test_cancel_of_a_finished_job_is_409(client) -> None:
    rec = upload_recording(client)
    job = client.post(f"/api/recordings/{rec}/fits?async=true", json={"channel": "az_front", "k": 2}).json()
    assert _poll(client, job["url"])["state"] == "succeeded"
    assert client.post(f"{job['url']}/cancel").status_code == 409


@pytest.mark.serial  # a job process killed within seconds
def test_a_job_past_its_time_limit_is_killed_with_a_clear_422(client, monkeypatch) -> None:
    from server.config import get_settings

    rec = upload_recording(client)
    monkeypatch.setenv("ROADLAB_JOB_TIMEOUT_S", "1.0")
    get_settings.cache_clear()
    started = time.monotonic()
    r = client.post(f"/api/recordings/{rec}/fits", json=SLOW_FIT)
    assert r.status_code == 422, r.text
    assert "time limit of 1 s" in r.json()["detail"] and "ROADLAB_JOB_TIMEOUT_S" in r.json()["detail"]
    assert time.monotonic() - started < 20
    assert _fits(client, rec) == []


def test_a_job_past_its_memory_limit_is_killed_with_a_clear_422(client, monkeypatch) -> None:
    from server.config import get_settings

    rec = upload_recording(client)
    monkeypatch.setenv("ROADLAB_JOB_MEMORY_MB", "64")  # below what the numerics process itself holds
    get_settings.cache_clear()
    r = client.post(f"/api/recordings/{rec}/fits", json=SLOW_FIT)
    assert r.status_code == 422, r.text
    assert "memory limit of 64 MiB" in r.json()["detail"]
    assert _fits(client, rec) == []


def test_reference_upload_and_creation_run_as_jobs(client) -> None:
    rec = upload_recording(client)
    fit = create_fit(client, rec)
    r = client.post("/api/references?async=true", json={"front_fit_id": fit["id"], "scale_to_fit": True})
    assert r.status_code == 202, r.text
    done = _poll(client, r.json()["url"])
    assert done["state"] == "succeeded", done
    assert client.get(done["result"]["url"]).json()["front_fit_id"] == fit["id"]
