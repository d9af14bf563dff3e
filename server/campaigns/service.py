"""Campaign logic: create (every block checked against the rig), read with progress, pause/resume/cancel."""

from __future__ import annotations

import math
from datetime import datetime, timedelta

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.campaigns import scheduler
from server.campaigns.models import Campaign, CampaignBlock
from server.campaigns.schemas import BlockRead, CampaignCreate, CampaignList, CampaignProgress, CampaignRead
from server.db import utcnow
from server.errors import BadInput, Conflict, NotFound
from server.rigs.service import get_rig
from server.runs import repository as run_repository
from server.runs.lifecycle import transition
from server.runs.models import ACTIVE_STATES, Run
from server.runs.reference_source import load_reference
from server.runs.schemas import ControllerSpec
from server.runs.service import after_terminal, checked_limits

UNSUCCESSFUL = ("failed", "aborted", "interrupted")


def create_campaign(session: Session, body: CampaignCreate) -> Campaign:
    rig = get_rig(session, body.rig_id)
    now = utcnow()
    campaign = Campaign(
        name=body.name.strip(),
        rig_id=rig.id,
        priority=body.priority,
        start_at=body.start_at,
        state="active",
        created_at=now,
    )
    session.add(campaign)
    session.flush()
    for position, spec in enumerate(body.blocks):
        reference = load_reference(session, spec.reference_id)
        try:
            checked_limits(rig, reference, spec.limits)
        except BadInput as exc:  # name the block in the refusal
            raise BadInput(f"block {position + 1}: {exc.detail}") from None
        repetitions = spec.repetitions
        if repetitions is None:
            assert spec.duration_s is not None
            repetitions = max(1, math.ceil(spec.duration_s / reference.duration_s - 1e-9))
        session.add(
            CampaignBlock(
                campaign_id=campaign.id,
                position=position,
                reference_id=reference.reference_id,
                repetitions=repetitions,
                duration_s=spec.duration_s,
                reference_duration_s=reference.duration_s,
                controller_kind=spec.controller.kind,
                gains=dict(spec.controller.gains),
                limit_overrides=spec.limits.model_dump(exclude_none=True),
            )
        )
    session.flush()
    scheduler.advance(session, campaign, now)
    return campaign


def get_campaign(session: Session, campaign_id: int, *, for_update: bool = False) -> Campaign:
    stmt = select(Campaign).where(Campaign.id == campaign_id).execution_options(populate_existing=True)
    if for_update and session.get_bind().dialect.name == "postgresql":
        stmt = stmt.with_for_update()
    campaign = session.execute(stmt).scalar_one_or_none()
    if campaign is None:
        raise NotFound(f"campaign {campaign_id} not found")
    return campaign


