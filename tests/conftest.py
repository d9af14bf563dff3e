"""Shared fixtures: a database per test (SQLite file or PostgreSQL; empty, or at head copied from a
session template), an API client signed in with a role."""

from __future__ import annotations

import os
import subprocess
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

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


def _require_postgres(reason: str | None) -> None:
    """Fail in CI, skip elsewhere, when PostgreSQL does not answer (`reason`)."""
    if reason and os.environ.get("ROADLAB_REQUIRE_POSTGRES") == "1":
        pytest.fail(f"{reason} (CI requires PostgreSQL: ROADLAB_REQUIRE_POSTGRES=1)")
    if reason:
        pytest.skip(reason)  # only outside CI: .ci/run sets ROADLAB_REQUIRE_POSTGRES=1


# `./scripts/test` runs the suite in two parts: the parallel-safe majority in two pytest-xdist
# processes, then the timing-sensitive tests alone (`--part`). Timing-sensitive: real processes and
# real-time loops (1 kHz workers, the rig emulator, a browser), and leases, heartbeats and watchdogs
# measured on the wall clock, which a second busy process on a 2-core machine can push past their
# deadlines. Whole directories by path (SERIAL_DIRS), single modules or tests by `@pytest.mark.serial`.
SERIAL_DIRS = ("tests/e2e/",)  # every test here starts `roadlab serve` / `roadlab worker` / Chromium


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--part",
        choices=("all", "parallel", "serial"),
        default="all",
        help="run only the timing-sensitive tests (serial: marked serial or in tests/e2e) or only the others "
        "(parallel); ./scripts/test runs both",
    )


def is_serial(item: pytest.Item) -> bool:
    return item.get_closest_marker("serial") is not None or item.nodeid.startswith(SERIAL_DIRS)


def pytest_ignore_collect(collection_path: Path, config: pytest.Config) -> bool | None:
    """The serial part does not import test modules that cannot hold a serial test (collecting the API
    fuzzer alone builds a test per operation): outside SERIAL_DIRS, a module without the marker."""
    if config.getoption("--part") != "serial" or collection_path.suffix != ".py":
        return None
    if not collection_path.name.startswith("test_"):
        return None
    try:
        rel = collection_path.resolve().relative_to(REPO_ROOT).as_posix()
    except ValueError:  # a test file outside the repository: collect it
        return None
    if rel.startswith(SERIAL_DIRS) or "pytest.mark.serial" in collection_path.read_text(encoding="utf-8"):
        return None
    return True


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    part = config.getoption("--part")
    if part == "all":
        return
    keep = [item for item in items if is_serial(item) == (part == "serial")]
    dropped = [item for item in items if is_serial(item) != (part == "serial")]
    if dropped:
        config.hook.pytest_deselected(items=dropped)
        items[:] = keep


@pytest.fixture(scope="session")
def shared_data() -> Path:
    assert SHARED_DATA.is_dir(), f"test data expected at {SHARED_DATA}"
    return SHARED_DATA


def _configure(monkeypatch: pytest.MonkeyPatch, url: str, data_dir: Path) -> None:
    from server.config import get_settings

    monkeypatch.setenv("ROADLAB_DATABASE_URL", url)
    monkeypatch.setenv("ROADLAB_DATA_DIR", str(data_dir))
    monkeypatch.setenv("ROADLAB_DEMO_DATA", "false")
    monkeypatch.setenv("ROADLAB_ALLOWED_HOSTS", "testserver")  # TestClient's Host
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
    _require_postgres(postgres_available())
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

    _dispose_engine(get_settings().resolved_database_url)
    get_settings.cache_clear()
    with psycopg.connect(base, autocommit=True) as conn:
        conn.execute(f'DROP SCHEMA "{schema}" CASCADE')


@pytest.fixture(params=["sqlite", "postgres"])
def database_url(request: pytest.FixtureRequest) -> str:
    """Parametrised over both backends, EMPTY (for the migration tests and tests that migrate)."""
    return request.getfixturevalue(f"{request.param}_url")


# A migrated database per test costs an alembic upgrade head per test (0.6 s on SQLite, 2 s on
# PostgreSQL on a loaded 2-core machine, 400+ API tests). Each session migrates ONE template per
# backend (alembic, never create_all) and every test gets a fresh copy of it: a file copy on
# SQLite, CREATE DATABASE ... TEMPLATE on PostgreSQL (tens of ms).


