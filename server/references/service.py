"""Reference logic: shape from fits or uploaded samples, store, rebuild deterministically, sample, delete."""

from __future__ import annotations

import io
import math
import threading
from collections import OrderedDict
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from sqlalchemy.orm import Session

from roadlab_core.fatigue.damage_options import DamageOptions, DamageShaped, shape_for_damage
from roadlab_core.loop_rate import LOOP_RATE_HZ
from roadlab_core.signal.envelope import RigEnvelope
from roadlab_core.signal.reference import (
    MIN_SAMPLE_RATE_HZ,
    ActuatorSource,
    ShapedReference,
    ShapingOptions,
    shape_reference,
)
from roadlab_core.signal.sampled_displacement import (
    DEFAULT_BANDWIDTH_HZ,
    DisplacementTable,
    SampledDisplacement,
    read_displacement_csv,
)
from roadlab_core.signal.segmented import model_from_dict
from roadlab_core.wire.reference_samples import ReferenceSamples
from server.db import new_session
from server.errors import BadInput, Conflict, NotFound, check_decoded
from server.fatigue.compute import reference_result
from server.fits import service as fits
from server.kit.dependents import describe, foreign_key_dependents
from server.recordings import service as recordings
from server.references import repository
from server.references.models import RigReference
from server.rigs import service as rigs

if TYPE_CHECKING:
    from server.fits.models import Fit
from server.references.schemas import (
    EnvelopeOverrides,
    ReferenceCreate,
    ReferenceList,
    ReferenceRead,
    ShapingFields,
)

ACCELERATION_UNIT = "m/s^2"
MAX_UPLOAD_SAMPLES = 20_000_000  # rows of an uploaded displacement CSV
MAX_SAMPLES_JSON = 200_000  # samples per JSON response; use format=npz or start/end beyond that
MAX_SAMPLES_NPZ = 5_000_000  # samples per npz response (5e6 x 9 float64 = 360 MB); chunk beyond
_CACHE_SIZE = 8  # rebuilt references kept per process (sampled uploads take seconds to rebuild)

_cache: OrderedDict[tuple[str, int, str], ShapedReference] = OrderedDict()
_cache_lock = threading.Lock()


# ---- envelope and options ------------------------------------------------------------------------


def _envelope(session: Session, rig_id: int | None, overrides: EnvelopeOverrides) -> RigEnvelope:
    base = RigEnvelope()
    if rig_id is not None:
        rig = rigs.get_rig(session, rig_id)
        g, lim = rig.geometry or {}, rig.limits or {}
        base = base.with_overrides(
            stroke_m=g.get("stroke_m"),
            mid_stroke_m=g.get("mid_stroke_m"),
            wheelbase_m=g.get("wheelbase_m"),
            margin_m=lim.get("stroke_margin_m"),
            max_velocity_m_s=lim.get("max_velocity_m_s"),
            max_acceleration_m_s2=lim.get("max_acceleration_m_s2"),
        )
    return base.with_overrides(**overrides.model_dump(exclude_none=True))


def envelope_of_rig(session: Session, rig_id: int) -> RigEnvelope:
    """The reference envelope of a rig (its geometry and limits over the defaults); 404 for an unknown rig."""
    return _envelope(session, rig_id, EnvelopeOverrides.model_validate({}))


def _options(fields: ShapingFields) -> ShapingOptions:
    return ShapingOptions(
        scale=fields.scale,
        target_peak_m=fields.target_peak_m,
        scale_to_fit=fields.scale_to_fit,
        scale_to_velocity=fields.scale_to_velocity,
        scale_to_acceleration=fields.scale_to_acceleration,
        fade_s=fields.fade_s,
        start_s=fields.start_s,
        end_s=fields.end_s,
    )


def _damage_options(fields: ShapingFields) -> DamageOptions:
    return DamageOptions(
        mode=fields.mode,
        min_damage_kept=fields.min_damage_kept,
        edit_keep=fields.edit_keep,
        edit_window_s=fields.edit_window_s,
        edit_fade_s=fields.edit_fade_s,
    )


def _shaping_dict(fields: ShapingFields) -> dict[str, Any]:
    return {name: getattr(fields, name) for name in ShapingFields.model_fields}


