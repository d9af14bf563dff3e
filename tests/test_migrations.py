"""Alembic round trip on SQLite and PostgreSQL: upgrade head -> downgrade base -> upgrade head.

Works for whatever revisions exist: it checks the whole chain, and that every table the ORM
declares exists at head and none is left after downgrading to base.
"""

from __future__ import annotations

from sqlalchemy import create_engine, inspect

from server.db import make_engine


def _tables(url: str) -> set[str]:
    engine = make_engine(url) if url.startswith("sqlite") else create_engine(url)
    try:
        return set(inspect(engine).get_table_names()) - {"alembic_version"}
    finally:
        engine.dispose()


def test_upgrade_downgrade_upgrade(database_url: str) -> None:
    import server.models  # noqa: F401
    from server.db import Base
    from server.migrate import downgrade, upgrade

    upgrade(database_url)
    at_head = _tables(database_url)
    declared = set(Base.metadata.tables)
    assert {"recordings", "recording_channels", "channel_data"} <= at_head
    assert declared <= at_head, f"tables declared by models but not migrated: {sorted(declared - at_head)}"
    downgrade(database_url, "base")
    assert _tables(database_url) == set()
    upgrade(database_url)
    assert _tables(database_url) == at_head


def test_recordings_revision_is_the_root() -> None:
    from alembic.script import ScriptDirectory

    from server.migrate import alembic_config

    script = ScriptDirectory.from_config(alembic_config())
    assert list(script.get_bases()) == ["0001_recordings"]
    assert len(script.get_heads()) == 1, "the revision chain must not fork"
    assert script.get_revision("0001_recordings").down_revision is None
