"""SQLite writers of one process queue on an in-process gate (server/db.py) instead of polling in
SQLite's busy handler: a second writer waits while the first holds the write lock, gets it the
moment the first commits, rolls back or drops its connection; readers never wait."""

from __future__ import annotations

import threading

import pytest
from sqlalchemy import text

from server.db import new_session
from server.migrate import upgrade


@pytest.fixture
def sqlite_db(sqlite_url: str) -> str:
    upgrade(sqlite_url)
    return sqlite_url


def _second_writer(done: threading.Event) -> threading.Thread:
    def write() -> None:
        with new_session() as session:
            session.execute(text("SELECT 1"))  # BEGIN IMMEDIATE: through the gate
            session.commit()
        done.set()

    t = threading.Thread(target=write)
    t.start()
    return t


@pytest.mark.parametrize("end", ["commit", "rollback", "close"])
def test_a_second_writer_waits_for_the_first_and_follows_it(sqlite_db: str, end: str) -> None:
    first = new_session()
    first.execute(text("SELECT 1"))  # holds the write lock (and the gate) from here
    done = threading.Event()
    t = _second_writer(done)
    assert not done.wait(0.3)  # waiting (on the gate, not in the busy handler)
    with new_session(read_only=True) as reader:  # readers pass while a writer holds the lock
        assert reader.execute(text("SELECT 1")).scalar_one() == 1
    getattr(first, end)()
    t.join(timeout=30)
    assert done.is_set()
    first.close()


def test_many_writers_all_get_through(sqlite_db: str) -> None:
    done = [threading.Event() for _ in range(40)]
    threads = [_second_writer(d) for d in done]
    for t in threads:
        t.join(timeout=60)
    assert all(d.is_set() for d in done)
