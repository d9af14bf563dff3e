"""Who refers to a row: counts per table of every foreign key pointing at it (found from the ORM metadata).

Used to refuse deleting fits and references that others depend on (409), whichever domain
owns the referring table (runs, campaign blocks, references).
"""

from __future__ import annotations

from sqlalchemy import func, inspect, select
from sqlalchemy.orm import Session

from server.db import Base


def foreign_key_dependents(
    session: Session, table_name: str, row_id: int, column: str = "id"
) -> dict[str, int]:
    """Non-zero counts of rows whose foreign keys point at `table_name.column == row_id`, per table."""
    import server.models  # noqa: F401  (every domain's tables on Base.metadata)

    inspector = inspect(session.connection())
    found: dict[str, int] = {}
    for table in Base.metadata.sorted_tables:
        if table.name == table_name or not inspector.has_table(table.name):
            continue
        for fk in table.foreign_keys:
            if fk.column.table.name == table_name and fk.column.name == column:
                n = session.scalar(select(func.count()).select_from(table).where(fk.parent == row_id)) or 0
                if n:
                    found[table.name] = found.get(table.name, 0) + int(n)
    return found


def describe(found: dict[str, int]) -> str:
    """'2 runs, 1 campaign_blocks' for a 409 message."""
    return ", ".join(f"{n} {name}" for name, n in sorted(found.items()))
