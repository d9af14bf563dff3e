"""Lease expiry -> interrupted; retries of simulated runs (bounded, backoff, linked); never for udp rigs."""

from __future__ import annotations

import time
from datetime import UTC, datetime, timedelta

import pytest

from server.db import new_session, utcnow
from server.runs.service import reap_expired_leases
from tests.server.runs.lab import Lab, configure, make_reference


def reap_at(now: datetime) -> list[int]:
    """Run one reaper pass as if the clock read `now`."""
    session = new_session()
    try:
        ids = reap_expired_leases(session, now)
        session.commit()
        return ids
    finally:
        session.close()


BACKOFF_S = 1.5  # long enough that a loaded CI machine still sees "not yet"


@pytest.fixture
def short_lease(monkeypatch: pytest.MonkeyPatch) -> None:
    configure(
        monkeypatch, lease_seconds=0.3, reaper_interval_s=0.05, retry_backoff_s=BACKOFF_S, run_max_retries=2
    )


@pytest.mark.serial  # leases and heartbeats on the wall clock
def test_background_reaper_interrupts_and_retries_sim_run(short_lease, client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    run = lab.run(rig["id"], make_reference())
    worker = lab.register()
    claim = lab.claim(worker)
    lab.start(run["id"], claim["lease_token"])
    deadline = time.monotonic() + 5.0
    while lab.get_run(run["id"])["state"] in ("claimed", "running") and time.monotonic() < deadline:
        time.sleep(0.05)  # the worker died: no heartbeats
    got = lab.get_run(run["id"])
    assert got["state"] == "interrupted" and got["terminal_reason"] == "lease expired (worker lost)"
    retry = lab.get_run(got["retried_by_id"])
    assert (retry["state"], retry["attempt"], retry["retry_of_id"]) == ("queued", 2, run["id"])
    not_before = datetime.fromisoformat(retry["timestamps"]["not_before"])
    finished = datetime.fromisoformat(got["timestamps"]["finished_at"])
    assert not_before - finished == pytest.approx(timedelta(seconds=BACKOFF_S), abs=timedelta(milliseconds=5))
    if datetime.now(UTC) < not_before - timedelta(seconds=0.3):
        assert lab.claim(worker) is None  # backoff: not yet
    time.sleep(max(0.0, (not_before - datetime.now(UTC)).total_seconds()) + 0.05)
    again = lab.claim(worker)
    assert again is not None and again["run"]["id"] == retry["id"] and again["run"]["attempt"] == 2


def test_retries_are_bounded_with_exponential_backoff(client, monkeypatch) -> None:
    configure(monkeypatch, run_max_retries=2, retry_backoff_s=10.0)
    lab = Lab(client)
    rig = lab.rig()
    run_id = lab.run(rig["id"], make_reference())["id"]
    worker = lab.register()
    chain = [run_id]
    now = utcnow()
    for attempt in (1, 2, 3):
        claim = lab.claim(worker)
        assert claim is not None and claim["run"]["id"] == chain[-1] and claim["run"]["attempt"] == attempt
        now = now + timedelta(seconds=1000)  # long past lease and backoff
        assert reap_at(now) == [chain[-1]]
        got = lab.get_run(chain[-1])
        if attempt < 3:
            nxt = lab.get_run(got["retried_by_id"])
            delay = datetime.fromisoformat(nxt["timestamps"]["not_before"]) - now
            assert delay == timedelta(seconds=10.0 * 2 ** (attempt - 1))
            chain.append(nxt["id"])
            # make it claimable now (the real clock is behind the simulated one)
            session = new_session()
            from server.runs.models import Run

            session.get(Run, nxt["id"]).not_before = None
            session.commit()
            session.close()
        else:
            assert got["retried_by_id"] is None
    assert lab.claim(worker) is None
    states = [lab.get_run(i)["state"] for i in chain]
    assert states == ["interrupted"] * 3


def test_udp_runs_are_never_retried(client) -> None:
    lab = Lab(client)
    rig = lab.rig("bench", kind="udp")
    run = lab.run(rig["id"], make_reference())
    worker = lab.register("bench", "udp")
    claim = lab.claim(worker)
    lab.start(run["id"], claim["lease_token"])
    assert reap_at(utcnow() + timedelta(seconds=60)) == [run["id"]]
    got = lab.get_run(run["id"])
    assert got["state"] == "interrupted" and got["retried_by_id"] is None
    assert client.get("/api/runs", params={"rig_id": rig["id"]}).json()["total"] == 1
    assert lab.claim(worker) is None
    assert reap_at(utcnow() + timedelta(seconds=120)) == []  # reaping is once only


@pytest.mark.serial  # leases and heartbeats on the wall clock
def test_heartbeats_keep_the_lease(client, monkeypatch) -> None:
    configure(monkeypatch, lease_seconds=1.5, reaper_interval_s=0.05)
    lab = Lab(client)
    rig = lab.rig()
    run = lab.run(rig["id"], make_reference())
    claim = lab.claim(lab.register())
    token = claim["lease_token"]
    assert lab.start(run["id"], token).status_code == 200
    for _ in range(6):  # 2.4 s in total, well past one lease
        time.sleep(0.4)
        assert lab.heartbeat(run["id"], token).status_code == 200
    assert lab.get_run(run["id"])["state"] == "running"
    assert lab.upload(run["id"], token).status_code == 200


def test_a_run_the_operator_aborted_is_not_retried_when_its_worker_is_lost(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    run = lab.run(rig["id"], make_reference())
    claim = lab.claim(lab.register())
    lab.start(run["id"], claim["lease_token"])
    assert client.post(f"/api/runs/{run['id']}/abort").json()["abort_requested"] is True
    assert reap_at(utcnow() + timedelta(seconds=60)) == [run["id"]]
    got = lab.get_run(run["id"])
    assert got["state"] == "interrupted" and got["retried_by_id"] is None


def test_server_restart_grants_runs_in_flight_a_fresh_lease(database_url: str, monkeypatch) -> None:
    """A worker that retried through a server outage longer than its lease keeps its run."""
    from server.main import create_app
    from server.migrate import upgrade
    from server.runs.models import Run
    from tests.auth_support import signed_in_client

    configure(monkeypatch, lease_seconds=30.0)
    upgrade(database_url)
    with signed_in_client(create_app()) as first:
        lab = Lab(first)
        run = lab.run(lab.rig()["id"], make_reference())
        claim = lab.claim(lab.register())
        token = claim["lease_token"]
        lab.start(run["id"], token)
    session = new_session()  # the server was down for longer than the lease
    session.get(Run, run["id"]).lease_expires_at = utcnow() - timedelta(seconds=5)
    session.commit()
    session.close()
    with signed_in_client(create_app()) as second:
        lab = Lab(second)
        got = lab.get_run(run["id"])
        assert got["state"] == "running"
        assert datetime.fromisoformat(got["lease_expires_at"]) > datetime.now(UTC) + timedelta(seconds=20)
        assert lab.heartbeat(run["id"], token).status_code == 200
        assert lab.upload(run["id"], token).status_code == 200
