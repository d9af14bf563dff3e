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
    from server.demo_data import seed_demo_data
    from server.migrate import upgrade

    upgrade(settings.resolved_database_url)
    seed_demo_data()


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from server.main import create_app

    if not args.no_migrate:
        prepare_database()
    uvicorn.run(create_app(), host=args.host, port=args.port, log_level="info")
    return 0
