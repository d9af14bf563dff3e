"""Shared fixtures: a migrated database per test module (SQLite file, or PostgreSQL), an API client."""

from __future__ import annotations

import os
import subprocess
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent


def _find_shared_data() -> Path:
    """`../shared/data` beside the checkout; for a local clone (CI, fresh-clone checks), beside its origin."""
    candidates = [Path(os.environ["ROADLAB_SHARED_DATA"])] if os.environ.get("ROADLAB_SHARED_DATA") else []
    candidates.append(REPO_ROOT.parent / "shared" / "data")
    try:
        origin = subprocess.run(
            ["git", "-C", str(REPO_ROOT), "config", "--get", "remote.origin.url"],
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        origin = ""
    if origin and "://" not in origin and Path(origin).is_dir():
        candidates.append(Path(origin).resolve().parent / "shared" / "data")
    return next((c for c in candidates if c.is_dir()), candidates[0])


SHARED_DATA = _find_shared_data()
POSTGRES_ADMIN_URL = os.environ.get(
    "ROADLAB_TEST_POSTGRES_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test"
)


def postgres_available() -> str | None:
    """None when the CI PostgreSQL answers, else the reason it does not."""
    try:
        import psycopg

        with psycopg.connect(POSTGRES_ADMIN_URL.replace("+psycopg", ""), connect_timeout=3):
            return None
    except Exception as exc:  # any failure means: not here
        return f"PostgreSQL at {POSTGRES_ADMIN_URL} not reachable: {exc.__class__.__name__}: {exc}"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    assert SHARED_DATA.is_dir(), f"test data expected at {SHARED_DATA}"
    return SHARED_DATA


def _configure(monkeypatch: pytest.MonkeyPatch, url: str, data_dir: Path) -> None:
    from server.config import get_settings

    monkeypatch.setenv("ROADLAB_DATABASE_URL", url)
    monkeypatch.setenv("ROADLAB_DATA_DIR", str(data_dir))
    monkeypatch.setenv("ROADLAB_DEMO_DATA", "false")
    get_settings.cache_clear()


@pytest.fixture
def sqlite_url(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    url = f"sqlite:///{tmp_path / 'roadlab-test.sqlite3'}"
    _configure(monkeypatch, url, tmp_path)
    yield url
    from server.config import get_settings

    get_settings.cache_clear()


@pytest.fixture
def postgres_url(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """A fresh, empty schema on the CI PostgreSQL server, dropped afterwards."""
    reason = postgres_available()
    if reason and os.environ.get("ROADLAB_REQUIRE_POSTGRES") == "1":
        pytest.fail(f"{reason} (CI requires PostgreSQL: ROADLAB_REQUIRE_POSTGRES=1)")
    if reason:
        pytest.skip(reason)  # only outside CI: .ci/run sets ROADLAB_REQUIRE_POSTGRES=1
    import psycopg

    schema = f"t_{uuid.uuid4().hex[:12]}"
    base = POSTGRES_ADMIN_URL.replace("+psycopg", "")
    with psycopg.connect(base, autocommit=True) as conn:
        conn.execute(f'CREATE SCHEMA "{schema}"')
    sep = "&" if "?" in POSTGRES_ADMIN_URL else "?"
    url = f"{POSTGRES_ADMIN_URL}{sep}options=-csearch_path%3D{schema}"
    _configure(monkeypatch, url, tmp_path)
    yield url
    from server.config import get_settings
    from server.db import engine_for

    engine_for(get_settings().resolved_database_url).dispose()
    get_settings.cache_clear()
    with psycopg.connect(base, autocommit=True) as conn:
        conn.execute(f'DROP SCHEMA "{schema}" CASCADE')


@pytest.fixture(params=["sqlite", "postgres"])
def database_url(request: pytest.FixtureRequest) -> str:
    """Parametrised over both backends: API suites use this to run on SQLite and PostgreSQL."""
    return request.getfixturevalue(f"{request.param}_url")


@pytest.fixture
def client(database_url: str) -> Iterator[object]:
    """A TestClient on a freshly migrated database (alembic upgrade head, never create_all)."""
    from fastapi.testclient import TestClient

    from server.main import create_app
    from server.migrate import upgrade

    upgrade(database_url)
    with TestClient(create_app()) as c:
        yield c