def _shape(
    front: ActuatorSource, rear: ActuatorSource, env: RigEnvelope, fields: ShapingFields
) -> tuple[ShapedReference, dict[str, Any], bytes | None]:
    """(reference, options to store, samples npz or None). With a damage option (keep_damage, a floor,
    editing) the options hold its report under `damage_shaping`; a reference made from samples
    (keep_damage or edited) is stored with them and rebuilt from them."""
    damage = _damage_options(fields)
    options = _shaping_dict(fields)
    if not (damage.counted or damage.min_damage_kept is not None):
        return shape_reference(front, rear, env, _options(fields)), options, None
    result: DamageShaped = shape_for_damage(front, rear, env, _options(fields), damage)
    options["damage_shaping"] = result.report
    npz = None
    if result.t_s is not None and result.x_m is not None:
        npz = _table_npz(DisplacementTable(result.t_s, result.x_m))
    return result.reference, options, npz


# ---- sources ------------------------------------------------------------------------------------------


def _fit_source(fit: Fit) -> tuple[Any, tuple[float, float]]:
    """The fit's model as a displacement source, and the window where it represents data (s)."""
    if fit.unit != ACCELERATION_UNIT:
        raise BadInput(
            f"fit {fit.id} is of channel {fit.channel_name!r} in {fit.unit}; a displacement reference needs an "
            f"acceleration channel ({ACCELERATION_UNIT})"
        )
    return model_from_dict(fit.model), (float(fit.start_s), float(fit.end_s))


def _fit_actuators(session: Session, ref: RigReference) -> tuple[ActuatorSource, ActuatorSource]:
    if ref.front_fit_id is None:  # pragma: no cover - guarded at creation
        raise BadInput(f"reference {ref.id} has no front fit")
    front_model, front_domain = _fit_source(fits.get_fit(session, ref.front_fit_id))
    if ref.rear_fit_id is None:
        rear_model, rear_domain = front_model, front_domain
    else:
        rear_model, rear_domain = _fit_source(fits.get_fit(session, ref.rear_fit_id))
    return (
        ActuatorSource(front_model, 0.0, front_domain),
        ActuatorSource(rear_model, float(ref.rear_delay_s), rear_domain),
    )


def _upload_actuators(ref: RigReference) -> tuple[ActuatorSource, ActuatorSource]:
    if ref.samples_npz is None:  # only rows not made by this service
        raise BadInput(f"reference {ref.id} has no stored samples")
    with np.load(io.BytesIO(ref.samples_npz), allow_pickle=False) as z:
        t, x = np.asarray(z["t_s"], dtype=float), np.asarray(z["x_m"], dtype=float)
    bw = float(ref.bandwidth_hz or DEFAULT_BANDWIDTH_HZ)
    return ActuatorSource(SampledDisplacement(t, x[:, 0], bw)), ActuatorSource(
        SampledDisplacement(t, x[:, 1], bw)
    )


def _rear_delay(
    session: Session, body: ReferenceCreate, front: Fit, env: RigEnvelope
) -> tuple[float, float | None]:
    """(delay [s], speed used [m/s] or None)."""
    if body.delay_s is not None:
        return float(body.delay_s), body.speed_m_s
    if body.rear_fit_id is not None:
        return 0.0, body.speed_m_s
    speed = body.speed_m_s
    if speed is None:
        speed = recordings.get_recording(session, front.recording_id).speed_m_s
    if speed is None:
        raise BadInput(
            "the rear delay is unknown: give delay_s (the paper used 0.1 s), speed_m_s, or a rear_fit_id "
            f"(recording {front.recording_id} has no speed)"
        )
    return env.rear_delay_s(float(speed)), float(speed)


# ---- create ----------------------------------------------------------------------------------------------


def check_inputs(session: Session, body: ReferenceCreate) -> None:
    """The cheap refusals of `create_from_fits` (404 unknown fits or rig), before a job is queued."""
    _envelope(session, body.rig_id, body.envelope)
    fits.get_fit(session, body.front_fit_id)
    if body.rear_fit_id is not None:
        fits.get_fit(session, body.rear_fit_id)


def create_from_fits(session: Session, body: ReferenceCreate, *, count_damage: bool = False) -> RigReference:
    """Shape and store a reference from fits; BadInput (422) with the reason if it cannot be made safe.

    `count_damage` (the job's process does): its damage at the default settings is stored with it."""
    row, shaped = _shape_from_fits(session, body)
    if count_damage:
        row.damage = _damage(row, shaped)
    return repository.add(session, row)


def _damage(row: RigReference, shaped: ShapedReference) -> dict[str, Any]:
    return reference_result(
        shaped,
        kind=row.kind,
        options=row.options or {},
        parameters=row.parameters or {},
        usage=row.usage or {},
    )


