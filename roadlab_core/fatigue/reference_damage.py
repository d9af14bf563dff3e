"""The damage a rig reference keeps of its road, and references shaped to keep it.

Today's shaping (`roadlab_core.signal.reference.shape_reference`) scales the whole reference
by lambda to meet the rig's limits: every cycle range is multiplied by lambda, so the
reference keeps exactly lambda^k of the road's pseudo-damage at slope k (`scaled_damage_kept`).

`shape_keeping_damage` instead hands the road, sampled at the requested scale, to
`fit_to_capacity` (attenuate only what exceeds the velocity/acceleration capacity), then shapes
the result again with `shape_reference` from those samples (the road samples carry the
requested fades already; the second shaping adds only a 20 ms fade), so every check of the reference
shaping (stroke, velocity, acceleration, fades) still applies; if that last step still has to
scale, the scale is reported and counted in the damage kept. The damage kept is measured by
counting both the final reference and the road as the rig should play it (scale requested,
same window and fades), per actuator.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue.damage import DEFAULT_SLOPES, channel_damage, check_slopes, k_key
from roadlab_core.fatigue.rainflow import CountSettings
from roadlab_core.fatigue.shaping import CapacityFit, check_floor, damage_kept, fit_to_capacity
from roadlab_core.loop_rate import LOOP_RATE_HZ
from roadlab_core.signal.envelope import RigEnvelope
from roadlab_core.signal.reference import (
    ACTUATORS,
    ActuatorSource,
    ShapedReference,
    ShapingOptions,
    channel_pair,
    fade_envelope,
    shape_reference,
)
from roadlab_core.signal.sampled_displacement import SampledDisplacement
from roadlab_core.wire.reference_samples import ReferenceSamples

# The road samples are already faded in and out (they come from the reference at the requested
# scale); shaping them again only needs a short fade that holds the ends exactly at rest.
RESHAPE_FADE_S = 0.02  # [s]


def scaled_damage_kept(
    scale: float, requested_scale: float = 1.0, slopes: Sequence[float] = DEFAULT_SLOPES
) -> dict[str, float]:
    """k -> (scale / requested)^k: what a reference scaled as a whole keeps (exact, ranges scale linearly)."""
    if not (scale > 0 and requested_scale > 0):
        raise InvalidInput(f"scales must be > 0, got {scale!r} and {requested_scale!r}")
    ratio = scale / requested_scale
    return {k_key(k): ratio**k for k in check_slopes(slopes)}


def requested_scale(options: ShapingOptions, reference: ShapedReference) -> float:
    """The scale the user asked for: `options.scale`, or the one that meets `target_peak_m`."""
    if options.target_peak_m is None:
        return float(options.scale)
    usage = reference.usage
    if usage is None or max(usage.excursion_m) <= 0:
        raise InvalidInput("the reference is flat: it has no scale for a target peak")
    return float(options.target_peak_m / (max(usage.excursion_m) / reference.scale))


def reference_damage(
    samples: ReferenceSamples,
    mid_stroke_m: float,
    slopes: Sequence[float] = DEFAULT_SLOPES,
    settings: CountSettings | None = None,
) -> dict[str, dict[str, Any]]:
    """What the rig is asked to do: per actuator, the damage of its displacement [m] and acceleration [m/s^2]."""
    rate = 1.0 / float(samples.t_s[1] - samples.t_s[0]) if samples.t_s.size > 1 else LOOP_RATE_HZ
    out: dict[str, dict[str, Any]] = {}
    for i, name in enumerate(ACTUATORS):
        x = np.asarray(samples.x_m[:, i], dtype=np.float64) - mid_stroke_m
        a = np.asarray(samples.a_m_s2[:, i], dtype=np.float64)
        out[name] = {
            "displacement_m": channel_damage(x, settings, slopes, sample_rate_hz=rate).to_dict(),
            "acceleration_m_s2": channel_damage(a, settings, slopes, sample_rate_hz=rate).to_dict(),
        }
    return out


@dataclass(frozen=True)
class KeptReference:
    """A reference shaped to keep damage, its samples (for storage) and the report."""

    reference: ShapedReference
    t_s: NDArray[np.float64]  # (N,) [s], the samples the reference was shaped from
    x_m: NDArray[np.float64]  # (N, 2) [m], deviation from mid-stroke, front and rear
    capacity: CapacityFit
    damage_kept: dict[str, dict[str, float]]  # actuator -> k -> kept (final reference vs road)
    global_scale: float  # what scaling the whole reference would have used [1]
    requested_scale: float
    max_deviation_m: dict[str, float]
    road_x_m: NDArray[np.float64] | None = None  # (N, 2) [m] the road as the rig should play it, about mid

    def report(self) -> dict[str, Any]:
        slopes = self.capacity.slopes
        return {
            "mode": "keep_damage",
            "requested_scale": self.requested_scale,
            "final_scale": self.reference.scale,
            "damage_kept": self.damage_kept,
            "max_deviation_m": self.max_deviation_m,
            "global_scaling": {
                "scale": self.global_scale,
                "damage_kept": scaled_damage_kept(self.global_scale, self.requested_scale, slopes),
            },
            "capacity_fit": self.capacity.to_dict(),
            "damage": "pseudo-damage of the displacement, sum n S^k over cycle ranges; reference / road",
        }


def shape_keeping_damage(
    front: ActuatorSource,
    rear: ActuatorSource,
    envelope: RigEnvelope | None = None,
    options: ShapingOptions | None = None,
    *,
    min_damage_kept: float | None = None,
    rate_hz: float = LOOP_RATE_HZ,
    slopes: Sequence[float] = DEFAULT_SLOPES,
) -> KeptReference:
    """Shape a reference that attenuates only what the rig cannot do (see the module docstring).

    Raises InvalidInput when the road cannot be shaped at all, or when an actuator keeps less
    than `min_damage_kept` of its pseudo-damage at k = 5 (the message has the numbers).
    """
    env = envelope or RigEnvelope()
    opt = options or ShapingOptions()
    ks = check_slopes(slopes)
    scaled = shape_reference(
        front, rear, env, replace(opt, scale_to_fit=True, scale_to_velocity=True, scale_to_acceleration=True)
    )
    wanted_scale = requested_scale(opt, scaled)
    road = replace(scaled, scale=wanted_scale, usage=None).sample(rate_hz)
    q_road = road.x_m - env.mid_stroke_m
    capacity = fit_to_capacity(
        q_road, rate_hz, env.max_velocity_m_s, env.max_acceleration_m_s2, names=list(ACTUATORS), slopes=ks
    )
    t = road.t_s
    # the band split's low pass does not end exactly at rest: fade a changed channel as the road was
    # (an unchanged one is the faded road already)
    g = fade_envelope(t, scaled.duration_s, scaled.fade_s)[0]
    x_fit = capacity.x_m.copy()
    for i, ch in enumerate(capacity.channels):
        if ch.split_hz is not None or ch.fallback_scale < 1.0:
            x_fit[:, i] *= g
    capacity = replace(capacity, x_m=x_fit)
    final = shape_reference(
        *channel_pair(SampledDisplacement(t, capacity.x_m[:, 0]), SampledDisplacement(t, capacity.x_m[:, 1])),
        env,
        ShapingOptions(
            scale_to_fit=opt.scale_to_fit,
            scale_to_velocity=True,
            scale_to_acceleration=True,
            fade_s=min(opt.fade_s, RESHAPE_FADE_S),
        ),
    )
    played = final.sample(rate_hz)
    n = min(played.t_s.size, t.size)
    q_final = played.x_m[:n] - env.mid_stroke_m
    kept = {name: damage_kept(q_road[:n, i], q_final[:, i], ks) for i, name in enumerate(ACTUATORS)}
    deviation = {name: float(np.abs(q_final[:, i] - q_road[:n, i]).max()) for i, name in enumerate(ACTUATORS)}
    result = KeptReference(
        reference=final,
        t_s=t,
        x_m=capacity.x_m,
        capacity=capacity,
        damage_kept=kept,
        global_scale=float(scaled.scale),
        requested_scale=wanted_scale,
        max_deviation_m=deviation,
        road_x_m=q_road,
    )
    if min_damage_kept is not None:
        _check_kept(result, min_damage_kept)
    return result


def _check_kept(result: KeptReference, floor: float) -> None:
    if not (0.0 < floor <= 1.0):
        raise InvalidInput(f"the damage floor must be a fraction in (0, 1], got {floor!r}")
    channels = tuple(
        replace(c, damage_kept=result.damage_kept[c.name])
        for c in result.capacity.channels
        if c.name in ACTUATORS
    )
    check_floor(
        replace(result.capacity, channels=channels, global_scale_equivalent=result.global_scale), floor
    )
