"""Large npz sample answers are sampled and encoded in a child process: the same bytes as in the
request thread; a missing reference is 404 without a child."""

from __future__ import annotations

from server.references import router, service
from tests.server.fits.recording_helpers import create_fit, upload_recording


def test_a_large_npz_answer_comes_from_a_child_with_the_same_bytes(client, monkeypatch):
    rec = upload_recording(client)
    fit = create_fit(client, rec, start_s=2.0, end_s=10.0)
    r = client.post("/api/references", json={"front_fit_id": fit["id"], "fade_s": 0.5})
    assert r.status_code == 201, r.text
    rid = r.json()["id"]
    params = {"rate": 500, "format": "npz", "start": 1.0, "end": 4.0}
    in_thread = client.get(f"/api/references/{rid}/samples", params=params)
    assert in_thread.status_code == 200, in_thread.text

    started: list[str] = []
    real = router.call_in_child

    def spy(fn, *args, **kw):
        started.append(kw["what"])
        return real(fn, *args, **kw)

    monkeypatch.setattr(router, "call_in_child", spy)
    monkeypatch.setattr(service, "CHILD_SAMPLES", 0)  # every npz answer counts as large
    in_child = client.get(f"/api/references/{rid}/samples", params=params)
    assert in_child.status_code == 200, in_child.text
    assert started == ["sampling the reference"]
    assert in_child.content == in_thread.content
    assert client.get("/api/references/999999/samples", params=params).status_code == 404
    bad = client.get(f"/api/references/{rid}/samples", params={**params, "start": "nan"})
    assert bad.status_code == 422 and "finite" in bad.json()["detail"], bad.text
    assert started == ["sampling the reference", "sampling the reference"]  # the 404 started none
