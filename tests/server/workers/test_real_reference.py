"""End to end through the references API: an uploaded displacement becomes a run whose claim points
at samples the worker can download; a reference shaped for a longer stroke is refused on a short rig."""

from __future__ import annotations

import numpy as np

from roadlab_core.wire.reference_samples import ReferenceSamples
from tests.server.runs.lab import Lab


def _csv(amplitude_m: float, freq_hz: float = 1.0, duration_s: float = 4.0) -> bytes:
    t = np.arange(0.0, duration_s, 0.005)
    x = amplitude_m * np.sin(2 * np.pi * freq_hz * t)
    rows = "\n".join(f"{a:.6f},{b:.9f},{c:.9f}" for a, b, c in zip(t, x, 0.5 * x, strict=True))
    return f"t,x_front,x_rear\n{rows}\n".encode()


def _upload(client, data: bytes, **fields) -> dict:
    r = client.post(
        "/api/references/upload",
        data={k: str(v) for k, v in fields.items()},
        files={"file": ("ref.csv", data, "text/csv")},
    )
    assert r.status_code == 201, r.text
    return r.json()


def test_uploaded_reference_runs_and_samples_download(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    ref = _upload(client, _csv(0.005), rig_id=rig["id"], name="sine 5 mm")
    run = lab.run(rig["id"], ref["id"])
    claim = lab.claim(lab.register())
    assert claim["run"]["id"] == run["id"]
    r = client.get(claim["reference_samples_url"])
    assert r.status_code == 200
    samples = ReferenceSamples.from_npz_bytes(r.content)
    assert abs(samples.rate_hz - 1000.0) < 1e-6
    assert samples.t_s[-1] >= run["reference_duration_s"] - 1e-3
    lim, g = rig["limits"], rig["geometry"]
    assert (
        samples.x_m.min() >= lim["stroke_margin_m"]
        and samples.x_m.max() <= g["stroke_m"] - lim["stroke_margin_m"]
    )
    assert np.abs(samples.v_m_s).max() <= lim["max_velocity_m_s"]


def test_reference_for_a_long_stroke_is_refused_on_a_short_rig(client) -> None:
    lab = Lab(client)
    long_rig = lab.rig("long", geometry={"stroke_m": 0.300, "mid_stroke_m": 0.150})
    short_rig = lab.rig("short")
    ref = _upload(client, _csv(0.040, freq_hz=0.5, duration_s=8.0), rig_id=long_rig["id"])
    lab.run(long_rig["id"], ref["id"])
    r = client.post("/api/runs", json={"rig_id": short_rig["id"], "reference_id": ref["id"]})
    assert r.status_code == 422
    assert "stroke with margin" in r.json()["detail"] and "front" in r.json()["detail"]


def test_traceability_from_recording_to_run(client) -> None:
    """recording -> two fits -> reference -> run: the run names all of them."""
    from tests.server.fits.recording_helpers import create_fit, upload_recording

    lab = Lab(client)
    rig = lab.rig()
    recording = upload_recording(client)
    front = create_fit(client, recording, channel="az_front")
    rear = create_fit(client, recording, channel="az_rear")
    r = client.post(
        "/api/references",
        json={
            "front_fit_id": front["id"],
            "rear_fit_id": rear["id"],
            "rig_id": rig["id"],
            "scale_to_fit": True,
        },
    )
    assert r.status_code == 201, r.text
    ref = r.json()
    run = lab.run(rig["id"], ref["id"], controller={"kind": "adaptive", "gains": {"k1": 40.0}})
    trace = run["traceability"]
    assert (trace["recording_id"], trace["fit_id"], trace["rear_fit_id"]) == (
        recording,
        front["id"],
        rear["id"],
    )
    assert trace["reference_id"] == ref["id"] and trace["gains"] == {"k1": 40.0}
    assert run["reference_duration_s"] == ref["duration_s"]
    # the reference cannot be deleted while a run uses it
    assert client.delete(f"/api/references/{ref['id']}").status_code == 409