PREVIEW_POINTS = 2000  # samples per actuator in a preview (the peaks come from `usage`, on a dense grid)


def preview_from_fits(session: Session, body: ReferenceCreate) -> dict[str, Any]:
    """What `create_from_fits` would store, and x/v/a sampled for a plot, storing nothing.
    The same refusals (BadInput, 422) as creating it."""
    row, shaped = _shape_from_fits(session, body)
    rate = min(float(LOOP_RATE_HZ), max(MIN_SAMPLE_RATE_HZ, PREVIEW_POINTS / max(shaped.duration_s, 1e-3)))
    s = shaped.sample(rate)
    return {
        "name": row.name,
        "front_fit_id": row.front_fit_id,
        "rear_fit_id": row.rear_fit_id,
        "rear_delay_s": row.rear_delay_s,
        "speed_m_s": row.speed_m_s,
        "duration_s": row.duration_s,
        "envelope": row.envelope,
        "options": row.options,
        "usage": row.usage,
        "rate_hz": rate,
        "t_s": s.t_s.tolist(),
        "x_m": s.x_m.tolist(),
        "v_m_s": s.v_m_s.tolist(),
        "a_m_s2": s.a_m_s2.tolist(),
    }


def _shape_from_fits(session: Session, body: ReferenceCreate) -> tuple[RigReference, ShapedReference]:
    env = _envelope(session, body.rig_id, body.envelope)
    front_fit = fits.get_fit(session, body.front_fit_id)
    rear_fit = fits.get_fit(session, body.rear_fit_id) if body.rear_fit_id is not None else None
    if rear_fit is not None and rear_fit.recording_id != front_fit.recording_id:
        raise BadInput(
            f"front fit {front_fit.id} and rear fit {rear_fit.id} come from different recordings "
            f"({front_fit.recording_id}, {rear_fit.recording_id}); two-channel references need one time base"
        )
    delay, speed = _rear_delay(session, body, front_fit, env)
    draft = RigReference(
        front_fit_id=front_fit.id, rear_fit_id=rear_fit.id if rear_fit else None, rear_delay_s=delay
    )
    front, rear = _fit_actuators(session, draft)
    shaped, options, npz = _shape(front, rear, env, body)
    name = body.name or _default_name(front_fit, rear_fit, delay)
    row = RigReference(
        name=name,
        kind="fits",
        front_fit_id=front_fit.id,
        rear_fit_id=rear_fit.id if rear_fit else None,
        rear_delay_s=delay,
        speed_m_s=speed,
        envelope=env.to_dict(),
        options=options,
        parameters=shaped.parameters(),
        usage=_usage_dict(shaped),
        duration_s=shaped.duration_s,
        # made from samples (keep_damage, edited): rebuilt from them at the samples' default bandwidth
        bandwidth_hz=DEFAULT_BANDWIDTH_HZ if npz is not None else None,
        samples_npz=npz,
    )
    return row, shaped


def _default_name(front: Fit, rear: Fit | None, delay: float) -> str:
    if rear is None:
        return f"{front.channel_name} (fit {front.id}), rear +{delay * 1000:.0f} ms"
    return f"{front.channel_name} / {rear.channel_name} (fits {front.id}, {rear.id})"


def _usage_dict(shaped: ShapedReference) -> dict[str, Any]:
    assert shaped.usage is not None
    return shaped.usage.to_dict()


def upload(
    session: Session,
    data: bytes,
    *,
    filename: str | None,
    name: str | None,
    shaping: ShapingFields,
    envelope: EnvelopeOverrides,
    rig_id: int | None = None,
    bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ,
) -> ReferenceRead:
    """Shape and store a reference from a displacement CSV (t [s], x_front [m], x_rear [m]) (the upload route)."""
    env = _envelope(session, rig_id, envelope)
    lines = data.count(b"\n") + 1  # an upper bound of the rows, before anything is parsed
    check_decoded(3 * lines, f"the displacement CSV ({lines:,} lines x 3 columns)")
    if lines > MAX_UPLOAD_SAMPLES + 10_000:  # room for a header and comment lines
        raise BadInput(f"the CSV has {lines} lines; at most {MAX_UPLOAD_SAMPLES} rows are accepted")
    table = read_displacement_csv(data)
    if table.t_s.size > MAX_UPLOAD_SAMPLES:
        raise BadInput(f"the CSV has {table.t_s.size} rows; at most {MAX_UPLOAD_SAMPLES} are accepted")
    if not (math.isfinite(bandwidth_hz) and bandwidth_hz > 0):
        raise BadInput(f"bandwidth_hz must be > 0, got {bandwidth_hz!r}")
    row = _table_reference(
        table, env, shaping, name=name or (filename or "uploaded reference"), bandwidth_hz=bandwidth_hz
    )
    row.source_filename = filename
    return to_read(session, repository.add(session, row))


