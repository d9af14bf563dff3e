"""Shared request types of the API: database ids, pagination bounds and NUL-free text.

Every router and request schema takes its ids, pages and text fields from here, so that input the
database cannot store or compare is refused with a 422 (and a reason) before it reaches SQL:

- ids are INTEGER columns (32-bit on PostgreSQL): an id outside ``[1, MAX_DB_INT]`` names nothing;
- list offsets are bound as 64-bit integers, pages hold at most ``MAX_PAGE_LIMIT`` items;
- PostgreSQL text cannot hold NUL characters (SQLite can, but the API behaves the same on both).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import Depends, Path, Query
from pydantic import AfterValidator, Field

MAX_DB_INT = 2**31 - 1  # largest INTEGER on PostgreSQL (SQLite's are 64-bit)
MAX_OFFSET = 2**63 - 1  # OFFSET is bound as a 64-bit integer on both backends
MAX_PAGE_LIMIT = 500
DEFAULT_PAGE_LIMIT = 50

# A path id: out of range is a 422 (a non-existent id in range is a 404).
DbId = Annotated[int, Path(ge=1, le=MAX_DB_INT, description=f"object id in [1, {MAX_DB_INT}]")]
# An optional id filter in the query string.
DbIdFilter = Annotated[int | None, Query(ge=1, le=MAX_DB_INT, description=f"object id in [1, {MAX_DB_INT}]")]
# An id in a JSON body (pydantic field).
BodyId = Annotated[int, Field(ge=1, le=MAX_DB_INT, description=f"object id in [1, {MAX_DB_INT}]")]
# Any other integer stored in an INTEGER column (a worker's pid, ...).
DbInt = Annotated[int, Field(ge=-MAX_DB_INT, le=MAX_DB_INT)]


def refuse_nul(value: Any) -> Any:
    """`value` unchanged; ValueError (422) if it is or holds (at any depth) a string with a NUL character."""
    if _contains_nul(value):
        raise ValueError("text must not contain NUL characters")
    return value


def _contains_nul(value: Any) -> bool:
    if isinstance(value, str):
        return "\x00" in value
    if isinstance(value, dict):
        return any(_contains_nul(k) or _contains_nul(v) for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return any(_contains_nul(v) for v in value)
    return False


# Text the database can store and compare: a str without NUL (for body fields, query and path params).
Text = Annotated[str, AfterValidator(refuse_nul)]


@dataclass(frozen=True)
class Page:
    """One page of a list: skip `offset` items, return at most `limit`."""

    offset: int
    limit: int


def _page(
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET, description="items to skip")] = 0,
    limit: Annotated[int, Query(ge=1, le=MAX_PAGE_LIMIT, description="page size")] = DEFAULT_PAGE_LIMIT,
) -> Page:
    return Page(offset=offset, limit=limit)


# The pagination query parameters of every list endpoint.
PageDep = Annotated[Page, Depends(_page)]
