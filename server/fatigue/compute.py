"""The damage results of a recording, a reference and a run, from their signals alone (no database).

Used where the record is built (the upload's child process, the job's process, the run result's
child process) to store the damage with the record at the default settings (`DEFAULT_SETTINGS`,
k = 3, 5, 8), and by server/fatigue/service.py for any other settings. The result holds no id:
the reader adds it.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from roadlab_core.fatigue import channel_damage, range_mean_matrix
from roadlab_core.fatigue.reference_damage import scaled_damage_kept
from roadlab_core.json_safe import json_safe
from roadlab_core.loop_rate import LOOP_RATE_HZ
from roadlab_core.signal.reference import ACTUATORS, ShapedReference
from roadlab_core.wire.run_recording import RunRecording
from server.errors import BadInput
from server.fatigue.schemas import DamageSettings

DAMAGE_RATE_HZ = LOOP_RATE_HZ  # references are counted as the rig plays them [Hz]
DEFAULT_SETTINGS = DamageSettings()  # what is stored with every record


def is_default(settings: DamageSettings) -> bool:
    return settings.key() == DEFAULT_SETTINGS.key()


def channel_result(x: np.ndarray, settings: DamageSettings, rate_hz: float | None) -> dict[str, Any]:
    """One channel: cycles, pseudo-damage per k, equivalent range, largest range, range-mean matrix."""
    d = channel_damage(x, settings.count_settings(), settings.k, sample_rate_hz=rate_hz)
    out = d.to_dict()
    out["range_mean_matrix"] = range_mean_matrix(
        d.count, settings.matrix_bins, settings.matrix_bins
    ).to_dict()
    return out


def recording_result(
    channels: Iterable[tuple[str, str, np.ndarray, float | None]], settings: DamageSettings = DEFAULT_SETTINGS
) -> dict[str, Any]:
    """channels : (name, SI unit, (N,) samples as stored, sample rate [Hz] or None), in file order."""
    out = []
    for name, unit, x, rate in channels:
        if x.size < 2 or not np.all(np.isfinite(x)):
            out.append({"name": name, "unit": unit, "skipped": "fewer than 2 samples or non-finite values"})
            continue
        out.append({"name": name, "unit": unit, **channel_result(x, settings, rate)})
    return json_safe({"settings": settings.model_dump(), "channels": out})


def as_stored_float32(x: np.ndarray) -> np.ndarray:
    """The samples as a recording stores them (float32 SI, read back as float64): what a later count sees."""
    return np.asarray(x, dtype=np.float32).astype(np.float64)


def requested_scale(options: dict[str, Any], parameters: dict[str, Any], usage: dict[str, Any]) -> float:
    """The scale the reference was asked for (before the rig's limits scaled it down)."""
    if options.get("target_peak_m"):
        exc = max(usage.get("excursion_m", [0.0]))
        scale = float(parameters.get("scale", 1.0))
        return float(options["target_peak_m"]) / (exc / scale) if exc > 0 else scale
    return float(options.get("scale", 1.0))


def damage_kept_of_road(options: dict[str, Any], parameters: dict[str, Any], usage: dict[str, Any],
                        actuator: str, k: float) -> float:  # fmt: skip
    """The fraction of its road's pseudo-damage (requested scale, unedited) a stored reference keeps at
    slope k: (scale / requested)^k for a reference scaled as a whole (exact), the counted fraction for
    a keep-damage or edited one (known at the slopes it was shaped with; BadInput at another k)."""
    shaping = options.get("damage_shaping") or {}
    if shaping.get("counted"):
        per = (shaping.get("damage_kept") or {}).get(actuator, {})
        key = f"{k:g}"
        if key not in per:
            raise BadInput(
                f"this reference was shaped to keep damage (or edited): its damage kept of the road is known "
                f"at k = {', '.join(sorted(per, key=float))} only, not at k = {key}"
            )
        return float(per[key])
    return (float(parameters.get("scale", 1.0)) / requested_scale(options, parameters, usage)) ** k


def road_duration_s(options: dict[str, Any], duration_s: float) -> float:
    """The road a reference stands for [s]: longer than the reference when it was edited."""
    return float((options.get("damage_shaping") or {}).get("road_duration_s") or duration_s)


def reference_result(
    shaped: ShapedReference,
    *,
    kind: str,
    options: dict[str, Any],
    parameters: dict[str, Any],
    usage: dict[str, Any],
    settings: DamageSettings = DEFAULT_SETTINGS,
) -> dict[str, Any]:
    """What the rig is asked to do (per actuator, displacement about mid-stroke and acceleration, at
    the loop rate) and the damage it keeps of the road at the requested scale."""
    samples = shaped.sample(DAMAGE_RATE_HZ)
    mid = shaped.envelope.mid_stroke_m
    per = {
        name: {
            "displacement_m": channel_result(samples.x_m[:, i] - mid, settings, DAMAGE_RATE_HZ),
            "acceleration_m_s2": channel_result(samples.a_m_s2[:, i], settings, DAMAGE_RATE_HZ),
        }
        for i, name in enumerate(ACTUATORS)
    }
    requested = requested_scale(options, parameters, usage)
    kept: dict[str, Any] = {
        "scale": shaped.scale,
        "requested_scale": requested,
        "damage_kept": scaled_damage_kept(shaped.scale, requested, settings.k),
        "meaning": "pseudo-damage of this reference over the road's at the requested scale (ranges x scale, "
        "so (scale / requested)^k), per k",
    }
    shaping = options.get("damage_shaping") or {}
    if shaping.get("counted"):  # keep_damage or edited: counted against the road when it was shaped
        kept = {
            "mode": shaping.get("mode"),
            "scale": shaping.get("final_scale"),
            "requested_scale": shaping.get("requested_scale"),
            "damage_kept": shaping.get("worst_damage_kept"),
            "damage_kept_per_actuator": shaping.get("damage_kept"),
            "edited": "editing" in shaping,
            "road_duration_s": shaping.get("road_duration_s"),
            "meaning": "pseudo-damage of this reference over the road's (requested scale, unedited), counted "
            "when it was shaped, per k; damage_kept is the worse actuator's",
        }
    return json_safe(
        {
            "rate_hz": DAMAGE_RATE_HZ,
            "settings": settings.model_dump(),
            "actuators": per,
            "kept_of_source": kept,
        }
    )


RUN_NOTE = (
    "measured_x_m: the piston position the rig measured (mean removed); response: the recording's "
    "response channels (the simulated bike's axle and body motion, a real rig's accelerometers), "
    "ranges in their own SI unit"
)


def run_result(rec: RunRecording, settings: DamageSettings = DEFAULT_SETTINGS) -> dict[str, Any]:
    """What the rig did: per actuator the measured piston position and the commanded reference
    (means removed) and their ratio per k; every response channel of the recording."""
    if rec.t_s.size < 2:
        return json_safe(
            {
                "settings": settings.model_dump(),
                "actuators": {},
                "response": {},
                "note": "the run recorded fewer than 2 ticks: nothing to count",
            }  # fmt: skip
        )
    rate = 1.0 / float(np.median(np.diff(rec.t_s)))
    n = _finite_prefix(rec)
    actuators: dict[str, Any] = {}
    for i, name in enumerate(ACTUATORS):
        x, ref = rec.x_m[:n, i], rec.ref_x_m[:n, i]
        if n < 2:
            continue
        measured = channel_result(x - float(np.mean(x)), settings, rate)
        commanded = channel_result(ref - float(np.mean(ref)), settings, rate)
        ratio = {
            k: (measured["pseudo_damage"][k] / v if v > 0 else None)
            for k, v in commanded["pseudo_damage"].items()
        }
        actuators[name] = {
            "measured_x_m": measured,
            "commanded_x_m": commanded,
            "measured_over_commanded": ratio,
        }
    response: dict[str, Any] = {}
    for c, (name, unit) in enumerate(zip(rec.response_names, rec.response_units, strict=True)):
        x = rec.response[:n, c]
        if x.size >= 2 and np.all(np.isfinite(x)):
            response[name] = {"unit": unit, **channel_result(x - float(np.mean(x)), settings, rate)}
    return json_safe(
        {
            "settings": settings.model_dump(),
            "rate_hz": rate,
            "n_ticks_counted": n,
            "actuators": actuators,
            "response": response,
            "note": RUN_NOTE,
        }  # fmt: skip
    )


def _finite_prefix(rec: RunRecording) -> int:
    """Leading ticks where t, reference and position are finite (a failed run may end with NaN)."""
    ok = np.isfinite(rec.t_s) & np.isfinite(rec.x_m).all(axis=1) & np.isfinite(rec.ref_x_m).all(axis=1)
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else rec.n
