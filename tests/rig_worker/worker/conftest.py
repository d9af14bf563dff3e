"""Fixtures of the worker tests: the real app on a migrated SQLite database."""

from __future__ import annotations

import pytest


@pytest.fixture
def sqlite_client(sqlite_url):
    from server.main import create_app
    from server.migrate import upgrade
    from tests.auth_support import signed_in_client

    upgrade(sqlite_url)
    with signed_in_client(create_app()) as c:
        yield c
