"""Campaign logic: create (every block checked against the rig), read with progress, pause/resume/cancel."""

from __future__ import annotations

import math
from datetime import datetime, timedelta

from sqlalchemy.orm import Session

from roadlab_core.errors import InvalidInput
from server.auth.principal import Principal
from server.campaigns import repository, scheduler
from server.campaigns.models import Campaign, CampaignBlock
from server.campaigns.schemas import BlockRead, CampaignCreate, CampaignList, CampaignProgress, CampaignRead
from server.db import utcnow
from server.errors import BadInput, Conflict, NotFound
from server.rigs import service as rigs
from server.runs import service as runs
from server.runs.models import ACTIVE_STATES
from server.runs.schemas import ControllerSpec

UNSUCCESSFUL = ("failed", "aborted", "interrupted")


def create_campaign(session: Session, body: CampaignCreate, actor: Principal) -> Campaign:
    rig = rigs.get_rig(session, body.rig_id)
    runs.may_start_runs_on(actor, rig)
    now = utcnow()
    campaign = Campaign(
        name=body.name.strip(),
        rig_id=rig.id,
        priority=body.priority,
        start_at=body.start_at,
        state="active",
        created_at=now,
    )
    repository.add(session, campaign)
    for position, spec in enumerate(body.blocks):
        reference = runs.load_reference(session, spec.reference_id)
        try:
            runs.checked_limits(rig, reference, spec.limits)
        except InvalidInput as exc:  # name the block in the refusal (core or server refusal)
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
    campaign = repository.get(session, campaign_id, for_update=for_update)
    if campaign is None:
        raise NotFound(f"campaign {campaign_id} not found")
    return campaign


def to_read(session: Session, campaign: Campaign, now: datetime | None = None) -> CampaignRead:
    now = now or utcnow()
    run_rows = runs.runs_of_campaign(session, campaign.id)
    blocks = repository.blocks_of(session, campaign.id)
    current = next((r for r in run_rows if r.state in ("queued", *ACTIVE_STATES)), None)
    block_reads: list[BlockRead] = []
    eta_s = 0.0
    for block in blocks:
        mine = [r for r in run_rows if r.block_id == block.id]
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
    rows, total = repository.page(session, state=state, rig_id=rig_id, offset=offset, limit=limit)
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


def resume_campaign(session: Session, campaign_id: int, actor: Principal) -> Campaign:
    campaign = get_campaign(session, campaign_id, for_update=True)
    runs.may_start_runs_on(actor, rigs.get_rig(session, campaign.rig_id))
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
    for run in runs.runs_of_campaign(session, campaign.id):
        if run.state == "queued":
            runs.abort_queued(run, now, "campaign cancelled")
            runs.after_terminal(session, run, now)
        elif run.state in ACTIVE_STATES:
            runs.request_abort(run, now)
    session.flush()
    return campaign


def block_positions(session: Session, campaign_id: int) -> dict[int, int]:
    """Block id -> position (0-based) of the campaign's blocks."""
    return {b.id: b.position for b in repository.blocks_of(session, campaign_id)}


# ---- the routes' use cases (each returns what the route answers) ------------------------------------


def create(session: Session, body: CampaignCreate, actor: Principal) -> CampaignRead:
    return to_read(session, create_campaign(session, body, actor))


def read(session: Session, campaign_id: int) -> CampaignRead:
    return to_read(session, get_campaign(session, campaign_id))


def pause(session: Session, campaign_id: int, reason: str | None) -> CampaignRead:
    return to_read(session, pause_campaign(session, campaign_id, reason))


def resume(session: Session, campaign_id: int, actor: Principal) -> CampaignRead:
    return to_read(session, resume_campaign(session, campaign_id, actor))


def cancel(session: Session, campaign_id: int) -> CampaignRead:
    return to_read(session, cancel_campaign(session, campaign_id))