def _dispose_engine(url: str) -> None:
    from server.db import engine_for

    engine_for(url).dispose()


@pytest.fixture(scope="session")
def _sqlite_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from server.migrate import upgrade

    path = tmp_path_factory.mktemp("template") / "roadlab-template.sqlite3"
    upgrade(f"sqlite:///{path}")
    _dispose_engine(f"sqlite:///{path}")
    assert not path.with_name(path.name + "-wal").exists()  # all of it is in the one file copied
    return path


@pytest.fixture(scope="session")
def _postgres_template() -> Iterator[str]:
    """Name of a migrated template database on the CI PostgreSQL server (dropped at the end)."""
    reason = postgres_available()
    if reason:
        yield ""  # postgres_url fails or skips with the reason
        return
    import psycopg

    name = f"roadlab_tpl_{uuid.uuid4().hex[:12]}"
    base = POSTGRES_ADMIN_URL.replace("+psycopg", "")
    with psycopg.connect(base, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    url = POSTGRES_ADMIN_URL.rsplit("/", 1)[0] + f"/{name}"
    from server.migrate import upgrade

    upgrade(url)
    _dispose_engine(url)
    yield name
    with psycopg.connect(base, autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture
def migrated_sqlite_url(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, _sqlite_template: Path
) -> Iterator[str]:
    import shutil

    from server.config import get_settings

    # copied BEFORE the settings name it: a background loop of a module's running app (the fuzzer's
    # lease reaper) that reads the settings must not open, and so create, an empty database first
    # (its WAL then hides the copied tables: "no such table: users", seen once)
    path = tmp_path / "roadlab-test.sqlite3"
    shutil.copyfile(_sqlite_template, path)
    url = f"sqlite:///{path}"
    _configure(monkeypatch, url, tmp_path)
    yield url
    get_settings.cache_clear()


@pytest.fixture
def migrated_postgres_url(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, _postgres_template: str
) -> Iterator[str]:
    """A fresh database at head, copied from the session's template."""
    if not _postgres_template:
        _require_postgres(postgres_available())
    import psycopg

    name = f"t_{uuid.uuid4().hex[:12]}"
    base = POSTGRES_ADMIN_URL.replace("+psycopg", "")
    with psycopg.connect(base, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}" TEMPLATE "{_postgres_template}"')
    url = POSTGRES_ADMIN_URL.rsplit("/", 1)[0] + f"/{name}"
    _configure(monkeypatch, url, tmp_path)
    yield url
    from server.config import get_settings

    _dispose_engine(get_settings().resolved_database_url)
    get_settings.cache_clear()
    with psycopg.connect(base, autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture(params=["sqlite", "postgres"])
def migrated_database_url(request: pytest.FixtureRequest) -> str:
    """Parametrised over both backends, at head: API suites run on SQLite and PostgreSQL."""
    return request.getfixturevalue(f"migrated_{request.param}_url")


@pytest.fixture
def client(migrated_database_url: str) -> Iterator[Any]:
    """A TestClient on a fresh database at head (a copy of the session's migrated template),
    signed in as an admin (a bearer token of the user "admin"). Other roles: `as_role`,
    `anon_client`; the worker protocol: `worker_headers`."""
    from server.main import create_app
    from tests.auth_support import signed_in_client

    with signed_in_client(create_app(), "admin") as c:
        yield c


@pytest.fixture
def as_role(client: Any) -> Callable[[str], Any]:
    """as_role("viewer"|"engineer"|"operator"|"admin") -> a TestClient on the same app as that role."""
    from tests.auth_support import signed_in_client

    return lambda role: signed_in_client(client.app, role)


@pytest.fixture
def anon_client(client: Any) -> Any:
    """A TestClient on the same app with no credentials."""
    from fastapi.testclient import TestClient

    return TestClient(client.app)


@pytest.fixture
def worker_headers(client: Any) -> Callable[[str], dict[str, str]]:
    """worker_headers(rig_name) -> Authorization headers of a worker token bound to that rig."""
    from tests.auth_support import worker_headers as headers

    return headers
