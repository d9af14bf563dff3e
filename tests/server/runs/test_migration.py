"""Migration 0003: upgrade -> downgrade -> upgrade round trip, and the ORM models match it."""

from __future__ import annotations

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import create_engine, inspect

import server.models  # noqa: F401  (registers every table)
from server.db import Base
from server.migrate import downgrade, upgrade

MY_TABLES = {"rigs", "workers", "campaigns", "campaign_blocks", "runs", "run_results"}


def _tables(url: str) -> set[str]:
    engine = create_engine(url)
    try:
        return set(inspect(engine).get_table_names())
    finally:
        engine.dispose()


def test_round_trip(database_url: str) -> None:
    upgrade(database_url)
    assert _tables(database_url) >= MY_TABLES
    downgrade(database_url, "0002_fits_references")
    left = _tables(database_url)
    assert not (MY_TABLES & left) and "rig_references" in left
    upgrade(database_url)
    assert _tables(database_url) >= MY_TABLES


def test_models_match_the_migration(database_url: str) -> None:
    upgrade(database_url)
    engine = create_engine(database_url)
    try:
        with engine.connect() as conn:
            ctx = MigrationContext.configure(conn, opts={"compare_type": True})
            diffs = compare_metadata(ctx, Base.metadata)
    finally:
        engine.dispose()

    def table_of(diff: object) -> str | None:
        item = diff[0] if isinstance(diff, list) else diff
        for part in item[1:] if isinstance(item, tuple) else ():
            name = getattr(part, "name", None) if not isinstance(part, str) else None
            table = getattr(part, "table", None)
            if table is not None:
                return table.name
            if name in MY_TABLES:
                return name
            if isinstance(part, str) and part in MY_TABLES:
                return part
        return None

    mine = [d for d in diffs if table_of(d) in MY_TABLES]
    assert mine == []


def _checks(url: str) -> list[str]:
    engine = create_engine(url)
    try:
        return [str(c["sqltext"]) for c in inspect(engine).get_check_constraints("runs")]
    finally:
        engine.dispose()


def test_0006_admits_pid_dp_and_its_downgrade_does_not(database_url: str) -> None:
    upgrade(database_url)
    assert any("'pid-dp'" in c and "'backstepping'" in c for c in _checks(database_url))
    downgrade(database_url, "0005_jobs")
    checks = _checks(database_url)
    assert not any("pid-dp" in c for c in checks) and any("'backstepping'" in c for c in checks)
    upgrade(database_url)
