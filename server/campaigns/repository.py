"""Queries of the campaigns domain (campaigns and their ordered blocks)."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import select
from sqlalchemy.orm import Session

from server.campaigns.models import Campaign, CampaignBlock
from server.kit import repository as kit


def get(session: Session, campaign_id: int, *, for_update: bool = False) -> Campaign | None:
    return kit.get(session, Campaign, campaign_id, for_update=for_update)


def get_fresh(session: Session, campaign_id: int) -> Campaign | None:
    """Re-read from the database (another flush in this transaction may have changed it)."""
    return session.get(Campaign, campaign_id, populate_existing=True)


def page(
    session: Session, *, state: str | None, rig_id: int | None, offset: int, limit: int
) -> tuple[Sequence[Campaign], int]:
    stmt = select(Campaign)
    if state is not None:
        stmt = stmt.where(Campaign.state == state)
    if rig_id is not None:
        stmt = stmt.where(Campaign.rig_id == rig_id)
    return kit.page(session, stmt, order_by=Campaign.id.desc(), offset=offset, limit=limit)


def add(session: Session, row: Campaign | CampaignBlock) -> None:
    kit.add(session, row)


def blocks_of(session: Session, campaign_id: int) -> list[CampaignBlock]:
    return list(
        session.execute(
            select(CampaignBlock)
            .where(CampaignBlock.campaign_id == campaign_id)
            .order_by(CampaignBlock.position)
        ).scalars()
    )


def block(session: Session, block_id: int) -> CampaignBlock | None:
    return session.get(CampaignBlock, block_id)
