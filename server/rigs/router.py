"""HTTP routes of rigs: create, list, read (with utilisation), update."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter

from server.db import SessionDep
from server.ids import DbId, PageDep
from server.rigs import service
from server.rigs.schemas import RigCreate, RigList, RigRead, RigUpdate

router = APIRouter(prefix="/rigs", tags=["rigs"])


@router.post("", status_code=201, response_model=RigRead)
def create_rig(body: RigCreate, session: SessionDep) -> RigRead:
    return service.to_read(session, service.create_rig(session, body))


@router.get("", response_model=RigList)
def list_rigs(
    session: SessionDep,
    page: PageDep,
    kind: Literal["sim", "udp"] | None = None,
) -> RigList:
    return service.list_rigs(session, kind=kind, offset=page.offset, limit=page.limit)


@router.get("/{rig_id}", response_model=RigRead)
def read_rig(rig_id: DbId, session: SessionDep) -> RigRead:
    return service.to_read(session, service.get_rig(session, rig_id))


@router.patch("/{rig_id}", response_model=RigRead)
def update_rig(rig_id: DbId, body: RigUpdate, session: SessionDep) -> RigRead:
    return service.to_read(session, service.update_rig(session, rig_id, body))