def drive_reference(
    session: Session,
    t_s: np.ndarray,
    x_m: np.ndarray,
    *,
    name: str,
    rig_id: int,
    fade_s: float,
    bandwidth_hz: float,
) -> RigReference:
    """A reference of a drive (t (N,) [s], x (N, 2) [m] absolute actuator positions) made exactly as
    an uploaded displacement table is (shaped with fades, refused when not rig-safe, never scaled),
    not yet stored (the caller adds it): drive iterations play each drive through one."""
    env = envelope_of_rig(session, rig_id)
    try:
        table = DisplacementTable(np.asarray(t_s, dtype=float), np.asarray(x_m, dtype=float))
    except ValueError as exc:
        raise BadInput(f"the drive is not a displacement table: {exc}") from None
    # its damage is counted when first asked for (GET /api/references/{id}/damage): most drives are
    # steps on the way, and counting them cost each step ~5 s on a loaded 2-core machine
    shaping = ShapingFields.model_validate({"fade_s": fade_s})
    return _table_reference(table, env, shaping, name=name, bandwidth_hz=bandwidth_hz, count_damage=False)


def _table_reference(
    table: DisplacementTable,
    env: RigEnvelope,
    shaping: ShapingFields,
    *,
    name: str,
    bandwidth_hz: float,
    count_damage: bool = True,
) -> RigReference:
    """The row of a displacement-table reference (shaped; its damage counted unless `count_damage` is
    False: then on its first damage read, as for references made before damage was stored), not yet added."""
    f, r = table.sources(bandwidth_hz)
    shaped, options, npz = _shape(ActuatorSource(f), ActuatorSource(r), env, shaping)
    row = RigReference(
        name=name,
        kind="upload",
        front_fit_id=None,
        rear_fit_id=None,
        rear_delay_s=0.0,
        speed_m_s=None,
        envelope=env.to_dict(),
        options=options,
        parameters=shaped.parameters(),
        usage=_usage_dict(shaped),
        duration_s=shaped.duration_s,
        bandwidth_hz=float(bandwidth_hz) if npz is None else DEFAULT_BANDWIDTH_HZ,
        samples_npz=_table_npz(table) if npz is None else npz,
    )
    if count_damage:  # (a job's process: tables are shaped in jobs only)
        row.damage = _damage(row, shaped)
    return row


def _table_npz(table: DisplacementTable) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, t_s=table.t_s, x_m=table.x_m)
    return buf.getvalue()


# ---- read, sample, delete -----------------------------------------------------------------------------


def get_reference(session: Session, reference_id: int) -> RigReference:
    row = repository.get(session, reference_id)
    if row is None:
        raise NotFound(f"reference {reference_id} not found")
    return row


def recording_id_of(session: Session, row: RigReference) -> int | None:
    if row.front_fit_id is None:
        return None
    return fits.get_fit(session, row.front_fit_id).recording_id


def to_read(session: Session, row: RigReference) -> ReferenceRead:
    return ReferenceRead(
        id=row.id,
        name=row.name,
        kind=row.kind,
        front_fit_id=row.front_fit_id,
        rear_fit_id=row.rear_fit_id,
        recording_id=recording_id_of(session, row),
        rear_delay_s=row.rear_delay_s,
        speed_m_s=row.speed_m_s,
        duration_s=row.duration_s,
        envelope=row.envelope,
        options=row.options,
        parameters=row.parameters,
        usage=row.usage,
        bandwidth_hz=row.bandwidth_hz,
        source_filename=row.source_filename,
        created_at=row.created_at,
    )


def list_references(
    session: Session, *, offset: int, limit: int, fit_id: int | None = None, kind: str | None = None
) -> ReferenceList:
    rows, total = repository.page(session, offset=offset, limit=limit, fit_id=fit_id, kind=kind)
    return ReferenceList(items=[to_read(session, r) for r in rows], total=total, offset=offset, limit=limit)


