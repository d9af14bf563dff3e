"""Imports every domain's ORM models so Base.metadata is complete (the app, Alembic, tests)."""

from server.audit import models as audit
from server.auth import models as auth
from server.campaigns import models as campaigns
from server.fatigue import models as fatigue
from server.fits import models as fits
from server.iterations import models as iterations
from server.jobs import models as jobs
from server.recordings import models as recordings
from server.references import models as references
from server.rigs import models as rigs
from server.runs import models as runs
from server.workers import models as workers

__all__ = [
    "audit",
    "auth",
    "campaigns",
    "fatigue",
    "fits",
    "iterations",
    "jobs",
    "recordings",
    "references",
    "rigs",
    "runs",
    "workers",
]
