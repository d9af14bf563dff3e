"""Campaign scheduling: materialise the next run in block order; pause on failure; finish.

A campaign keeps at most one run in flight (queued, claimed or running), so blocks and their
repetitions execute strictly in order on its rig; a completed run materialises the next one.
Only completed runs count towards a block: after a failure and a resume, the repetition that
failed is run again.
"""

from __future__ import annotations

from collections import Counter
from datetime import datetime

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.campaigns.models import Campaign, CampaignBlock
from server.rigs.schemas import RigLimitOverrides
from server.runs.models import ACTIVE_STATES, Run
from server.runs.schemas import ControllerSpec


def blocks_of(session: Session, campaign_id: int) -> list[CampaignBlock]:
    return list(
        session.execute(
            select(CampaignBlock)
            .where(CampaignBlock.campaign_id == campaign_id)
            .order_by(CampaignBlock.position)
        ).scalars()
    )


def completed_per_block(session: Session, campaign_id: int) -> Counter[int]:
    rows = session.execute(
        select(Run.block_id, func.count())
        .where(Run.campaign_id == campaign_id, Run.state == "completed")
        .group_by(Run.block_id)
    ).all()
    return Counter({int(block_id): int(n) for block_id, n in rows if block_id is not None})


def pending_run(session: Session, campaign_id: int) -> Run | None:
    return (
        session.execute(
            select(Run)
            .where(Run.campaign_id == campaign_id, Run.state.in_(("queued", *ACTIVE_STATES)))
            .order_by(Run.id)
            .limit(1)
        )
        .scalars()
        .first()
    )


def advance(session: Session, campaign: Campaign, now: datetime) -> Run | None:
    """Materialise the campaign's next run if it is active and has none pending; the new run."""
    from server.rigs.service import get_rig
    from server.runs.reference_source import load_reference
    from server.runs.service import new_run

    if campaign.state != "active" or pending_run(session, campaign.id) is not None:
        return None
    done = completed_per_block(session, campaign.id)
    for block in blocks_of(session, campaign.id):
        if done[block.id] < block.repetitions:
            not_before = campaign.start_at if campaign.start_at and campaign.start_at > now else None
            return new_run(
                session,
                rig=get_rig(session, campaign.rig_id),
                reference=load_reference(session, block.reference_id),
                controller=ControllerSpec(kind=block.controller_kind, gains=block.gains),  # type: ignore[arg-type]
                overrides=RigLimitOverrides(**block.limit_overrides),
                priority=campaign.priority,
                not_before=not_before,
                campaign_id=campaign.id,
                block_id=block.id,
                repetition=done[block.id] + 1,
            )
    campaign.state = "completed"
    campaign.finished_at = now
    session.flush()
    return None


def pause(campaign: Campaign, reason: str, now: datetime) -> None:
    campaign.state = "paused"
    campaign.pause_reason = reason
    campaign.paused_at = now


def on_run_terminal(session: Session, run: Run, retry: Run | None, now: datetime) -> None:
    """Called once per run reaching a terminal state (with the retry the policy created, if any)."""
    from server.runs.lifecycle import transition

    campaign = session.get(Campaign, run.campaign_id, populate_existing=True)
    if campaign is None:
        return
    if campaign.state == "cancelled":
        if retry is not None:
            transition(retry, "aborted", now, "campaign cancelled")
        return
    if run.state == "completed":
        advance(session, campaign, now)
        return
    if retry is not None:
        return  # the retry is the campaign's pending run; blocks stay in order
    if campaign.state == "active":
        detail = f": {run.terminal_reason}" if run.terminal_reason else ""
        pause(
            campaign,
            f"run {run.id} (block {_position(session, run)}, repetition {run.repetition}) "
            f"ended {run.state}{detail}",
            now,
        )
    session.flush()


def _position(session: Session, run: Run) -> int | None:
    block = session.get(CampaignBlock, run.block_id) if run.block_id is not None else None
    return None if block is None else block.position + 1
