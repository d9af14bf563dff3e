"""Background lease reaper: every `reaper_interval_s`, interrupt runs whose lease has passed."""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator
from datetime import timedelta

from sqlalchemy.exc import SQLAlchemyError

from server.config import get_settings
from server.db import new_session, utcnow
from server.runs.repository import extend_active_leases
from server.runs.service import reap_expired_leases

log = logging.getLogger("roadlab.reaper")


def grant_restart_grace() -> list[int]:
    """At server start, give every run in flight one fresh lease to reach the server again.

    Its worker may have been retrying heartbeats against the server that was down; reaping at
    once would interrupt runs whose workers are alive. A dead worker's run is interrupted one
    lease after the restart. Safe for fencing: the run was never re-queued, so the only valid
    token is still the one its worker holds.
    """
    session = new_session()
    try:
        ids = extend_active_leases(session, utcnow() + timedelta(seconds=get_settings().lease_seconds))
        session.commit()
        return ids
    finally:
        session.close()


def reap_once() -> list[int]:
    """One reaping transaction; the ids of the runs it interrupted."""
    session = new_session()
    try:
        ids = reap_expired_leases(session)
        session.commit()
        return ids
    except BaseException:
        session.rollback()
        raise
    finally:
        session.close()


async def _loop(interval_s: float) -> None:
    while True:
        try:
            ids = await asyncio.to_thread(reap_once)
            if ids:
                log.warning("lease expired: interrupted runs %s", ids)
        except SQLAlchemyError as exc:  # database busy or briefly gone: try again next tick
            log.warning("lease reaper: %s: %s", exc.__class__.__name__, exc)
        except Exception:  # never let a bug stop reaping for the rest of the process
            log.exception("lease reaper failed; retrying")
        await asyncio.sleep(interval_s)


@contextlib.asynccontextmanager
async def background_reaper() -> AsyncIterator[None]:
    """Run the reaper for the lifetime of the app (FastAPI lifespan); first, before any request
    is served (claims reap too), grant the runs in flight their restart grace."""
    try:
        extended = await asyncio.to_thread(grant_restart_grace)
        if extended:
            log.warning("server start: runs %s in flight get a fresh lease to reconnect", extended)
    except Exception:  # an unmigrated or unreachable database: the loop reports it from now on
        log.exception("could not extend the leases of runs in flight at start")
    task = asyncio.create_task(_loop(get_settings().reaper_interval_s), name="lease-reaper")
    try:
        yield
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
