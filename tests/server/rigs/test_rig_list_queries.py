"""GET /api/rigs costs a fixed number of SQL statements per page, not a few per rig (issue 15: the
per-rig utilisation queries made a 50-rig page cost ~300 statements, and 64 concurrent clients on
SQLite collapsed to ~1 req/s behind it)."""

from __future__ import annotations

import threading

from sqlalchemy import event

from server.config import get_settings
from server.db import engine_for
from tests.server.runs.lab import Lab

# the app's background loops share the engine: the job dispatcher ("job-dispatcher", "job-<id>")
# polls every 0.5 s and the lease reaper runs in asyncio's executor ("asyncio_<n>"); their
# statements landing inside the request would make the count flaky
_BACKGROUND_THREADS = ("job-", "asyncio_")


def _statements_of_list(client) -> int:
    engine = engine_for(get_settings().resolved_database_url)
    seen: list[str] = []

    def count(_conn, _cursor, statement, *_args) -> None:  # type: ignore[no-untyped-def]
        if not threading.current_thread().name.startswith(_BACKGROUND_THREADS):
            seen.append(statement)

    event.listen(engine, "before_cursor_execute", count)
    try:
        r = client.get("/api/rigs", params={"limit": 100})
    finally:
        event.remove(engine, "before_cursor_execute", count)
    assert r.status_code == 200, r.text
    return len(seen)


def test_listing_rigs_costs_the_same_statements_for_2_and_30_rigs(client) -> None:
    lab = Lab(client)
    for i in range(2):
        lab.rig(f"few-{i}")
    few = _statements_of_list(client)
    for i in range(28):
        lab.rig(f"many-{i}")
    many = _statements_of_list(client)
    assert many == few, (few, many)
    rigs = client.get("/api/rigs", params={"limit": 100}).json()["items"]
    assert len(rigs) == 30
    assert all(r["utilisation"]["busy"] is False and r["limits_set_by"] for r in rigs)
