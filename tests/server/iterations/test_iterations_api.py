"""Drive iterations through the API against a real database: refusals, and a whole iteration whose runs
are played by a scripted worker on a known linear rig (the oracle: the error must fall to the target).

The scripted rig answers a reference with response = M a(t), a the pistons' commanded acceleration
and M a fixed 2 x 2 coupling (perfect tracking), plus a little measurement noise: a rig whose FRF
is (2 pi f)^2 M, so the identified inverse is close to exact and each update shrinks the error by
about (1 - alpha).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest

from roadlab_core.wire.run_recording import RunRecording
from server.db import new_session
from server.references import service as references
from tests.server.fits.recording_helpers import upload_recording
from tests.server.runs.lab import Lab

COUPLING = np.array([[1.0, 0.15], [0.1, 0.9]])  # response = COUPLING @ piston acceleration
CHANNELS = {"axle_front_acc": "az_front", "axle_rear_acc": "az_rear"}
QUICK = {"identification_s": 10.0, "max_iterations": 3}
WINDOW = {"start_s": 0.0, "end_s": 10.5}  # of the 20 s recording: the shortest target accepted, and quick


@pytest.fixture
def sqlite_client(migrated_sqlite_url: str) -> Any:
    """The API on SQLite only (the whole iteration is the slow case; the refusals run on both backends)."""
    from server.main import create_app
    from tests.auth_support import signed_in_client

    with signed_in_client(create_app(), "admin") as c:
        yield c


def _body(recording_id: int, rig_id: int, **settings: Any) -> dict[str, Any]:
    return {
        "recording_id": recording_id,
        "rig_id": rig_id,
        "channels": CHANNELS,
        "controller": {"kind": "pid"},
        "settings": {**QUICK, **settings},
        **WINDOW,
    }


def _wait(client: Any, iteration_id: int, done: Any, timeout_s: float = 120.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while True:
        it = client.get(f"/api/iterations/{iteration_id}").json()
        if done(it):
            return it
        assert time.monotonic() < deadline, f"iteration {iteration_id} stuck: {it['state']}: {it['message']}"
        time.sleep(0.1)


def _pending_run(it: dict[str, Any]) -> int | None:
    last = it["steps"][-1] if it["steps"] else None
    return last["run_id"] if last and last["run_state"] == "queued" and it["job_id"] is None else None


def _play(lab: Lab, worker_id: int, rng: np.random.Generator, status: str = "completed") -> int:
    """Claim the queued run, play its reference on the scripted linear rig, upload the result."""
    claim = lab.claim(worker_id)
    assert claim is not None
    run_id, token = claim["run"]["id"], claim["lease_token"]
    with new_session(read_only=True) as session:
        s = references.shaped_reference(session, claim["run"]["reference_id"]).sample(1000.0)
    n = s.t_s.size
    response = s.a_m_s2 @ COUPLING.T + rng.normal(0.0, 0.01, (n, 2))
    rec = RunRecording(
        t_s=s.t_s,
        ref_x_m=s.x_m,
        ref_v_m_s=s.v_m_s,
        ref_a_m_s2=s.a_m_s2,
        x_m=s.x_m,
        p_a_pa=np.full((n, 2), 5e6),
        p_b_pa=np.full((n, 2), 4e6),
        u_v=np.zeros((n, 2)),
        theta=np.ones((n, 2, 1)),
        theta_names=("k",),
        theta_true=np.ones((2, 1)),
        response=response,
        response_names=("axle_front_acc", "axle_rear_acc"),
        response_units=("m/s^2", "m/s^2"),
    )
    assert lab.start(run_id, token).status_code == 200
    reason = None if status == "completed" else "following error 21 mm > 20 mm (test)"
    r = lab.upload(run_id, token, status=status, recording=rec, reason=reason)
    assert r.status_code == 200, r.text
    return int(run_id)


def test_an_iteration_replicates_the_target_on_a_known_rig(sqlite_client: Any) -> None:
    c = sqlite_client
    lab = Lab(c)
    rig = lab.rig("sim-it")
    worker = lab.register("sim-it")
    recording_id = upload_recording(c)
    r = c.post("/api/iterations", json=_body(recording_id, rig["id"]))
    assert r.status_code == 201, r.text
    it = r.json()
    assert it["state"] == "queued" and it["progress"] == 0
    rng = np.random.default_rng(5)
    played = []
    while True:
        it = _wait(
            c,
            it["id"],
            lambda x: _pending_run(x) is not None or x["state"] not in ("queued", "identifying", "iterating"),
        )
        if it["state"] not in ("queued", "identifying", "iterating"):
            break
        played.append(_play(lab, worker, rng))
    assert it["state"] == "completed", (it["message"], it["convergence"], it["unmet"])
    assert it["converged"] and it["stop_reason"] == "every target met"
    kinds = [(st["kind"], st["index"]) for st in it["steps"]]
    assert kinds[:3] == [("probe", None), ("identification", None), ("drive", 0)]
    assert [st["run_id"] for st in it["steps"]] == played
    assert all(st["run_state"] == "completed" for st in it["steps"])
    # the first drive at 50 % leaves about half the target; each update with alpha 0.8 about a fifth
    series = it["convergence"]["worst_rms_error"]
    assert 0.35 < series[0] < 0.65
    assert all(b < 0.7 * a for a, b in zip(series, series[1:], strict=False)), series
    assert series[-1] <= 0.05 and len(series) <= 4
    for st in it["steps"][2:]:
        names = [ch["name"] for ch in st["scores"]]
        assert names == ["axle_front_acc", "axle_rear_acc"]
        assert {"rms_error", "rms_ratio", "trac", "damage_ratio", "sprague_geers", "psd_ratio"} <= set(
            st["scores"][0]
        )
    last = it["steps"][-1]["scores"]
    assert all(ch["trac"] > 0.99 and abs(ch["damage_ratio"]["5"] - 1) <= 0.1 for ch in last)
    assert it["convergence"]["rms_error"]["axle_front_acc"][-1] <= 0.05
    assert it["identification"]["n_averages"] > 0 and len(it["identification"]["noise_rms_m"]) == 2
    # the identified FRF is the rig's: |H| = (2 pi f)^2 M on every pair, coherence near 1 in the band
    # (the median line within 5 %; the merged pairs' few narrow-band lines scatter more)
    frf = c.get(f"/api/iterations/{it['id']}/frf").json()
    f = np.asarray(frf["frequency_hz"])
    band = (f >= 2.0) & (f <= 20.0)
    mag = np.asarray(frf["magnitude"])
    expected = (2 * np.pi * f[band]) ** 2
    for i in range(2):
        for j in range(2):
            ratio = mag[i, j, band] / expected / COUPLING[i, j]
            assert abs(np.median(ratio) - 1) < 0.05, (i, j, ratio)
            assert np.mean(np.abs(ratio - 1) < 0.25) > 0.75, (i, j, ratio)
    coherence = np.asarray(frf["coherence"])[:, band]
    assert np.median(coherence) > 0.97 and np.min(coherence) > 0.7, coherence
    assert frf["units"]["magnitude"] == "(m/s^2)/m"
    # the final reference is the best drive's, and a run of it can be queued like any other
    best = it["steps"][2 + it["best_index"]]
    assert it["final_reference_id"] == best["reference_id"]
    ref = c.get(f"/api/references/{it['final_reference_id']}").json()
    assert ref["kind"] == "upload" and ref["duration_s"] > 10
    assert lab.run(rig["id"], it["final_reference_id"])["state"] == "queued"
    listed = c.get("/api/iterations", params={"state": "completed"}).json()
    assert [x["id"] for x in listed["items"]] == [it["id"]] and listed["items"][0]["steps"] == []
    assert c.post(f"/api/iterations/{it['id']}/abort").status_code == 409


def test_a_failed_run_stops_the_iteration_with_its_reason_and_abort_aborts(sqlite_client: Any) -> None:
    c = sqlite_client
    lab = Lab(c)
    rig = lab.rig("sim-f")
    worker = lab.register("sim-f")
    recording_id = upload_recording(c)
    it = c.post("/api/iterations", json=_body(recording_id, rig["id"])).json()
    it = _wait(c, it["id"], lambda x: _pending_run(x) is not None)
    run_id = _play(lab, worker, np.random.default_rng(1), status="failed")
    it = c.get(f"/api/iterations/{it['id']}").json()
    assert it["state"] == "failed"
    assert f"probe run {run_id} ended failed: following error" in it["stop_reason"]
    assert c.get(f"/api/iterations/{it['id']}/frf").status_code == 409
    # abort: the queued run is aborted with it
    second = c.post("/api/iterations", json=_body(recording_id, rig["id"])).json()
    second = _wait(c, second["id"], lambda x: _pending_run(x) is not None)
    r = c.post(f"/api/iterations/{second['id']}/abort")
    assert r.status_code == 200 and r.json()["state"] == "aborted"
    assert lab.get_run(second["steps"][-1]["run_id"])["state"] == "aborted"
    assert c.get(f"/api/iterations/{second['id']}").json()["state"] == "aborted"


REFUSALS = [
    ({"channels": {"axle_front_acc": "force"}}, 422, "'N'"),
    ({"channels": {"axle_front_acc": "nope"}}, 404, "no channel 'nope'"),
    ({"channels": {"body_acc": "az_front"}}, 422, "axle_front_acc"),
    ({"channels": {}}, 422, "channels"),
    ({"settings": {"band_low_hz": 30, "band_high_hz": 5}}, 422, "band_low_hz"),
    ({"settings": {"alpha": 0}}, 422, "alpha"),
    ({"recording_id": 999}, 404, "recording 999"),
    ({"rig_id": 999}, 404, "rig 999"),
    ({"start_s": 5.0, "end_s": 3.0}, 422, "end_s"),
]


def test_bad_requests_are_refused_with_the_reason(client: Any, as_role: Any) -> None:
    lab = Lab(client)
    rig = lab.rig("sim-r")
    recording_id = upload_recording(client)
    viewer = as_role("viewer")
    assert viewer.post("/api/iterations", json=_body(recording_id, rig["id"])).status_code == 403
    assert viewer.get("/api/iterations").status_code == 200
    for change, status, needle in REFUSALS:
        r = client.post("/api/iterations", json={**_body(recording_id, rig["id"]), **change})
        assert r.status_code == status, (change, r.text)
        assert needle in r.text, (change, r.text)
    assert client.get("/api/iterations").json()["total"] == 0


def test_a_rig_without_the_bike_and_a_too_short_target_are_refused(client: Any) -> None:
    lab = Lab(client)
    bare = lab.rig("sim-bare", plant={"with_bike": False})
    recording_id = upload_recording(client)
    r = client.post("/api/iterations", json=_body(recording_id, bare["id"]))
    assert r.status_code == 422 and "with_bike=false" in r.text
    rig = lab.rig("sim-short")
    # 4 s of target: refused by the first step, with the reason on the record
    it = client.post(
        "/api/iterations", json={**_body(recording_id, rig["id"]), "start_s": 0, "end_s": 4}
    ).json()
    it = _wait(client, it["id"], lambda x: x["state"] == "failed")
    assert "drive iteration takes 10..600 s" in it["stop_reason"]
    assert it["steps"] == []