def to_read(session: Session, campaign: Campaign, now: datetime | None = None) -> CampaignRead:
    now = now or utcnow()
    runs = run_repository.runs_of_campaign(session, campaign.id)
    blocks = scheduler.blocks_of(session, campaign.id)
    current = next((r for r in runs if r.state in ("queued", *ACTIVE_STATES)), None)
    block_reads: list[BlockRead] = []
    eta_s = 0.0
    for block in blocks:
        mine = [r for r in runs if r.block_id == block.id]
        completed = sum(r.state == "completed" for r in mine)
        in_flight = [r for r in mine if r.state in ACTIVE_STATES]
        remaining_runs = max(block.repetitions - completed, 0)
        remaining_s = remaining_runs * block.reference_duration_s
        for r in in_flight:  # the current run is partly done
            fraction = float((r.progress or {}).get("fraction", 0.0))
            remaining_s -= min(max(fraction, 0.0), 1.0) * block.reference_duration_s
        if campaign.state == "cancelled":
            remaining_s = 0.0
        eta_s += remaining_s
        block_reads.append(
            BlockRead(
                id=block.id,
                position=block.position,
                reference_id=block.reference_id,
                repetitions=block.repetitions,
                duration_s=block.duration_s,
                reference_duration_s=block.reference_duration_s,
                controller=ControllerSpec(kind=block.controller_kind, gains=block.gains),  # type: ignore[arg-type]
                limits=block.limit_overrides,
                completed=completed,
                unsuccessful=sum(r.state in UNSUCCESSFUL for r in mine),
                in_flight=len(in_flight),
                fraction=min(completed / block.repetitions, 1.0),
                remaining_s=max(remaining_s, 0.0),
            )
        )
    total = sum(b.repetitions for b in blocks)
    done = sum(b.completed for b in block_reads)
    start = max(now, campaign.start_at) if campaign.start_at else now
    current_block = next(
        (b.position for b in blocks if current is not None and b.id == current.block_id), None
    )
    progress = CampaignProgress(
        runs_total=total,
        runs_completed=done,
        runs_unsuccessful=sum(b.unsuccessful for b in block_reads),
        fraction=done / total if total else 1.0,
        current_run_id=current.id if current is not None else None,
        current_block_position=current_block,
        eta_s=eta_s,
        expected_finish_at=start + timedelta(seconds=eta_s) if campaign.state == "active" else None,
    )
    return CampaignRead(
        id=campaign.id,
        name=campaign.name,
        rig_id=campaign.rig_id,
        priority=campaign.priority,
        start_at=campaign.start_at,
        state=campaign.state,  # type: ignore[arg-type]
        pause_reason=campaign.pause_reason,
        created_at=campaign.created_at,
        paused_at=campaign.paused_at,
        finished_at=campaign.finished_at,
        blocks=block_reads,
        progress=progress,
    )


def list_campaigns(
    session: Session, *, state: str | None, rig_id: int | None, offset: int, limit: int
) -> CampaignList:
    conditions = []
    if state is not None:
        conditions.append(Campaign.state == state)
    if rig_id is not None:
        conditions.append(Campaign.rig_id == rig_id)
    total = session.execute(select(func.count()).select_from(Campaign).where(*conditions)).scalar_one()
    rows = session.execute(
        select(Campaign).where(*conditions).order_by(Campaign.id.desc()).offset(offset).limit(limit)
    ).scalars()
    now = utcnow()
    return CampaignList(
        items=[to_read(session, c, now) for c in rows], total=int(total), offset=offset, limit=limit
    )


def pause_campaign(session: Session, campaign_id: int, reason: str | None) -> Campaign:
    """Stop materialising runs; a queued run is held (not claimable); a running run finishes."""
    campaign = get_campaign(session, campaign_id, for_update=True)
    if campaign.state in ("completed", "cancelled"):
        raise Conflict(f"campaign {campaign_id} is {campaign.state}; it cannot be paused")
    if campaign.state == "active":
        scheduler.pause(campaign, reason or "paused by operator", utcnow())
        session.flush()
    return campaign


def resume_campaign(session: Session, campaign_id: int) -> Campaign:
    campaign = get_campaign(session, campaign_id, for_update=True)
    if campaign.state in ("completed", "cancelled"):
        raise Conflict(f"campaign {campaign_id} is {campaign.state}; it cannot be resumed")
    if campaign.state == "paused":
        campaign.state = "active"
        campaign.pause_reason = None
        campaign.paused_at = None
        session.flush()
        scheduler.advance(session, campaign, utcnow())
    return campaign


def cancel_campaign(session: Session, campaign_id: int) -> Campaign:
    """Queued runs end `aborted`; a claimed or running run is asked to abort (fade out)."""
    campaign = get_campaign(session, campaign_id, for_update=True)
    if campaign.state in ("completed", "cancelled"):
        raise Conflict(f"campaign {campaign_id} is already {campaign.state}")
    now = utcnow()
    campaign.state = "cancelled"
    campaign.finished_at = now
    session.flush()
    for run in run_repository.runs_of_campaign(session, campaign.id):
        if run.state == "queued":
            transition(run, "aborted", now, "campaign cancelled")
            after_terminal(session, run, now)
        elif run.state in ACTIVE_STATES and not run.abort_requested:
            run.abort_requested = True
            run.abort_requested_at = now
    session.flush()
    return campaign


def campaign_runs(session: Session, campaign_id: int) -> list[Run]:
    return list(run_repository.runs_of_campaign(session, campaign_id))
