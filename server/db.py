"""Database plumbing: engine per URL, typed declarative base, one session per request."""

from __future__ import annotations

import sqlite3
import threading
from collections.abc import AsyncIterator, Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from functools import lru_cache
from typing import Annotated

import anyio
import anyio.to_thread
from anyio.lowlevel import RunVar
from fastapi import Depends, Request
from sqlalchemy import DateTime, Engine, MetaData, create_engine, event
from sqlalchemy.orm import DeclarativeBase, Session, sessionmaker
from sqlalchemy.types import TypeDecorator

from server.config import get_settings

# Stable constraint names so Alembic batch migrations work on SQLite.
NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)


class UTCDateTime(TypeDecorator[datetime]):
    """Timezone-aware UTC timestamps on every backend (SQLite stores naive values)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: object) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime given; use utcnow()")
        return value.astimezone(UTC)

    def process_result_value(self, value: datetime | None, dialect: object) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


def utcnow() -> datetime:
    return datetime.now(UTC)


# How a request's session may wait without deadlocking (SQLite and PostgreSQL alike):
# - at most `request_slots` requests run endpoint code at once (`request_slot`, an async dependency:
#   the rest wait in the event loop holding no thread, no connection, no lock);
# - the thread pool has more tokens than there are slots, so a request holding the write lock always
#   gets the thread it needs to finish its endpoint and serialise its response;
# - the connection pool has more connections than there are threads, so no thread ever waits for a
#   connection held by a request that is waiting for a thread.
# SQLite: GET/HEAD sessions begin DEFERRED and read-only (WAL readers never wait for the writer);
# every other session begins IMMEDIATE, taking the write lock at its first statement (after the body
# was received and parsed), so a transaction never upgrades a read lock (the upgrade deadlock).
# Writers of this process queue for that lock on an in-process gate first (`_WriteGate`), in arrival
# order, instead of in SQLite's busy handler, which polls with sleeps growing to 100 ms: under many
# writers a waiting one keeps missing the free lock to newcomers (unbounded tails, and at the 30 s
# busy timeout a 500 "database is locked"). Other processes (jobs, CLI) still meet the busy timeout.
EXTRA_THREADS = 16  # thread tokens beyond the request slots: static files, streaming, the reaper, jobs
EXTRA_CONNECTIONS = 8  # connections beyond the threads: reaper, job runner, start-up


def thread_tokens(request_slots: int) -> int:
    return request_slots + EXTRA_THREADS


class _WriteGate:
    """FIFO lock of this process's SQLite writers, held from BEGIN IMMEDIATE to COMMIT/ROLLBACK."""

    def __init__(self, timeout_s: float) -> None:
        self._lock = threading.Lock()
        self._timeout_s = timeout_s
        self._owner: object | None = None  # the DBAPI connection holding the gate

    def acquire(self, owner: object) -> None:
        if self._owner is owner:
            return
        if not self._lock.acquire(timeout=self._timeout_s):
            raise sqlite3.OperationalError(
                f"database is locked (no write lock within {self._timeout_s:g} s; "
                "ROADLAB_SQLITE_BUSY_TIMEOUT_MS)"
            )
        self._owner = owner

    def release(self, owner: object) -> None:
        if self._owner is owner:
            self._owner = None
            self._lock.release()


