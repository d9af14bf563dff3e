"""Demo pipeline for `roadlab demo`: fits, rig-safe references, a sim rig and a small campaign.

Built from the demo recordings (server/demo_data.py) through the same services the API
uses, so a newcomer opening the UI finds every stage filled in and the demo worker turns
the campaign into completed runs with reports within seconds.
"""

from __future__ import annotations

import logging

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.auth.principal import system_principal
from server.campaigns.schemas import CampaignCreate
from server.campaigns.service import create_campaign
from server.db import new_session
from server.fits.models import Fit
from server.fits.schemas import FitCreate
from server.fits.service import create_fit
from server.recordings.models import Recording
from server.references.schemas import ReferenceCreate
from server.references.service import create_from_fits
from server.rigs.models import Rig
from server.rigs.schemas import RigCreate
from server.rigs.service import create_rig
from server.runs.schemas import RunCreate
from server.runs.service import create_run

log = logging.getLogger(__name__)

DEMO_RIG = "sim-1"  # the rig `roadlab demo`'s fast worker serves (the campaign)
LIVE_RIG = "sim-live"  # served by the real-time demo worker with the live view (one paced run)
FIT_WINDOW_S = (
    2.0,
    22.0,
)  # 20 s of each ride: segmented, K = 72 per segment (one K = 72 fit cannot hold 20 s)
TARGET_PEAK_M = 0.020  # 20 mm peak, scaled down further to the valve's velocity limit if needed

DEMO_ACTOR = system_principal("roadlab demo")  # who the audit trail names for the seed data


def _reference_for(session: Session, recording: Recording) -> int:
    names = [c.name for c in recording.channels]
    front = next((n for n in names if "front" in n), names[0])
    rear = next((n for n in names if "rear" in n), None)
    fits = []
    for channel in (front, rear) if rear else (front,):
        body = FitCreate.model_validate(
            {
                "channel": channel,
                "start_s": FIT_WINDOW_S[0],
                "end_s": FIT_WINDOW_S[1],
                "k": 72,
                "segmented": True,
            }
        )
        fits.append(create_fit(session, recording.id, body))
    ref = create_from_fits(
        session,
        ReferenceCreate.model_validate(
            {
                "name": f"{recording.name}: front/rear, {TARGET_PEAK_M * 1e3:.0f} mm peak",
                "front_fit_id": fits[0].id,
                "rear_fit_id": fits[1].id if len(fits) > 1 else None,
                "target_peak_m": TARGET_PEAK_M,
                "scale_to_velocity": True,
                "scale_to_acceleration": True,
                "scale_to_fit": True,
            }
        ),
    )
    return ref.id


def _demo_rig(session: Session, name: str = DEMO_RIG, description: str = "demo simulated rig") -> Rig:
    rig = session.scalars(select(Rig).where(Rig.name == name)).first()
    if rig is None:
        body = RigCreate.model_validate({"name": name, "kind": "sim", "description": description})
        rig = create_rig(session, body)
    return rig


def seed_demo_pipeline() -> bool:
    """Create fits, references, the demo rig and a two-block campaign once. Returns True if it did."""
    with new_session() as session:
        if session.scalar(select(func.count()).select_from(Fit)):
            return False
        recordings = session.scalars(select(Recording).order_by(Recording.id)).all()
        if not recordings:
            return False
        references = [_reference_for(session, r) for r in recordings[:2]]
        rig = _demo_rig(session)
        create_campaign(
            session,
            actor=DEMO_ACTOR,
            body=CampaignCreate.model_validate(
                {
                    "name": "Demo durability campaign",
                    "rig_id": rig.id,
                    "blocks": [
                        {
                            "reference_id": references[0],
                            "repetitions": 3,
                            "controller": {"kind": "pid"},
                        },
                        {
                            "reference_id": references[-1],
                            "repetitions": 2,
                            "controller": {"kind": "adaptive"},
                        },
                    ],
                }
            ),
        )
        live = _demo_rig(session, LIVE_RIG, "demo simulated rig paced to real time, with the live view")
        create_run(
            session,
            RunCreate.model_validate(
                {"reference_id": references[0], "rig_id": live.id, "controller": {"kind": "pid"}}
            ),
            DEMO_ACTOR,
        )
        session.commit()
    log.info("demo pipeline: %d references and a campaign on %s", len(references), DEMO_RIG)
    return True
