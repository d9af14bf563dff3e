"""HTTP routes of rigs: create, list, read (with utilisation), update."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter

from server.audit import service as audit
from server.auth.deps import Admin, Operator, ViewerDep
from server.db import SessionDep
from server.ids import DbId, PageDep
from server.rigs import service
from server.rigs.schemas import RigCreate, RigLimitVersionRead, RigList, RigRead, RigUpdate

router = APIRouter(prefix="/rigs", tags=["rigs"], dependencies=[ViewerDep])


@router.post("", status_code=201, response_model=RigRead)
def create_rig(body: RigCreate, admin: Admin, session: SessionDep) -> RigRead:
    rig = service.create(session, body, admin)
    audit.record(session, admin, "rig.create", "rig", rig.id, {"name": rig.name, "kind": rig.kind})
    return rig


@router.get("", response_model=RigList)
def list_rigs(
    session: SessionDep,
    page: PageDep,
    kind: Literal["sim", "udp"] | None = None,
) -> RigList:
    return service.list_rigs(session, kind=kind, offset=page.offset, limit=page.limit)


@router.get("/{rig_id}", response_model=RigRead)
def read_rig(rig_id: DbId, session: SessionDep) -> RigRead:
    return service.read(session, rig_id)


@router.patch("/{rig_id}", response_model=RigRead)
def update_rig(rig_id: DbId, body: RigUpdate, actor: Operator, session: SessionDep) -> RigRead:
    """Admins change anything. Operators may tighten the limits (403 naming any limit that would
    loosen) and edit the description. A change of limits is a new version (who, when)."""
    before = service.read(session, rig_id)
    rig = service.update(session, rig_id, body, actor)
    changes = body.model_dump(mode="json", exclude_unset=True)
    if "limits" in changes:
        changes["limits_before"] = before.limits.model_dump(mode="json", exclude_none=True)
        changes["limits_version"] = rig.limits_version
    audit.record(session, actor, "rig.update", "rig", rig_id, changes)
    return rig


@router.get("/{rig_id}/limits", response_model=list[RigLimitVersionRead])
def rig_limit_history(rig_id: DbId, session: SessionDep) -> list[RigLimitVersionRead]:
    """Every version of the rig's safety limits, newest first: the limits, who set them, when."""
    return service.limit_history(session, rig_id)
