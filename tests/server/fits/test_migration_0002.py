"""Migration 0002_fits_references: upgrade -> downgrade -> upgrade on both backends, constraints in place."""

from __future__ import annotations

import sqlalchemy as sa

from server.db import make_engine
from server.migrate import downgrade, upgrade


def _tables(url: str) -> set[str]:
    engine = make_engine(url)
    try:
        return set(sa.inspect(engine).get_table_names())
    finally:
        engine.dispose()


def test_round_trip(database_url):
    upgrade(database_url)
    assert {"fits", "rig_references"} <= _tables(database_url)
    downgrade(database_url, "0001_recordings")
    tables = _tables(database_url)
    assert "fits" not in tables and "rig_references" not in tables and "recordings" in tables
    upgrade(database_url)
    engine = make_engine(database_url)
    try:
        insp = sa.inspect(engine)
        fks = {
            (fk["constrained_columns"][0], fk["referred_table"])
            for fk in insp.get_foreign_keys("rig_references")
        }
        assert fks == {("front_fit_id", "fits"), ("rear_fit_id", "fits")}
        assert [fk["referred_table"] for fk in insp.get_foreign_keys("fits")] == ["recordings"]
    finally:
        engine.dispose()
