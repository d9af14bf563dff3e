"""The damage endpoints answer a missing record (404) and a stored result without a child process."""

from __future__ import annotations

import pytest

from server.fatigue import router
from tests.server.fits.recording_helpers import upload_recording
from tests.server.runs.lab import Lab, make_reference


@pytest.fixture
def children(monkeypatch):
    """Counts the child processes the damage endpoints start (still starting them)."""
    started: list[str] = []
    real = router.call_in_child

    def counting(fn, *args, **kw):
        started.append(kw.get("what", ""))
        return real(fn, *args, **kw)

    monkeypatch.setattr(router, "call_in_child", counting)
    return started


@pytest.mark.parametrize("subject", ["recordings", "references", "runs"])
def test_a_missing_record_is_404_without_a_child(client, children, subject):
    assert client.get(f"/api/{subject}/999999/damage").status_code == 404
    r = client.post(f"/api/{subject}/999999/damage", json={"k": [4]})
    assert r.status_code == 404 and "999999" in r.json()["detail"]
    assert children == []


def test_a_run_without_a_result_is_404_without_a_child(client, children):
    lab = Lab(client)
    run = lab.run(lab.rig()["id"], make_reference())
    r = client.get(f"/api/runs/{run['id']}/damage")
    assert r.status_code == 404 and "no result yet" in r.json()["detail"]
    assert children == []


def test_a_stored_result_is_served_without_a_child(client, children):
    rec = upload_recording(client)
    stored = client.post(f"/api/recordings/{rec}/damage", json={"k": [3, 5]}).json()
    assert stored["stored"] is True and len(children) == 1
    again = client.get(f"/api/recordings/{rec}/damage", params={"k": [3, 5]}).json()
    assert again == stored and len(children) == 1
