"""Who refers to a row: per referring table, how many of its rows point at it by a foreign key.

Read from the database's own schema (what the migrations made), so every domain's tables
count without the asking domain importing them. Used to refuse deleting a recording, fit or
reference while something depends on it (409).
"""

from __future__ import annotations

from collections.abc import Collection

from sqlalchemy import column, func, inspect, select, table
from sqlalchemy.orm import Session


def foreign_key_dependents(
    session: Session,
    table_name: str,
    row_id: int,
    *,
    column_name: str = "id",
    own_tables: Collection[str] = (),
) -> dict[str, int]:
    """Non-zero counts of rows whose foreign keys point at ``table_name.column_name == row_id``.

    ``own_tables`` are left out (rows that belong to the row and are deleted with it).
    """
    inspector = inspect(session.connection())
    found: dict[str, int] = {}
    for name in sorted(inspector.get_table_names()):
        if name == table_name or name in own_tables:
            continue
        for fk in inspector.get_foreign_keys(name):
            if fk["referred_table"] != table_name or fk["referred_columns"] != [column_name]:
                continue
            (local,) = fk["constrained_columns"]
            stmt = select(func.count()).select_from(table(name, column(local))).where(column(local) == row_id)
            n = int(session.execute(stmt).scalar_one())
            if n:
                found[name] = found.get(name, 0) + n
    return found


def describe(found: dict[str, int]) -> str:
    """'1 campaign_blocks, 2 runs' for a 409 message."""
    return ", ".join(f"{n} {name}" for name, n in sorted(found.items()))
