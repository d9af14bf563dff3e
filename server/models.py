"""Imports every domain's ORM models so Base.metadata is complete (Alembic, tests)."""

import importlib

for _domain in ("recordings", "fits", "references", "rigs", "runs", "campaigns", "workers"):
    try:
        importlib.import_module(f"server.{_domain}.models")
    except ModuleNotFoundError as _exc:
        if _exc.name not in (f"server.{_domain}", f"server.{_domain}.models"):
            raise
