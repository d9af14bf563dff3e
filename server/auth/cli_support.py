"""Shared by `roadlab user` and `roadlab token`: a migrated database and one committed session."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from sqlalchemy.orm import Session


@contextmanager
def database_session() -> Iterator[Session]:
    """A session on ROADLAB_DATABASE_URL (migrated first); commits when the block succeeds."""
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from server.config import get_settings
    from server.db import transaction
    from server.migrate import upgrade

    settings = get_settings()
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    upgrade(settings.resolved_database_url)
    with transaction() as session:
        yield session
