"""A large run-result upload is parsed (its report built) in a child process, the run's lease held
meanwhile (ROADLAB_RESULT_CHILD_BYTES); the same outcome as in the request thread."""

from __future__ import annotations

import json
from datetime import timedelta

import pytest

from server.config import get_settings
from server.db import new_session, transaction, utcnow
from server.runs import service as runs
from server.runs.models import Run
from server.workers import router, service
from server.workers.result_prep import prepare_result
from server.workers.schemas import ResultMeta
from tests.server.runs.lab import Lab, configure, make_recording, make_reference


@pytest.fixture
def children(monkeypatch):
    """(what each child computed, the run's lease seen while it ran, a heartbeat's answer then)."""
    seen: list[dict] = []
    real = router.call_in_child

    def spy(fn, data, meta, **kw):
        with new_session(read_only=True) as s:
            run = s.query(Run).filter(Run.lease_token == meta.lease_token).one()
            held_until, run_id = run.lease_expires_at, run.id
        with transaction() as s:  # a heartbeat meanwhile does not shorten the held lease
            beat = service.heartbeat(s, run_id, meta.lease_token, None)
        seen.append({"held_until": held_until, "after_heartbeat": beat.lease_expires_at})
        return real(fn, data, meta, **kw)

    monkeypatch.setattr(router, "call_in_child", spy)
    return seen


def _running(client):
    lab = Lab(client)
    run = lab.run(lab.rig()["id"], make_reference())
    claim = lab.claim(lab.register())
    token = claim["lease_token"]
    assert lab.start(run["id"], token).status_code == 200
    return lab, run["id"], token


def test_a_large_result_is_prepared_in_a_child_with_its_lease_held(client, monkeypatch, children):
    configure(monkeypatch, result_child_bytes=0)  # every upload counts as large
    lab, run_id, token = _running(client)
    rec = make_recording()
    before = utcnow()
    r = lab.upload(run_id, token, recording=rec)
    assert r.status_code == 200, r.text
    assert r.json()["state"] == "completed" and r.json()["duplicate"] is False
    (child,) = children
    hold = timedelta(seconds=get_settings().lease_seconds + get_settings().job_timeout_s)
    assert child["held_until"] >= before + hold and child["after_heartbeat"] == child["held_until"]
    # the stored report is the one the request thread would build (the same function, in-process)
    meta = ResultMeta(lease_token=token, status="completed")
    expected = prepare_result(rec.to_npz_bytes(), meta)
    with new_session(read_only=True) as s:
        stored = runs.result_of(s, run_id)
        assert stored is not None
        assert stored.report == json.loads(json.dumps(expected.report))
        assert stored.summary == json.loads(json.dumps(expected.summary))
    # the same upload again: the stored outcome, without a child
    again = lab.upload(run_id, token, recording=rec)
    assert again.status_code == 200 and again.json()["duplicate"] is True
    assert len(children) == 1


def test_a_refused_large_result_gets_its_reason_and_an_ordinary_lease_back(client, monkeypatch, children):
    configure(monkeypatch, result_child_bytes=0)
    lab, run_id, token = _running(client)
    r = lab.upload(run_id, token, recording=b"not an npz at all")
    assert r.status_code == 422 and r.json()["detail"].startswith("recording:"), r.text
    assert len(children) == 1
    with new_session(read_only=True) as s:
        lease = s.get(Run, run_id).lease_expires_at
    assert lease <= utcnow() + timedelta(seconds=get_settings().lease_seconds)  # the hold ended
    assert lab.heartbeat(run_id, token).status_code == 200  # still the worker's run
    assert lab.upload(run_id, token, recording=make_recording()).status_code == 200
