"""Supervisor settings of one run: the runtime limits vector and the pre-flight envelope, from the claim.

The rig record gives geometry and limits (`server/rigs/schemas.py`: stroke_margin_m,
max_velocity_m_s, max_acceleration_m_s2, following_error_m, pressure_max_pa); the run's
effective limits override them. Optional supervisor tunables may ride along in the same
dict (u_sat_v, saturation_max_s, fade_s, stuck_s, sensor_range_m, pressure_sensor_max_pa,
stuck_velocity_m_s, link_timeout_s, oscillation_floor_v, oscillation_ratio,
oscillation_hold_s, oscillation_kff_v_s_m, oscillation_tau_s); anything missing takes `make_limits`' default.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from rig_worker.safety.preflight import Envelope
from rig_worker.safety.runtime import make_limits
from roadlab_core.loop_rate import LOOP_RATE_HZ

_TUNABLES = (
    "u_sat_v",
    "saturation_max_s",
    "fade_s",
    "stuck_s",
    "sensor_range_m",
    "pressure_sensor_max_pa",
    "stuck_velocity_m_s",
    "link_timeout_s",
    "oscillation_floor_v",
    "oscillation_ratio",
    "oscillation_hold_s",
    "oscillation_kff_v_s_m",
    "oscillation_tau_s",
)


def effective_limits(rig: dict[str, Any], run_limits: dict[str, Any] | None) -> dict[str, Any]:
    """The rig's limits updated with the run's (None values ignored)."""
    merged = dict(rig.get("limits") or {})
    merged.update({k: v for k, v in (run_limits or {}).items() if v is not None})
    return merged


def supervisor_limits(rig: dict[str, Any], run_limits: dict[str, Any] | None) -> NDArray[np.float64]:
    """(L_SIZE,) limits vector for `check_and_limit`; ValueError with the reason on nonsense."""
    geometry = rig.get("geometry") or {}
    lim = effective_limits(rig, run_limits)
    extra = {k: float(lim[k]) for k in _TUNABLES if k in lim and lim[k] is not None}
    return make_limits(
        stroke_m=float(geometry.get("stroke_m", 0.125)),
        margin_m=float(lim.get("stroke_margin_m", 0.005)),
        following_error_m=float(lim.get("following_error_m", 0.03)),
        pressure_max_pa=float(lim.get("pressure_max_pa", 23.1e6)),
        **extra,
    )


def preflight_envelope(
    rig: dict[str, Any], run_limits: dict[str, Any] | None, loop_rate_hz: float = LOOP_RATE_HZ
) -> Envelope:
    return Envelope.from_rig(rig, effective_limits(rig, run_limits), loop_rate_hz=loop_rate_hz)
