"""References API on both backends: from fits (delay and two channels), upload, samples (json/npz), 4xx, 409."""

from __future__ import annotations

import io
import time

import numpy as np
import pytest

from roadlab_core.signal.envelope import RigEnvelope
from tests.server.fits.recording_helpers import FRONT, create_fit, displacement, upload_recording

ENV = RigEnvelope()


def make_reference(client, **body):
    r = client.post("/api/references", json=body)
    assert r.status_code == 201, r.text
    return r.json()


def test_reference_from_one_fit_with_the_speed_delay(client):
    rec = upload_recording(client, speed_m_s=11.45)
    fit = create_fit(client, rec, start_s=2.0, end_s=14.0)
    ref = make_reference(client, front_fit_id=fit["id"])
    assert ref["kind"] == "fits" and ref["recording_id"] == rec and ref["rear_fit_id"] is None
    assert ref["rear_delay_s"] == pytest.approx(0.1) and ref["speed_m_s"] == pytest.approx(11.45)
    assert ref["duration_s"] == pytest.approx(12.0 - 0.1)
    u = ref["usage"]
    assert u["scale"] == 1.0 and u["scale_limited_by"] is None and u["fade_s"] == 1.0
    assert 0 < u["velocity_pct"] < 100 and 0 < u["excursion_pct"] < 100
    assert u["max_velocity_m_s"] == pytest.approx(ENV.max_velocity_m_s)
    assert client.get(f"/api/references/{ref['id']}").json() == ref

    s = client.get(f"/api/references/{ref['id']}/samples", params={"rate": 1000}).json()
    t = np.array(s["t_s"])
    x, v, a, j = (np.array(s[k]) for k in ("x_m", "v_m_s", "a_m_s2", "j_m_s3"))
    assert x.shape == (t.size, 2) and t[0] == 0.0 and t[-1] >= ref["duration_s"]
    np.testing.assert_allclose(x[[0, -1]], ENV.mid_stroke_m, atol=1e-12)
    np.testing.assert_allclose(np.r_[v[[0, -1]], a[[0, -1]], j[[0, -1]]], 0.0, atol=1e-9)
    assert x.min() >= ENV.x_min_m and x.max() <= ENV.x_max_m
    assert np.abs(v).max() <= ENV.max_velocity_m_s
    # independent oracle: between the fades the front follows the analytic double integral of the
    # synthetic road acceleration (minus the window mean), the rear the same 0.1 s later
    inner = (t > 1.5) & (t < ref["duration_s"] - 1.5)
    t_rec = ref["parameters"]["t_begin_s"] + t[inner]
    amplitude = sum(p[1] / (2 * np.pi * p[0]) ** 2 for p in FRONT)
    for col, shift in ((0, 0.0), (1, 0.1)):
        truth = displacement(t_rec - shift, FRONT)
        dev = x[inner, col] - ENV.mid_stroke_m
        err = (dev - dev.mean()) - (truth - truth.mean())
        assert np.abs(err).max() < 0.03 * amplitude, col


def test_npz_samples_match_json_and_ranges_line_up(client):
    rec = upload_recording(client)
    fit = create_fit(client, rec, start_s=2.0, end_s=10.0)
    ref = make_reference(client, front_fit_id=fit["id"], delay_s=0.1, fade_s=0.5)
    rid = ref["id"]
    js = client.get(f"/api/references/{rid}/samples", params={"rate": 500}).json()
    r = client.get(f"/api/references/{rid}/samples", params={"rate": 500, "format": "npz"})
    assert r.status_code == 200 and r.headers["content-type"] == "application/octet-stream"
    with np.load(io.BytesIO(r.content)) as z:
        assert set(z.files) == {"t_s", "x_m", "v_m_s", "a_m_s2", "j_m_s3"}
        np.testing.assert_array_equal(z["t_s"], js["t_s"])
        for name in ("x_m", "v_m_s", "a_m_s2", "j_m_s3"):
            assert z[name].shape == (len(js["t_s"]), 2)
            np.testing.assert_array_equal(z[name], js[name])
    head = client.get(f"/api/references/{rid}/samples", params={"rate": 500, "end": 3.0}).json()
    tail = client.get(f"/api/references/{rid}/samples", params={"rate": 500, "start": 3.002}).json()
    np.testing.assert_array_equal(head["t_s"] + tail["t_s"], js["t_s"])
    np.testing.assert_array_equal(head["x_m"] + tail["x_m"], js["x_m"])
    # any loop rate
    fast = client.get(f"/api/references/{rid}/samples", params={"rate": 2000, "end": 1.0}).json()
    assert len(fast["t_s"]) == 2001
    for rate in (0, 5e-324, 0.5, 2e5):
        assert client.get(f"/api/references/{rid}/samples", params={"rate": rate}).status_code == 422, rate
    far = client.get(
        f"/api/references/{rid}/samples", params={"rate": 500, "start": -1e308, "end": 1e308}
    ).json()
    assert far["t_s"] == js["t_s"]
    for bad in (
        {"start": "nan"},
        {"end": "inf"},
        {"start": 5.0, "end": 4.0},
        {"format": "csv"},
        {"start": 1e308},
    ):
        assert client.get(f"/api/references/{rid}/samples", params=bad).status_code == 422, bad
    big = client.get(f"/api/references/{rid}/samples", params={"rate": 100000})
    assert big.status_code == 422 and "start and end" in big.text


