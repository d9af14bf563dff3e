"""Campaign scheduling: materialise the next run in block order; pause on failure; finish.

A campaign keeps at most one run in flight (queued, claimed or running), so blocks and their
repetitions execute strictly in order on its rig; a completed run materialises the next one.
Only completed runs count towards a block: after a failure and a resume, the repetition that
failed is run again. Runs tell the campaign of a terminal run through `on_run_terminal`,
registered with `server.runs.service.on_terminal` at app start (`install`).
"""

from __future__ import annotations

from datetime import datetime
from typing import TYPE_CHECKING

from sqlalchemy.orm import Session

from server.campaigns import repository
from server.campaigns.models import Campaign
from server.rigs import service as rigs
from server.rigs.schemas import RigLimitOverrides
from server.runs import service as runs
from server.runs.schemas import ControllerSpec

if TYPE_CHECKING:
    from server.runs.models import Run


def advance(session: Session, campaign: Campaign, now: datetime) -> Run | None:
    """Materialise the campaign's next run if it is active and has none pending; the new run."""
    if campaign.state != "active" or runs.pending_run_of_campaign(session, campaign.id) is not None:
        return None
    done = runs.completed_per_block(session, campaign.id)
    for block in repository.blocks_of(session, campaign.id):
        if done[block.id] < block.repetitions:
            not_before = campaign.start_at if campaign.start_at and campaign.start_at > now else None
            return runs.new_run(
                session,
                rig=rigs.get_rig(session, campaign.rig_id),
                reference=runs.load_reference(session, block.reference_id),
                controller=ControllerSpec(kind=block.controller_kind, gains=block.gains),  # type: ignore[arg-type]
                overrides=RigLimitOverrides(**block.limit_overrides),
                priority=campaign.priority,
                not_before=not_before,
                campaign_id=campaign.id,
                block_id=block.id,
                repetition=done[block.id] + 1,
                created_by=f"campaign {campaign.id}",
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
    if run.campaign_id is None:
        return
    campaign = repository.get_fresh(session, run.campaign_id)
    if campaign is None:
        return
    if campaign.state == "cancelled":
        if retry is not None:
            runs.abort_queued(retry, now, "campaign cancelled")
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
    block = repository.block(session, run.block_id) if run.block_id is not None else None
    return None if block is None else block.position + 1


def install() -> None:
    """Have runs call `on_run_terminal` (app start; registering again replaces it)."""
    runs.on_terminal("campaigns", on_run_terminal)
