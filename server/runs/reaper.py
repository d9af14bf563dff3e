"""Background lease reaper: every `reaper_interval_s`, interrupt runs whose lease has passed."""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator

from sqlalchemy.exc import SQLAlchemyError

from server.config import get_settings
from server.db import new_session
from server.runs.service import reap_expired_leases

log = logging.getLogger("roadlab.reaper")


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
    """Run the reaper for the lifetime of the app (FastAPI lifespan)."""
    task = asyncio.create_task(_loop(get_settings().reaper_interval_s), name="lease-reaper")
    try:
        yield
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