def shaped_reference(session: Session, reference_id: int) -> ShapedReference:
    """Rebuild the stored reference exactly (same sources, same stored parameters); cached per process."""
    head = get_reference(session, reference_id)
    key = (str(session.get_bind().engine.url), head.id, head.created_at.isoformat())
    with _cache_lock:
        if key in _cache:
            _cache.move_to_end(key)
            return _cache[key]
    row = repository.get(session, reference_id, with_samples=True)
    assert row is not None
    # uploads, and references made from samples (keep_damage, edited), are rebuilt from their samples
    samples = row.kind == "upload" or row.samples_npz is not None
    front, rear = _upload_actuators(row) if samples else _fit_actuators(session, row)
    try:
        shaped = ShapedReference.rebuild(front, rear, RigEnvelope.from_dict(row.envelope), row.parameters)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise BadInput(
            f"reference {row.id} cannot be rebuilt: its stored parameters are incomplete ({exc})"
        ) from None
    with _cache_lock:
        _cache[key] = shaped
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return shaped


# An npz answer of more samples than this is sampled and encoded in a child process (the jobs'
# limits): 1e6 samples are 72 MB and held the request thread (and /api/health) for 3.3 s. Fewer,
# and every JSON answer (at most MAX_SAMPLES_JSON), in the request thread, with the rebuilt
# reference cached in this process (a child rebuilds it: its cost is paid per large answer).
CHILD_SAMPLES = 250_000


def expected_samples(duration_s: float, rate_hz: float, start_s: float | None, end_s: float | None) -> float:
    """Samples an answer holds for a reference of `duration_s` (a bad rate or range: 0, refused later)."""
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        return 0.0
    lo = 0.0 if start_s is None or not math.isfinite(start_s) else max(start_s, 0.0)
    top = duration_s + 1.0 / rate_hz
    hi = top if end_s is None or not math.isfinite(end_s) else min(end_s, top)
    return (hi - lo) * rate_hz + 1


def sample_npz_in_child(
    reference_id: int, rate_hz: float, start_s: float | None, end_s: float | None, max_samples: int
) -> bytes:
    """`sample_reference` encoded as npz, in a child process (server/jobs/child.py) on a read-only session."""
    with new_session(read_only=True) as session:
        return sample_reference(
            session, reference_id, rate_hz=rate_hz, start_s=start_s, end_s=end_s, max_samples=max_samples
        ).to_npz_bytes()


def sample_reference(
    session: Session,
    reference_id: int,
    *,
    rate_hz: float,
    start_s: float | None,
    end_s: float | None,
    max_samples: int,
) -> ReferenceSamples:
    shaped = shaped_reference(session, reference_id)
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise BadInput(f"rate must be > 0 Hz, got {rate_hz!r}")
    for label, value in (("start", start_s), ("end", end_s)):
        if value is not None and not math.isfinite(value):
            raise BadInput(f"{label} must be a finite number of seconds, got {value!r}")
    expected = expected_samples(shaped.duration_s, rate_hz, start_s, end_s)
    # t, and x, v, a, jerk of two actuators: 9 float64 per sample, held while the answer is encoded
    check_decoded(
        int(min(max(expected, 0.0), 2.0**62)) * 9,
        f"{expected:.0f} samples at {rate_hz:g} Hz (request a range with start and end)",
    )
    if expected > max_samples:
        raise BadInput(
            f"{expected:.0f} samples requested; at most {max_samples} per response here: "
            "request a range with start and end (or format=npz)"
        )
    return shaped.sample(rate_hz, start_s, end_s)


def delete_reference(session: Session, reference_id: int) -> None:
    row = get_reference(session, reference_id)
    found = foreign_key_dependents(session, "rig_references", row.id)
    if found:
        raise Conflict(f"reference {row.id} is used by {describe(found)}; delete those first")
    _forget(row.id)
    repository.delete(session, row)


def _forget(reference_id: int) -> None:
    with _cache_lock:
        for key in [k for k in _cache if k[1] == reference_id]:
            del _cache[key]


def references_of_fit(session: Session, fit_id: int) -> Sequence[RigReference]:
    rows, _ = repository.page(session, offset=0, limit=1000, fit_id=fit_id)
    return rows


# ---- the routes' use cases (each returns what the route answers) ------------------------------------


def create(session: Session, body: ReferenceCreate) -> ReferenceRead:
    return to_read(session, create_from_fits(session, body))


def read(session: Session, reference_id: int) -> ReferenceRead:
    return to_read(session, get_reference(session, reference_id))
