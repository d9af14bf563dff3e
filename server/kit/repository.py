"""What every domain's repository needs: a row by id (optionally row-locked), a counted page.

Domain repositories are modules of plain functions; these helpers hold the two queries they
all wrote again (count + page, the PostgreSQL-only `FOR UPDATE`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any, TypeVar

from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session
from sqlalchemy.orm.interfaces import ORMOption

M = TypeVar("M")


def is_postgres(session: Session) -> bool:
    return session.get_bind().dialect.name == "postgresql"


def get(
    session: Session,
    model: type[M],
    row_id: int,
    *,
    for_update: bool = False,
    options: Iterable[ORMOption] = (),
) -> M | None:
    """The row of `model` with primary key `row_id`, or None.

    ``for_update`` locks the row until the transaction ends and re-reads it (PostgreSQL
    ``SELECT ... FOR UPDATE``; SQLite needs no lock: its transaction holds the database write
    lock from BEGIN IMMEDIATE).
    """
    pk = model.__mapper__.primary_key[0]  # type: ignore[attr-defined]
    stmt = select(model).where(pk == row_id).options(*options)
    if for_update:
        stmt = stmt.execution_options(populate_existing=True)
        if is_postgres(session):
            stmt = stmt.with_for_update()
    return session.execute(stmt).scalar_one_or_none()


def page(
    session: Session,
    stmt: Select[Any],
    *,
    order_by: Any,
    offset: int,
    limit: int,
) -> tuple[Sequence[Any], int]:
    """(rows of `stmt` ordered by `order_by` (a column or a list), from `offset`, at most `limit`; total rows)."""
    total = session.execute(select(func.count()).select_from(stmt.order_by(None).subquery())).scalar_one()
    order = list(order_by) if isinstance(order_by, list | tuple) else [order_by]
    rows = session.execute(stmt.order_by(*order).offset(offset).limit(limit)).scalars().all()
    return rows, int(total)


def add(session: Session, row: M) -> M:
    """Add and flush (so the row has its id)."""
    session.add(row)
    session.flush()
    return row


def delete(session: Session, row: object) -> None:
    session.delete(row)
    session.flush()
