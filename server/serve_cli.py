"""`roadlab serve`: migrate the database, optionally load demo data, then serve the API and web UI."""

from __future__ import annotations

import argparse

from server.config import get_settings


def add_arguments(parser: argparse.ArgumentParser) -> None:
    settings = get_settings()
    parser.add_argument("--host", default=settings.host, help="bind address (default %(default)s)")
    parser.add_argument("--port", type=int, default=settings.port, help="TCP port (default %(default)s)")
    parser.add_argument("--no-migrate", action="store_true", help="skip `alembic upgrade head` at start")


def prepare_database() -> None:
    """Migrate to the newest schema, then load the demo data into an empty database (if enabled)."""
    settings = get_settings()
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from server.demo_data import seed_demo_data
    from server.migrate import upgrade

    upgrade(settings.resolved_database_url)
    seed_demo_data()


LOOPBACK = ("127.0.0.1", "::1", "localhost")


def is_loopback(host: str) -> bool:
    return host in LOOPBACK or host.startswith("127.")


def refuse_open_bind_without_users(host: str) -> None:
    """No user means nobody can sign in: such a server must not be reachable from the network."""
    if is_loopback(host):
        return
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from roadlab_core.cli import CliError
    from server.auth import service
    from server.db import new_session

    session = new_session(read_only=True)
    try:
        has_users = service.has_users(session)
    finally:
        session.close()
    if not has_users:
        raise CliError(
            f"refusing to serve on {host}: no user exists yet. Create the first admin with"
            " `roadlab user add NAME --role admin`, or serve on 127.0.0.1"
        )


def run(args: argparse.Namespace) -> int:
    import uvicorn

    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from server.http_limits import uvicorn_options
    from server.main import create_app

    if not args.no_migrate:
        prepare_database()
    refuse_open_bind_without_users(args.host)

    uvicorn.run(
        create_app(), host=args.host, port=args.port, log_level="info", **uvicorn_options(get_settings())
    )
    return 0