def test_two_channel_reference_and_list(client):
    rec = upload_recording(client, speed_m_s=None)
    front = create_fit(client, rec, start_s=2.0, end_s=12.0)
    rear = create_fit(client, rec, channel="az_rear", k=2, start_s=2.0, end_s=12.0)
    ref = make_reference(client, front_fit_id=front["id"], rear_fit_id=rear["id"], name="LF/LR")
    assert ref["name"] == "LF/LR" and ref["rear_delay_s"] == 0.0 and ref["duration_s"] == pytest.approx(10.0)
    other = make_reference(client, front_fit_id=front["id"], delay_s=0.2)
    assert other["rear_delay_s"] == 0.2
    page = client.get("/api/references", params={"limit": 1}).json()
    assert page["total"] == 2 and [i["id"] for i in page["items"]] == [other["id"]]
    by_fit = client.get("/api/references", params={"fit_id": rear["id"]}).json()
    assert [i["id"] for i in by_fit["items"]] == [ref["id"]]


def test_refusal_names_the_limit_and_scaling_fixes_it(client):
    rec = upload_recording(client)
    fit = create_fit(client, rec, start_s=2.0, end_s=12.0)
    r = client.post(
        "/api/references", json={"front_fit_id": fit["id"], "envelope": {"max_velocity_m_s": 0.05}}
    )
    assert r.status_code == 422
    assert "peak velocity" in r.json()["detail"] and "exceeds the 0.05 m/s limit" in r.json()["detail"]
    assert client.get("/api/references").json()["total"] == 0  # nothing half-written
    ok = make_reference(
        client, front_fit_id=fit["id"], envelope={"max_velocity_m_s": 0.05}, scale_to_velocity=True
    )
    assert ok["usage"]["scale_limited_by"] == "velocity" and ok["usage"]["scale"] < 1
    assert max(ok["usage"]["peak_velocity_m_s"]) <= 0.05
    slow = {"max_velocity_m_s": 0.199}  # binds before the acceleration limit on this content
    target = make_reference(client, front_fit_id=fit["id"], target_peak_m=0.008, envelope=slow)
    assert target["usage"]["scale_limited_by"] == "target_peak"
    assert max(target["usage"]["excursion_m"]) == pytest.approx(0.008, rel=1e-6)
    r = client.post(
        "/api/references", json={"front_fit_id": fit["id"], "target_peak_m": 0.02, "envelope": slow}
    )
    assert r.status_code == 422 and "peak velocity" in r.text and "scale 3." in r.text
    capped = make_reference(
        client, front_fit_id=fit["id"], target_peak_m=0.02, scale_to_velocity=True, envelope=slow
    )
    assert capped["usage"]["scale_limited_by"] == "velocity" and max(capped["usage"]["excursion_m"]) < 0.02


@pytest.mark.parametrize(
    ("body", "status", "needle"),
    [
        ({}, 422, "rear delay is unknown"),  # recording without speed, no delay, no rear fit
        ({"front_fit_id": 999}, 404, "fit 999"),
        ({"delay_s": 0.1, "fade_s": 0}, 422, "fade_s"),
        ({"delay_s": 0.1, "fade_s": 6.0}, 422, "shorter than fade-in plus fade-out"),
        ({"delay_s": 0.1, "start_s": 0.0, "end_s": 50.0}, 422, "outside what the sources cover"),
        ({"delay_s": 0.1, "envelope": {"margin_m": 0.1}}, 422, "margin_m"),
        ({"delay_s": 0.1, "envelope": {"bogus": 1}}, 422, "bogus"),
        ({"delay_s": 0.1, "rig_id": 999}, 404, "rig 999"),
    ],
)
def test_bad_reference_requests(client, body, status, needle):
    rec = upload_recording(client, speed_m_s=None)
    fit = create_fit(client, rec, start_s=2.0, end_s=12.0)
    r = client.post("/api/references", json={"front_fit_id": fit["id"], **body})
    assert r.status_code == status, r.text
    assert needle in r.text


