"""Rig references for simulation studies: ISO 8608 roads and harmonic fits, shaped by the server's reference code.

Both build a front source and a rear source delayed by wheelbase / speed (or a given delay),
and hand them to `roadlab_core.signal.reference.shape_reference` (mid-stroke placement, C^3 fades,
stroke / velocity / acceleration limits) with a target peak excursion, scaled down further
to the rig's velocity and acceleration limits where needed. Used by the controller tuning and
`benchmarks/control.py`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from roadlab_core.loop_rate import LOOP_RATE_HZ
from roadlab_core.signal.envelope import RigEnvelope
from roadlab_core.signal.reference import (
    ReferenceSamples,
    ShapingOptions,
    channel_pair,
    delayed_pair,
    shape_reference,
)
from roadlab_core.signal.road_profile import iso8608_profile
from roadlab_core.signal.sampled_displacement import SampledDisplacement


def _options(target_peak_m: float, fade_s: float) -> ShapingOptions:
    return ShapingOptions(
        target_peak_m=target_peak_m,
        scale_to_fit=True,
        scale_to_velocity=True,
        scale_to_acceleration=True,
        fade_s=fade_s,
    )


def road_reference(
    road_class: str,
    speed_m_s: float,
    duration_s: float,
    seed: int,
    *,
    target_peak_m: float = 0.02,
    band_hz: tuple[float, float] = (0.5, 25.0),
    fade_s: float = 1.0,
    envelope: RigEnvelope | None = None,
) -> tuple[ReferenceSamples, Any]:
    """Reference of a vehicle at speed_m_s over an ISO 8608 road (front wheel; rear delayed wheelbase / v).

    The profile keeps spatial frequencies band_hz / speed (the rig's temporal band). Returns the
    samples at the loop rate and the ShapedReference's usage (scale, what limited it).
    """
    env = envelope or RigEnvelope()
    delay = env.wheelbase_m / speed_m_s
    length = speed_m_s * (duration_s + delay + 1.0)
    dx = speed_m_s / LOOP_RATE_HZ
    _, z = iso8608_profile(
        road_class,
        length,
        dx,
        seed,
        n_min_cycles_per_m=band_hz[0] / speed_m_s,
        n_max_cycles_per_m=band_hz[1] / speed_m_s,
    )
    t = np.arange(z.size) / LOOP_RATE_HZ
    front = SampledDisplacement(t, z, band_hz[1])
    src_f, src_r = delayed_pair(
        front, delay, domain_s=(0.0, duration_s + delay)
    )  # window: [delay, delay + T]
    shaped = shape_reference(src_f, src_r, env, _options(target_peak_m, fade_s))
    return shaped.sample(LOOP_RATE_HZ), shaped.usage


def harmonic_reference(
    series: Any,
    duration_s: float,
    rear_delay_s: float,
    *,
    target_peak_m: float = 0.02,
    fade_s: float = 1.0,
    envelope: RigEnvelope | None = None,
) -> tuple[ReferenceSamples, Any]:
    """Reference from a HarmonicSeries of the acceleration (front), rear = the same delayed rear_delay_s.

    The series is trusted on its fit window [t0, t0 + duration_s]; with the delay the reference
    lasts duration_s - rear_delay_s.
    """
    env = envelope or RigEnvelope()
    t0 = float(series.t0_s)
    f, r = delayed_pair(series, rear_delay_s, domain_s=(t0, t0 + duration_s))  # the fit window
    shaped = shape_reference(f, r, env, _options(target_peak_m, fade_s))
    return shaped.sample(LOOP_RATE_HZ), shaped.usage


__all__ = ["road_reference", "harmonic_reference", "channel_pair"]
