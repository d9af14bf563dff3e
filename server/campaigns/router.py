"""HTTP routes of campaigns: create, list, read with progress, pause, resume, cancel."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body

from server.campaigns import service
from server.campaigns.schemas import CampaignCreate, CampaignList, CampaignRead, CampaignState
from server.db import SessionDep
from server.ids import DbId, DbIdFilter, PageDep, Text

router = APIRouter(prefix="/campaigns", tags=["campaigns"])


@router.post("", status_code=201, response_model=CampaignRead)
def create_campaign(body: CampaignCreate, session: SessionDep) -> CampaignRead:
    """Every block's reference is checked against the rig (422 naming the block); the first run is queued."""
    return service.to_read(session, service.create_campaign(session, body))


@router.get("", response_model=CampaignList)
def list_campaigns(
    session: SessionDep,
    page: PageDep,
    state: CampaignState | None = None,
    rig_id: DbIdFilter = None,
) -> CampaignList:
    return service.list_campaigns(session, state=state, rig_id=rig_id, offset=page.offset, limit=page.limit)


@router.get("/{campaign_id}", response_model=CampaignRead)
def read_campaign(campaign_id: DbId, session: SessionDep) -> CampaignRead:
    return service.to_read(session, service.get_campaign(session, campaign_id))


@router.post("/{campaign_id}/pause", response_model=CampaignRead)
def pause_campaign(
    campaign_id: DbId,
    session: SessionDep,
    reason: Annotated[Text | None, Body(embed=True, max_length=2000)] = None,
) -> CampaignRead:
    return service.to_read(session, service.pause_campaign(session, campaign_id, reason))


@router.post("/{campaign_id}/resume", response_model=CampaignRead)
def resume_campaign(campaign_id: DbId, session: SessionDep) -> CampaignRead:
    return service.to_read(session, service.resume_campaign(session, campaign_id))


@router.post("/{campaign_id}/cancel", response_model=CampaignRead)
def cancel_campaign(campaign_id: DbId, session: SessionDep) -> CampaignRead:
    return service.to_read(session, service.cancel_campaign(session, campaign_id))