def test_non_acceleration_channel_and_mixed_recordings_are_refused(client):
    rec = upload_recording(client)
    force = create_fit(client, rec, channel="force", k=1, start_s=2.0, end_s=12.0)
    r = client.post("/api/references", json={"front_fit_id": force["id"], "delay_s": 0.1})
    assert r.status_code == 422 and "acceleration channel" in r.text
    other = upload_recording(client, seed=1)
    a = create_fit(client, rec, start_s=2.0, end_s=12.0)
    b = create_fit(client, other, start_s=2.0, end_s=12.0)
    r = client.post("/api/references", json={"front_fit_id": a["id"], "rear_fit_id": b["id"]})
    assert r.status_code == 422 and "different recordings" in r.text


def test_envelope_from_a_rig(client):
    rec = upload_recording(client)
    fit = create_fit(client, rec, start_s=2.0, end_s=12.0)
    rig = client.post(
        "/api/rigs",
        json={"name": "long stroke", "geometry": {"stroke_m": 0.2, "mid_stroke_m": 0.1, "wheelbase_m": 1.3}},
    )
    assert rig.status_code == 201, rig.text
    ref = make_reference(client, front_fit_id=fit["id"], rig_id=rig.json()["id"])
    assert ref["envelope"]["stroke_m"] == 0.2 and ref["envelope"]["wheelbase_m"] == 1.3
    assert ref["rear_delay_s"] == pytest.approx(1.3 / 11.45)
    s = client.get(f"/api/references/{ref['id']}/samples", params={"rate": 100}).json()
    assert s["x_m"][0] == [0.1, 0.1]


def _displacement_csv(duration_s=8.0, rate=200.0) -> bytes:
    t = np.arange(int(duration_s * rate) + 1) / rate
    rows = ["t,x_front,x_rear"] + [
        f"{a:.6f},{0.01 * np.sin(2 * np.pi * 1.2 * a):.9f},{0.01 * np.sin(2 * np.pi * 1.2 * (a - 0.1)):.9f}"
        for a in t
    ]
    return ("\n".join(rows) + "\n").encode()


def test_upload_a_displacement_csv(client):
    r = client.post(
        "/api/references/upload",
        files={"file": ("ref.csv", _displacement_csv(), "text/csv")},
        data={"name": "made elsewhere", "fade_s": "0.5", "scale_to_fit": "true"},
    )
    assert r.status_code == 201, r.text
    ref = r.json()
    assert (
        ref["kind"] == "upload"
        and ref["source_filename"] == "ref.csv"
        and ref["duration_s"] == pytest.approx(8.0)
    )
    assert ref["options"]["fade_s"] == 0.5 and ref["options"]["scale_to_fit"] is True
    s = client.get(f"/api/references/{ref['id']}/samples", params={"rate": 1000}).json()
    x = np.array(s["x_m"])
    t = np.array(s["t_s"])
    inner = (t > 1.0) & (t < 7.0)
    expected = ENV.mid_stroke_m + 0.01 * np.sin(2 * np.pi * 1.2 * t[inner])
    np.testing.assert_allclose(x[inner, 0], expected - ref["parameters"]["offset_m"][0], atol=2e-6)
    # bad uploads
    bad = client.post(
        "/api/references/upload", files={"file": ("r.csv", b"t,x_front,x_rear\n0,0,0\n0.1,x,0\n", "text/csv")}
    )
    assert bad.status_code == 422 and "row 3" in bad.text
    assert client.post("/api/references/upload", json={}).status_code == 415
    binary = client.post(
        "/api/references/upload", files={"file": ("r.csv", b"\xff\xfe\x00\x81junk", "text/csv")}
    )
    assert binary.status_code == 422 and "UTF-8" in binary.text
    short = client.post(
        "/api/references/upload", files={"file": ("r.csv", b"t,x_front,x_rear\n0,0,0\n1,0,0\n", "text/csv")}
    )
    assert short.status_code == 422 and "at least 16 samples" in short.text
    unknown = client.post(
        "/api/references/upload",
        files={"file": ("r.csv", _displacement_csv(), "text/csv")},
        data={"nope": "1"},
    )
    assert unknown.status_code == 422 and "nope" in unknown.text
    unsafe = client.post(
        "/api/references/upload",
        files={"file": ("r.csv", _displacement_csv(), "text/csv")},
        data={"scale": "10"},
    )
    assert (
        unsafe.status_code == 422
        and "excursion" in unsafe.text
        and "velocity" not in unsafe.text.split(";")[0]
    )


