"""Claiming is atomic: 8 concurrent claimers x a few hundred runs, on SQLite and PostgreSQL."""

from __future__ import annotations

import threading
from collections import Counter

from sqlalchemy import select

from server.db import new_session, utcnow
from server.migrate import upgrade
from server.rigs.models import Rig
from server.runs.models import Run
from server.workers.schemas import WorkerRegister
from server.workers.service import claim, register
from tests.server.runs.lab import make_reference

N_RUNS = 300
N_CLAIMERS = 8


def _setup(rig_kind: str, n_runs: int) -> tuple[int, list[int]]:
    ref = make_reference()
    session = new_session()
    try:
        rig_name = f"{rig_kind}-pool"
        if rig_kind == "udp":
            from server.rigs.schemas import RigCreate
            from server.rigs.service import create_rig

            create_rig(session, RigCreate(name=rig_name, kind="udp", link_address="127.0.0.1:9"))
        workers = [
            register(session, WorkerRegister(rig_name=rig_name, rig_kind=rig_kind)).worker_id  # type: ignore[arg-type]
            for _ in range(N_CLAIMERS)
        ]
        rig = session.execute(select(Rig).where(Rig.name == rig_name)).scalar_one()
        now = utcnow()
        session.add_all(
            Run(
                rig_id=rig.id,
                reference_id=ref,
                controller_kind="adaptive",
                gains={},
                limit_overrides={},
                limits=dict(rig.limits),
                priority=i % 3,
                state="queued",
                attempt=1,
                created_at=now,
                abort_requested=False,
                reference_duration_s=3.0,
                server_version="test",
            )
            for i in range(n_runs)
        )
        session.commit()
        return rig.id, workers
    finally:
        session.close()


def _claim_all(workers: list[int]) -> dict[int, list[int]]:
    """Each worker claims in its own thread until told there is nothing left; run ids per worker."""
    got: dict[int, list[int]] = {w: [] for w in workers}
    errors: list[BaseException] = []
    barrier = threading.Barrier(len(workers))

    def claimer(worker_id: int) -> None:
        try:
            barrier.wait()
            while True:
                session = new_session()
                try:
                    response = claim(session, worker_id)
                    session.commit()
                finally:
                    session.close()
                if response is None:
                    return
                got[worker_id].append(response.run.id)
        except BaseException as exc:  # surfaced below
            errors.append(exc)

    threads = [threading.Thread(target=claimer, args=(w,)) for w in workers]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not errors, errors
    return got


def test_every_run_claimed_exactly_once(database_url: str) -> None:
    upgrade(database_url)
    rig_id, workers = _setup("sim", N_RUNS)
    got = _claim_all(workers)
    claimed = [run_id for ids in got.values() for run_id in ids]
    counts = Counter(claimed)
    assert len(claimed) == N_RUNS and max(counts.values()) == 1
    session = new_session()
    try:
        rows = session.execute(select(Run.id, Run.state, Run.worker_id).where(Run.rig_id == rig_id)).all()
    finally:
        session.close()
    assert set(counts) == {r.id for r in rows}
    owner = {run_id: w for w, ids in got.items() for run_id in ids}
    assert all(r.state == "claimed" and r.worker_id == owner[r.id] for r in rows)
    assert sum(1 for ids in got.values() if ids) >= 2  # the claimers really competed


def test_udp_rig_never_runs_two_at_once_under_contention(database_url: str) -> None:
    upgrade(database_url)
    rig_id, workers = _setup("udp", 20)
    got = _claim_all(workers)
    claimed = [run_id for ids in got.values() for run_id in ids]
    assert len(claimed) == 1  # one run in flight; every other claim saw the rig busy


def test_concurrent_reapers_interrupt_and_retry_each_run_once(database_url: str) -> None:
    from datetime import timedelta

    from server.runs.service import reap_expired_leases

    upgrade(database_url)
    rig_id, workers = _setup("sim", 60)
    _claim_all(workers)  # every run claimed; now pretend every worker died
    later = utcnow() + timedelta(seconds=3600)
    reaped: list[int] = []
    errors: list[BaseException] = []
    barrier = threading.Barrier(N_CLAIMERS)

    def reaper() -> None:
        try:
            barrier.wait()
            session = new_session()
            try:
                reaped.extend(reap_expired_leases(session, later))
                session.commit()
            finally:
                session.close()
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=reaper) for _ in range(N_CLAIMERS)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not errors, errors
    assert len(reaped) == 60 and len(set(reaped)) == 60
    session = new_session()
    try:
        rows = session.execute(
            select(Run.id, Run.state, Run.attempt, Run.retry_of_id).where(Run.rig_id == rig_id)
        ).all()
    finally:
        session.close()
    retries = [r for r in rows if r.attempt == 2]
    assert sorted(r.retry_of_id for r in retries) == sorted(reaped)  # exactly one retry each
    assert all(r.state == "queued" for r in retries)
    assert sum(r.state == "interrupted" for r in rows) == 60
