"""Reference shaping with the damage options: keep-damage mode, a damage floor, fatigue editing.

The one entry the services use (`shape_for_damage`):

- mode "scale" (the default) is `shape_reference` as ever: the whole reference is scaled by
  lambda where the options allow it and keeps lambda^k of the road's pseudo-damage (exact);
- mode "keep_damage" is `shape_keeping_damage`: only the content beyond the rig's velocity /
  acceleration capacity is attenuated (roadlab_core/fatigue/shaping.py);
- `edit_keep` (either mode) shortens the reference by fatigue editing: it is sampled at the
  loop rate, `edit_for_damage` drops the windows that do least damage while every actuator
  keeps >= edit_keep of its damage, and the edited samples are shaped again (20 ms fade: the
  samples are faded already) in the same mode: scaled as a whole, or, in keep_damage, with only
  what a splice's cross-fade made too fast attenuated; every limit check applies.

Damage kept is per actuator and slope, of the road as the rig should play it (the requested
scale, the window and fades, unedited): lambda^k for plain scaling, counted otherwise (final
reference against the road, one class grid). `min_damage_kept` refuses (InvalidInput with the
numbers) when the worse actuator keeps less at k = 5, in either mode.

A reference made from samples (keep-damage or edited) carries them (`t_s`, `x_m` about
mid-stroke): it is rebuilt from them, not from its sources.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from roadlab_core.errors import InvalidInput
from roadlab_core.fatigue.damage import DEFAULT_SLOPES, check_slopes, k_key
from roadlab_core.fatigue.editing import DEFAULT_FADE_S, DEFAULT_WINDOW_S, edit_for_damage
from roadlab_core.fatigue.reference_damage import (
    RESHAPE_FADE_S,
    requested_scale,
    scaled_damage_kept,
    shape_keeping_damage,
)
from roadlab_core.fatigue.shaping import FLOOR_SLOPE, damage_kept
from roadlab_core.loop_rate import LOOP_RATE_HZ
from roadlab_core.signal.envelope import RigEnvelope
from roadlab_core.signal.reference import (
    ACTUATORS,
    ActuatorSource,
    ShapedReference,
    ShapingOptions,
    channel_pair,
    shape_reference,
)
from roadlab_core.signal.sampled_displacement import SampledDisplacement

MAX_SCALE_RATIO = 1e6  # requested / achievable scale beyond which damage kept is meaningless [1]
Mode = Literal["scale", "keep_damage"]
MODES: tuple[str, ...] = ("scale", "keep_damage")


@dataclass(frozen=True)
class DamageOptions:
    """mode : "scale" or "keep_damage"; min_damage_kept : floor at k = 5 in (0, 1], None = none;
    edit_keep : fatigue editing keeps at least this of every actuator's damage, None = no editing;
    edit_window_s, edit_fade_s : editing window and splice cross-fade [s]."""

    mode: Mode = "scale"
    min_damage_kept: float | None = None
    edit_keep: float | None = None
    edit_window_s: float = DEFAULT_WINDOW_S
    edit_fade_s: float = DEFAULT_FADE_S

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InvalidInput(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.min_damage_kept is not None and not (0.0 < self.min_damage_kept <= 1.0):
            raise InvalidInput(f"min_damage_kept must be a fraction in (0, 1], got {self.min_damage_kept!r}")
        if self.edit_keep is not None and not (0.5 <= self.edit_keep <= 1.0):
            raise InvalidInput(f"edit_keep must be a fraction in [0.5, 1], got {self.edit_keep!r}")
        for name in ("edit_window_s", "edit_fade_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InvalidInput(f"{name} must be a positive number of seconds, got {v!r}")

    @property
    def counted(self) -> bool:
        """True when the damage kept has to be counted (not lambda^k) and the reference is made from samples."""
        return self.mode == "keep_damage" or self.edit_keep is not None


@dataclass(frozen=True)
class DamageShaped:
    """The reference, the samples it was shaped from (None: rebuilt from its sources) and the report."""

    reference: ShapedReference
    t_s: NDArray[np.float64] | None
    x_m: NDArray[np.float64] | None  # (N, 2) [m] about mid-stroke, front and rear
    report: dict[str, Any]


def _road(ref: ShapedReference, requested: float, rate_hz: float) -> NDArray[np.float64]:
    road = replace(ref, scale=requested, usage=None).sample(rate_hz)
    return np.asarray(road.x_m - ref.envelope.mid_stroke_m, dtype=np.float64)


def _played(ref: ShapedReference, rate_hz: float) -> NDArray[np.float64]:
    return np.asarray(ref.sample(rate_hz).x_m - ref.envelope.mid_stroke_m, dtype=np.float64)


def shape_for_damage(
    front: ActuatorSource,
    rear: ActuatorSource,
    envelope: RigEnvelope | None = None,
    options: ShapingOptions | None = None,
    damage: DamageOptions | None = None,
    *,
    slopes: Sequence[float] = DEFAULT_SLOPES,
    rate_hz: float = LOOP_RATE_HZ,
) -> DamageShaped:
    """Shape a reference with the damage options (module docstring); InvalidInput with the reason."""
    env = envelope or RigEnvelope()
    opt = options or ShapingOptions()
    dmg = damage or DamageOptions()
    ks = check_slopes(slopes)
    if FLOOR_SLOPE not in ks:
        ks = (*ks, FLOOR_SLOPE)
    road_q: NDArray[np.float64] | None = None
    t: NDArray[np.float64] | None = None
    x: NDArray[np.float64] | None = None
    if dmg.mode == "keep_damage":
        kept = shape_keeping_damage(front, rear, env, opt, rate_hz=rate_hz, slopes=ks)
        ref, t, x, road_q = kept.reference, kept.t_s, kept.x_m, kept.road_x_m
        report = kept.report()
        requested = kept.requested_scale
        report["counted"] = True
    else:
        ref = shape_reference(front, rear, env, opt)
        requested = requested_scale(opt, ref)
        report = {
            "mode": "scale",
            "requested_scale": requested,
            "final_scale": ref.scale,
            "damage_kept": {a: scaled_damage_kept(ref.scale, requested, ks) for a in ACTUATORS},
            "counted": False,
            "damage": "(scale / requested)^k: every cycle range is multiplied by scale / requested",
        }
    report["road_duration_s"] = ref.duration_s
    if not requested <= MAX_SCALE_RATIO * ref.scale:
        raise InvalidInput(
            f"the requested scale {requested:.3g} is {requested / ref.scale:.3g} times what the rig allows: the "
            "road's damage cannot be kept or counted at that scale; lower the scale or the target peak"
        )
    if dmg.min_damage_kept is not None:
        _check_floor(report, dmg.min_damage_kept)  # before editing, which only lowers it
    if dmg.edit_keep is not None:
        if road_q is None:
            road_q = _road(ref, requested, rate_hz)
        try:
            edit = edit_for_damage(
                _played(ref, rate_hz), rate_hz, names=ACTUATORS, keep=dmg.edit_keep,
                window_s=dmg.edit_window_s, fade_s=dmg.edit_fade_s, slopes=ks,
            )  # fmt: skip
        except InvalidInput as exc:  # name the API's fields: "fade" alone reads as the reference's fade_s
            raise InvalidInput(f"fatigue editing (edit_window_s, edit_fade_s): {exc}") from None
        t = np.arange(edit.x.shape[0]) / rate_hz
        pair = channel_pair(SampledDisplacement(t, edit.x[:, 0]), SampledDisplacement(t, edit.x[:, 1]))
        fade = min(opt.fade_s, RESHAPE_FADE_S)
        if dmg.mode == "keep_damage":  # a splice's cross-fade may be too fast: attenuate only that
            again = shape_keeping_damage(*pair, env, ShapingOptions(scale_to_fit=True, fade_s=fade),
                                         rate_hz=rate_hz, slopes=ks)  # fmt: skip
            ref, t, x = again.reference, again.t_s, again.x_m
        else:  # scaled as a whole like the reference it came from
            x = edit.x
            ref = shape_reference(*pair, env, ShapingOptions(
                scale_to_fit=True, scale_to_velocity=True, scale_to_acceleration=True, fade_s=fade))  # fmt: skip
        final_q = _played(ref, rate_hz)
        report["editing"] = {**edit.to_dict(), "reshape_scale": ref.scale, "reshape_mode": dmg.mode}
        report["damage_kept"] = {
            a: damage_kept(road_q[:, i], final_q[:, i], ks) for i, a in enumerate(ACTUATORS)
        }
        report["final_scale"] = ref.scale * float(report.get("final_scale", 1.0))
        report["counted"] = True
        if dmg.min_damage_kept is not None:
            _check_floor(report, dmg.min_damage_kept)
    report["worst_damage_kept"] = {
        k_key(k): min(report["damage_kept"][a][k_key(k)] for a in ACTUATORS) for k in ks
    }
    if not _finite(report):  # e.g. cycle ranges^k beyond float range: never store or answer NaN
        raise InvalidInput("the damage kept could not be counted in floating point (ranges^k overflow)")
    report["options"] = {
        "mode": dmg.mode,
        "min_damage_kept": dmg.min_damage_kept,
        "edit_keep": dmg.edit_keep,
        "edit_window_s": dmg.edit_window_s,
        "edit_fade_s": dmg.edit_fade_s,
    }
    return DamageShaped(ref, t, x, report)


def _finite(v: Any) -> bool:
    if isinstance(v, dict):
        return all(_finite(x) for x in v.values())
    if isinstance(v, list | tuple):
        return all(_finite(x) for x in v)
    return not isinstance(v, float) or math.isfinite(v)


def _check_floor(report: dict[str, Any], floor: float) -> None:
    key = k_key(FLOOR_SLOPE)
    worst = min(ACTUATORS, key=lambda a: report["damage_kept"][a][key])
    kept = report["damage_kept"][worst][key]
    if kept >= floor:
        return
    step = "after fatigue editing" if "editing" in report else f"with mode {report['mode']}"
    if report["mode"] == "keep_damage":
        other = report["global_scaling"]["damage_kept"][key]
        remedy = (
            f"; scaling the whole reference would keep {100 * other:.3g} %; lower the floor, use a rig with "
            "more velocity/acceleration capacity, or shorten the window to the part the rig can follow"
        )
    else:
        remedy = "; try mode keep_damage (attenuates only what the rig cannot follow), or lower the floor"
    if "editing" in report:
        remedy += ", or keep more in the fatigue editing (edit_keep)"
    raise InvalidInput(
        f"the reference keeps too little of the road's damage {step}: the {worst} actuator keeps "
        f"{100 * kept:.3g} % of its pseudo-damage at k = {FLOOR_SLOPE:g}, below the {100 * floor:.3g} % floor "
        f"(min_damage_kept){remedy}"
    )