def test_dependents_refuse_deletion(client):
    rec = upload_recording(client)
    fit = create_fit(client, rec, start_s=2.0, end_s=12.0)
    ref = make_reference(client, front_fit_id=fit["id"])
    r = client.delete(f"/api/fits/{fit['id']}")
    assert r.status_code == 409 and "rig_references" in r.text
    rig = client.post("/api/rigs", json={"name": "sim rig"}).json()
    run = client.post("/api/runs", json={"reference_id": ref["id"], "rig_id": rig["id"]})
    assert run.status_code == 201, run.text
    r = client.delete(f"/api/references/{ref['id']}")
    assert r.status_code == 409 and "runs" in r.text
    # a reference without dependents goes; then its fit can go
    spare = make_reference(client, front_fit_id=fit["id"], delay_s=0.05)
    assert client.delete(f"/api/references/{spare['id']}").status_code == 204
    assert client.get(f"/api/references/{spare['id']}").status_code == 404
    assert client.get(f"/api/references/{spare['id']}/samples").status_code == 404


def test_incomplete_rows_give_4xx_not_5xx(client):
    from server.db import new_session, utcnow
    from server.references.models import RigReference

    with new_session() as session:
        row = RigReference(
            name="made by hand",
            kind="upload",
            rear_delay_s=0.0,
            envelope={},
            options={},
            parameters={},
            usage={},
            duration_s=1.0,
            created_at=utcnow(),
        )
        session.add(row)
        session.commit()
        rid = row.id
    r = client.get(f"/api/references/{rid}/samples")
    assert r.status_code == 422 and "no stored samples" in r.text


def test_preview_builds_the_reference_without_storing_it(client):
    """A dry run: the same usage as the stored reference and its samples, nothing stored; the same
    refusal as creating it; ?async=true answers with a job whose result holds the preview."""
    rec = upload_recording(client)
    fit = create_fit(client, rec, start_s=2.0, end_s=12.0)
    body = {"front_fit_id": fit["id"], "delay_s": 0.1, "fade_s": 0.5}
    r = client.post("/api/references/preview", json=body)
    assert r.status_code == 200, r.text
    preview = r.json()
    assert client.get("/api/references").json()["total"] == 0
    ref = make_reference(client, **body)
    assert preview["usage"] == ref["usage"] and preview["duration_s"] == ref["duration_s"]
    assert preview["name"] == ref["name"] and preview["rear_delay_s"] == 0.1
    t, x, v, a = (np.array(preview[k]) for k in ("t_s", "x_m", "v_m_s", "a_m_s2"))
    assert 1000 <= t.size <= 2100 and x.shape == v.shape == a.shape == (t.size, 2)
    np.testing.assert_allclose(np.diff(t), 1 / preview["rate_hz"], rtol=1e-9)
    stored = client.get(f"/api/references/{ref['id']}/samples", params={"rate": preview["rate_hz"]}).json()
    np.testing.assert_allclose(x, np.array(stored["x_m"]), atol=1e-12)
    np.testing.assert_allclose(v, np.array(stored["v_m_s"]), atol=1e-9)
    # the plotted peaks stay within the dense-grid peaks of `usage`
    assert np.abs(v).max(axis=0) == pytest.approx(preview["usage"]["peak_velocity_m_s"], rel=0.05)
    assert (np.abs(v).max(axis=0) <= np.array(preview["usage"]["peak_velocity_m_s"]) * (1 + 1e-9)).all()

    refused = client.post("/api/references/preview", json={**body, "envelope": {"max_velocity_m_s": 0.05}})
    assert refused.status_code == 422 and "exceeds the 0.05 m/s limit" in refused.json()["detail"]
    job = client.post("/api/references/preview?async=true", json=body)
    assert job.status_code == 202, job.text
    for _ in range(600):
        done = client.get(job.json()["url"]).json()
        if done["state"] in ("succeeded", "failed"):
            break
        time.sleep(0.05)
    assert done["state"] == "succeeded" and done["result"]["preview"]["usage"] == ref["usage"]
    assert client.get("/api/references").json()["total"] == 1


@pytest.fixture
def small_decoded_cap(monkeypatch):
    from tests.server.runs.lab import configure

    configure(monkeypatch, max_decoded_bytes=2**20)


def test_samples_past_the_decoded_cap_are_413(small_decoded_cap, client):
    """`rate=100000&format=npz` of a whole reference (issue 15: 71 MB in one answer) is bounded by the
    decoded-size cap, 9 float64 per sample; a range within it is served."""
    rec = upload_recording(client)
    fit = create_fit(client, rec, start_s=2.0, end_s=10.0)
    rid = make_reference(client, front_fit_id=fit["id"], delay_s=0.1, fade_s=0.5)["id"]
    r = client.get(f"/api/references/{rid}/samples", params={"rate": 100_000, "format": "npz"})
    assert r.status_code == 413, r.text
    assert "ROADLAB_MAX_DECODED_BYTES" in r.json()["detail"]
    part = client.get(f"/api/references/{rid}/samples", params={"rate": 100_000, "format": "npz", "end": 0.1})
    assert part.status_code == 200, part.text
