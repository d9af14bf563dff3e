"""HTTP routes of campaigns: create, list, read with progress, pause, resume, cancel."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body

from server.audit import service as audit
from server.auth.deps import Engineer, Viewer, ViewerDep
from server.campaigns import service
from server.campaigns.schemas import CampaignCreate, CampaignList, CampaignRead, CampaignState
from server.db import SessionDep
from server.ids import DbId, DbIdFilter, PageDep, Text

router = APIRouter(prefix="/campaigns", tags=["campaigns"], dependencies=[ViewerDep])


@router.post("", status_code=201, response_model=CampaignRead)
def create_campaign(body: CampaignCreate, actor: Engineer, session: SessionDep) -> CampaignRead:
    """Every block's reference is checked against the rig (422 naming the block); the first run is queued."""
    campaign = service.create(session, body, actor)
    detail = {"name": campaign.name, "rig_id": body.rig_id, "blocks": len(body.blocks)}
    audit.record(session, actor, "campaign.create", "campaign", campaign.id, detail)
    return campaign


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
    return service.read(session, campaign_id)


@router.post("/{campaign_id}/pause", response_model=CampaignRead)
def pause_campaign(
    campaign_id: DbId,
    actor: Viewer,
    session: SessionDep,
    reason: Annotated[Text | None, Body(embed=True, max_length=2000)] = None,
) -> CampaignRead:
    campaign = service.pause(session, campaign_id, reason)
    audit.record(session, actor, "campaign.pause", "campaign", campaign_id, {"reason": reason})
    return campaign


@router.post("/{campaign_id}/resume", response_model=CampaignRead)
def resume_campaign(campaign_id: DbId, actor: Engineer, session: SessionDep) -> CampaignRead:
    """Resuming starts runs again: on a physical rig it needs an operator."""
    campaign = service.resume(session, campaign_id, actor)
    audit.record(session, actor, "campaign.resume", "campaign", campaign_id)
    return campaign


@router.post("/{campaign_id}/cancel", response_model=CampaignRead)
def cancel_campaign(campaign_id: DbId, actor: Viewer, session: SessionDep) -> CampaignRead:
    campaign = service.cancel(session, campaign_id)
    audit.record(session, actor, "campaign.cancel", "campaign", campaign_id)
    return campaign
