"""Who depends on a recording: found by foreign-key inspection, plus checks other domains register.

A recording may not be deleted while anything refers to it. Every table whose foreign key
points at ``recordings.id`` (e.g. ``fits.recording_id``) is found automatically from the
ORM metadata; domains whose references are not foreign keys can add a check with
:func:`register_dependent_check`.
"""

from __future__ import annotations

from collections.abc import Callable

from sqlalchemy import func, inspect, select
from sqlalchemy.orm import Session

from server.db import Base

# Tables of this domain: they belong to the recording and are deleted with it.
_OWN_TABLES = {"recordings", "recording_channels", "channel_data"}

DependentCheck = Callable[[Session, int], int]
_checks: dict[str, DependentCheck] = {}


def register_dependent_check(label: str, check: DependentCheck) -> None:
    """Register ``check(session, recording_id) -> number of dependents`` under ``label``."""
    _checks[label] = check


def dependents_of(session: Session, recording_id: int) -> dict[str, int]:
    """Non-zero counts of dependents per table/label, e.g. ``{"fits": 2}``."""
    import server.models  # noqa: F401  (every domain's tables on Base.metadata)

    found: dict[str, int] = {}
    inspector = inspect(session.connection())
    for table in Base.metadata.sorted_tables:
        if table.name in _OWN_TABLES or not inspector.has_table(table.name):
            continue
        for fk in table.foreign_keys:
            if fk.column.table.name == "recordings" and fk.column.name == "id":
                n = (
                    session.scalar(select(func.count()).select_from(table).where(fk.parent == recording_id))
                    or 0
                )
                if n:
                    found[table.name] = found.get(table.name, 0) + int(n)
    for label, check in _checks.items():
        n = int(check(session, recording_id))
        if n:
            found[label] = found.get(label, 0) + n
    return found
