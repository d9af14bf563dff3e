"""REST endpoints for fatigue damage (thin): recordings, references, runs, campaign plans and targets."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, Query
from fastapi.concurrency import run_in_threadpool

from server.auth.deps import EngineerDep, ViewerDep
from server.db import SessionDep
from server.fatigue import service
from server.fatigue.schemas import CampaignTarget, DamageSettings, PlanRequest
from server.ids import DbId
from server.jobs.child import call_in_child

router = APIRouter(tags=["fatigue"], dependencies=[ViewerDep])


async def _damage(session: Any, subject: str, subject_id: int, settings: DamageSettings, store: bool) -> Any:
    """Counted in a child process on a read-only session (no request thread computes, no write lock
    is held meanwhile), then stored in the request's short transaction when `store`. A missing
    record (404) or a stored result is answered first, without a child."""
    hit = await run_in_threadpool(service.stored_result, session, subject, subject_id, settings)
    if hit is not None:
        return hit
    computed = await run_in_threadpool(
        call_in_child, service.compute_in_child, subject, subject_id, settings, what="the damage count"
    )
    return await run_in_threadpool(service.store_computed, session, subject, subject_id, computed, store)


def _settings(
    method: Literal["astm", "four-point"] = "astm",
    residue: Literal["half", "repeated", "full", "none"] = "half",
    k: Annotated[list[float] | None, Query(description="Basquin slopes (repeat), default 3, 5, 8")] = None,
    hysteresis: Annotated[float | None, Query(ge=0)] = None,
    class_count: Annotated[int | None, Query(ge=2, le=1024)] = None,
    matrix_bins: Annotated[int, Query(ge=2, le=64)] = 16,
) -> DamageSettings:
    return DamageSettings(
        method=method,
        residue=residue,
        k=k or [3.0, 5.0, 8.0],
        hysteresis=hysteresis,
        class_count=class_count,
        matrix_bins=matrix_bins,
    )


def _stored_classes_settings(
    method: Literal["astm", "four-point"] = "astm",
    residue: Literal["half", "repeated", "full", "none"] = "half",
    k: Annotated[list[float] | None, Query(description="Basquin slopes (repeat), default 3, 5, 8")] = None,
    matrix_bins: Annotated[int, Query(ge=2, le=64)] = 16,
) -> DamageSettings:
    """A reference's or run's query: no hysteresis or class settings (their defaults apply)."""
    return _settings(method, residue, k, None, None, matrix_bins)


RecordingSettingsDep = Annotated[DamageSettings, Depends(_settings)]
StoredClassesSettingsDep = Annotated[DamageSettings, Depends(_stored_classes_settings)]


@router.get("/recordings/{recording_id}/damage")
async def recording_damage(
    recording_id: DbId, session: SessionDep, settings: RecordingSettingsDep
) -> dict[str, Any]:
    """Rainflow count and pseudo-damage (sum n S^k over ranges, SI, C = 1) of every channel.

    The stored result (POST stores it) if there is one for these settings, else computed now (`stored`: false)."""
    return await _damage(session, "recording", recording_id, settings, False)


@router.post("/recordings/{recording_id}/damage", dependencies=[EngineerDep])
async def store_recording_damage(
    recording_id: DbId, session: SessionDep, settings: DamageSettings | None = None
) -> dict[str, Any]:
    """Compute (once) and store the damage of every channel with these settings (body; defaults if none)."""
    return await _damage(session, "recording", recording_id, settings or DamageSettings(), True)


@router.get("/references/{reference_id}/damage")
async def reference_damage(
    reference_id: DbId, session: SessionDep, settings: StoredClassesSettingsDep
) -> dict[str, Any]:
    """Damage of what the rig is asked to do, per actuator, and the damage kept of the road (stored)."""
    return await _damage(session, "reference", reference_id, settings, False)


@router.post("/references/{reference_id}/damage", dependencies=[EngineerDep])
async def store_reference_damage(
    reference_id: DbId, session: SessionDep, settings: DamageSettings | None = None
) -> dict[str, Any]:
    """Compute (once) and store the reference's damage with these settings."""
    return await _damage(session, "reference", reference_id, settings or DamageSettings(), True)


@router.get("/runs/{run_id}/damage")
async def run_damage(run_id: DbId, session: SessionDep, settings: StoredClassesSettingsDep) -> dict[str, Any]:
    """Damage of what the rig did (measured piston motion) against the commanded reference (stored)."""
    return await _damage(session, "run", run_id, settings, False)


@router.post("/runs/{run_id}/damage", dependencies=[EngineerDep])
async def store_run_damage(
    run_id: DbId, session: SessionDep, settings: DamageSettings | None = None
) -> dict[str, Any]:
    """Compute (once) and store the run's damage with these settings."""
    return await _damage(session, "run", run_id, settings or DamageSettings(), True)


@router.post("/campaigns/plan", dependencies=[EngineerDep])
async def plan_campaign(body: PlanRequest, session: SessionDep) -> dict[str, Any]:
    """Plan a reference to "D km of this road": repetitions, governing actuator, rig time, lambda^-k table."""
    return await run_in_threadpool(service.plan, session, body)


@router.put("/campaigns/{campaign_id}/damage-target", dependencies=[EngineerDep])
async def set_damage_target(campaign_id: DbId, body: CampaignTarget, session: SessionDep) -> dict[str, Any]:
    """Set the campaign's target (D km of each block's road); its damage report is measured against it."""
    return await run_in_threadpool(service.set_campaign_target, session, campaign_id, body)


@router.get("/campaigns/{campaign_id}/damage")
async def campaign_damage(campaign_id: DbId, session: SessionDep) -> dict[str, Any]:
    """Damage accumulated per actuator and block from completed runs against the target; behind-plan flag."""
    return await run_in_threadpool(  # type: ignore[no-any-return]
        call_in_child, service.campaign_in_child, campaign_id, what="the campaign's damage"
    )