def make_engine(url: str) -> Engine:
    slots = get_settings().request_slots
    pool_size = thread_tokens(slots) + EXTRA_CONNECTIONS
    if url.startswith("sqlite"):
        engine = create_engine(
            url,
            connect_args={"check_same_thread": False, "timeout": 30},
            pool_size=pool_size,
            max_overflow=0,
        )
        busy_ms = get_settings().sqlite_busy_timeout_ms

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_conn, _record):  # type: ignore[no-untyped-def]
            # Let SQLAlchemy, not pysqlite, open transactions, so BEGIN IMMEDIATE works.
            dbapi_conn.isolation_level = None
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute(f"PRAGMA busy_timeout={int(busy_ms)}")
            # NORMAL in WAL mode: a commit is atomic and consistent after a crash of the process or
            # the OS; only a power loss can lose the last transactions before the next checkpoint.
            # FULL syncs the WAL on every commit (ROADLAB_SQLITE_SYNCHRONOUS=FULL; docs/security.md).
            cur.execute(f"PRAGMA synchronous={get_settings().sqlite_synchronous}")
            cur.close()

        gate = _WriteGate(busy_ms / 1000.0)

        @event.listens_for(engine, "begin")
        def _sqlite_begin(conn):  # type: ignore[no-untyped-def]
            if conn.get_execution_options().get(READ_ONLY_OPTION):
                conn.exec_driver_sql("PRAGMA query_only=ON")
                conn.exec_driver_sql("BEGIN DEFERRED")
            else:
                # Writers take the lock up front: no deadlocking lock upgrades between connections.
                conn.exec_driver_sql("PRAGMA query_only=OFF")
                dbapi_conn = conn.connection.dbapi_connection
                gate.acquire(dbapi_conn)
                try:
                    conn.exec_driver_sql("BEGIN IMMEDIATE")
                except BaseException:
                    gate.release(dbapi_conn)
                    raise

        def _end(conn):  # type: ignore[no-untyped-def]
            # Just before the COMMIT/ROLLBACK: a writer let in now meets the busy handler for the
            # microseconds the COMMIT takes, never for a whole transaction.
            gate.release(conn.connection.dbapi_connection)

        event.listen(engine, "commit", _end)
        event.listen(engine, "rollback", _end)

        @event.listens_for(engine, "checkin")
        def _returned(dbapi_conn, _record):  # type: ignore[no-untyped-def]
            gate.release(dbapi_conn)  # a connection dropped without COMMIT/ROLLBACK frees the gate too

        return engine
    return create_engine(
        url, pool_pre_ping=True, pool_size=10, max_overflow=max(pool_size - 10, 0), pool_timeout=30
    )


READ_ONLY_OPTION = "roadlab_read_only"
READ_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


@lru_cache
def engine_for(url: str) -> Engine:
    return make_engine(url)


def get_engine() -> Engine:
    return engine_for(get_settings().resolved_database_url)


@lru_cache
def _sessionmaker_for(url: str, read_only: bool = False) -> sessionmaker[Session]:
    engine = engine_for(url)
    bind = engine.execution_options(**{READ_ONLY_OPTION: True}) if read_only else engine
    return sessionmaker(bind=bind, expire_on_commit=False)


def session_for(url: str, read_only: bool = False) -> Session:
    """A session on the database at `url` (for threads that outlive a change of settings)."""
    return _sessionmaker_for(url, read_only)()


def new_session(read_only: bool = False) -> Session:
    """A session; `read_only` ones never take SQLite's write lock (and refuse to write)."""
    return _sessionmaker_for(get_settings().resolved_database_url, read_only)()


@contextmanager
def transaction(read_only: bool = False) -> Iterator[Session]:
    """A session for one unit of work: commits when the block succeeds, rolls back on any error
    (and re-raises it), always closes. `read_only` as in `new_session`."""
    session = new_session(read_only=read_only)
    try:
        yield session
        session.commit()
    except BaseException:
        session.rollback()
        raise
    finally:
        session.close()


def get_session(request: Request) -> Iterator[Session]:
    """Request-scoped session: commit on success, roll back on any error. GET/HEAD read only."""
    with transaction(read_only=request.method in READ_METHODS) as session:
        yield session


_slots: RunVar[anyio.Semaphore] = RunVar("roadlab_request_slots")  # one per event loop


async def request_slot() -> AsyncIterator[None]:
    """App-wide dependency: at most `request_slots` requests run endpoint code at once (see above)."""
    gate = _slots.get(None)
    if gate is None:
        gate = anyio.Semaphore(get_settings().request_slots)
        _slots.set(gate)
    async with gate:
        yield


def size_thread_pool() -> None:
    """Give the default thread pool its tokens (call from the app's lifespan, in the event loop)."""
    anyio.to_thread.current_default_thread_limiter().total_tokens = thread_tokens(
        get_settings().request_slots
    )


# scope="function": commit before the response is sent, so a failed commit is never reported as success.
SessionDep = Annotated[Session, Depends(get_session, scope="function")]
SlotDep = Depends(request_slot, scope="function")
