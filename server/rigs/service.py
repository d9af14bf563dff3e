"""Rig logic: create, update, read with utilisation (busy/idle, current run, run hours).

Utilisation counts runs and workers, domains that build on rigs: it comes from a source they
register at app start (`set_utilisation_source`), so rigs import neither.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from server.auth.principal import Principal
from server.db import utcnow
from server.errors import BadInput, Conflict, Forbidden, NotFound
from server.rigs import repository
from server.rigs.models import Rig, RigLimitVersion
from server.rigs.schemas import (
    RigCreate,
    RigGeometry,
    RigLimits,
    RigLimitVersionRead,
    RigList,
    RigRead,
    RigUpdate,
    RigUtilisation,
    check_envelope,
)

UtilisationSource = Callable[[Session, Sequence[Rig]], dict[int, RigUtilisation]]
_utilisation_source: list[UtilisationSource] = []


def set_utilisation_source(source: UtilisationSource) -> None:
    """Where `to_read` gets a rig's utilisation from (registered at app start; replaces any earlier one)."""
    _utilisation_source[:] = [source]


# Rig limits an operator may tighten (an admin may change anything): the direction that is safer.
SMALLER_IS_TIGHTER = frozenset(
    {
        "max_velocity_m_s",
        "max_acceleration_m_s2",
        "following_error_m",
        "pressure_max_pa",
        "u_sat_v",
        "saturation_max_s",
        "stuck_s",
        "sensor_range_m",
        "pressure_sensor_max_pa",
        "stuck_velocity_m_s",
        "link_timeout_s",
    }
)
LARGER_IS_TIGHTER = frozenset({"stroke_margin_m"})
# Anything else (fade_s, a tunable set to or from the supervisor's default) counts as loosening.


def loosened(old: dict[str, float], new: dict[str, float]) -> list[str]:
    """The limits `new` loosens relative to `old` (empty: equal or tighter everywhere)."""
    out = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if a == b:
            continue
        if a is None or b is None:
            out.append(key)
        elif key in SMALLER_IS_TIGHTER and b < a or key in LARGER_IS_TIGHTER and b > a:
            continue
        else:
            out.append(key)
    return out


def _new_limit_version(session: Session, rig: Rig, set_by: str) -> None:
    repository.add_limit_version(
        session,
        RigLimitVersion(
            rig_id=rig.id, version=rig.limits_version, limits=dict(rig.limits), set_by=set_by, set_at=utcnow()
        ),
    )


def limit_version_of(session: Session, rig: Rig) -> RigLimitVersion | None:
    """The current version of the rig's limits (who set them, when)."""
    return repository.limit_version(session, rig.id, rig.limits_version)


def create_rig(session: Session, body: RigCreate, set_by: str = "system") -> Rig:
    if repository.name_taken(session, body.name):
        raise Conflict(f"a rig named {body.name!r} already exists")
    now = utcnow()
    rig = Rig(
        name=body.name,
        kind=body.kind,
        description=body.description,
        geometry=body.geometry.model_dump(),
        limits=body.limits.model_dump(exclude_none=True),
        plant=body.plant,
        imperfections=body.imperfections,
        link_address=body.link_address,
        created_at=now,
        updated_at=now,
    )
    session.add(rig)
    try:
        with session.begin_nested():
            session.flush()
    except IntegrityError:  # a concurrent request took the name between the check and the insert
        raise Conflict(f"a rig named {body.name!r} already exists") from None
    _new_limit_version(session, rig, set_by)
    return rig


def get_rig(session: Session, rig_id: int) -> Rig:
    rig = repository.get(session, rig_id)
    if rig is None:
        raise NotFound(f"rig {rig_id} not found")
    return rig


def lock_rig(session: Session, rig_id: int) -> Rig:
    """The rig, its row locked until the transaction ends (PostgreSQL; SQLite's write lock covers it)."""
    rig = repository.get(session, rig_id, for_update=True)
    if rig is None:
        raise NotFound(f"rig {rig_id} not found")
    return rig


def rig_by_name(session: Session, name: str) -> Rig | None:
    return repository.by_name(session, name)


def may_update(actor: Principal, rig: Rig, body: RigUpdate) -> None:
    """Admins change anything; operators may only tighten the limits (and edit the description)."""
    if actor.at_least("admin"):
        return
    changes = body.model_dump(exclude_unset=True)
    others = sorted(set(changes) - {"limits", "description"})
    if others:
        raise Forbidden(
            f"only an admin may change a rig's {', '.join(others)} ({actor.user_name} is {actor.role})"
        )
    if body.limits is not None:
        wider = loosened(rig.limits, body.limits.model_dump(exclude_none=True))
        if wider:
            raise Forbidden(
                f"only an admin may loosen rig limits: {', '.join(wider)} would be looser"
                f" ({actor.user_name} is {actor.role}; tightening is allowed)"
            )


def update_rig(session: Session, rig_id: int, body: RigUpdate, actor: Principal | None = None) -> Rig:
    """Change a rig. Runs keep the limits they were created with; queued ones are not re-checked.
    A change of the limits is a new version (who, when); `actor` None: the system itself."""
    rig = get_rig(session, rig_id)
    if actor is not None:
        may_update(actor, rig, body)
    old_limits = dict(rig.limits)
    changes = body.model_dump(exclude_unset=True)
    if "name" in changes:
        name = (changes["name"] or "").strip()
        if not name:
            raise BadInput("name must not be blank")
        if repository.name_taken(session, name, exclude_id=rig.id):
            raise Conflict(f"a rig named {name!r} already exists")
        rig.name = name
    if "description" in changes:
        rig.description = changes["description"] or ""
    geometry = body.geometry or RigGeometry(**rig.geometry)
    limits = body.limits or RigLimits(**rig.limits)
    try:
        check_envelope(geometry, limits)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    rig.geometry = geometry.model_dump()
    rig.limits = limits.model_dump(exclude_none=True)
    if rig.kind == "sim":
        if "link_address" in changes and changes["link_address"]:
            raise BadInput("link_address applies to udp rigs only")
        if "plant" in changes:
            rig.plant = dict(body.plant or {})
        if "imperfections" in changes:
            rig.imperfections = dict(body.imperfections or {})
    else:
        if ("plant" in changes and body.plant) or ("imperfections" in changes and body.imperfections):
            raise BadInput("plant and imperfections apply to sim rigs only")
        if "link_address" in changes:
            if not body.link_address:
                raise BadInput("a udp rig needs link_address (host:port)")
            rig.link_address = body.link_address
    rig.updated_at = utcnow()
    if rig.limits != old_limits:
        rig.limits_version = (rig.limits_version or 1) + 1
    try:
        session.flush()
    except IntegrityError:
        raise Conflict(f"a rig named {rig.name!r} already exists") from None
    if rig.limits != old_limits:
        _new_limit_version(session, rig, actor.label if actor else "system")
    return rig


def limit_history(session: Session, rig_id: int) -> list[RigLimitVersionRead]:
    rig = get_rig(session, rig_id)
    return [
        RigLimitVersionRead(version=v.version, limits=RigLimits(**v.limits), set_by=v.set_by, set_at=v.set_at)
        for v in repository.limit_versions(session, rig.id)
    ]


def utilisations(session: Session, rigs: Sequence[Rig]) -> dict[int, RigUtilisation]:
    """Each rig's utilisation from the registered source, by rig id (empty before one is registered)."""
    return _utilisation_source[0](session, rigs) if _utilisation_source else {}


def to_read(session: Session, rig: Rig, *, with_utilisation: bool = True) -> RigRead:
    return to_reads(session, [rig], with_utilisation=with_utilisation)[0]


def to_reads(session: Session, rigs: Sequence[Rig], *, with_utilisation: bool = True) -> list[RigRead]:
    """Rigs as read, their limits versions and utilisation fetched for all of them at once."""
    versions = repository.current_limit_versions(session, rigs)
    used = utilisations(session, rigs) if with_utilisation else {}
    return [_read(rig, versions.get(rig.id), used.get(rig.id)) for rig in rigs]


def _read(rig: Rig, version: RigLimitVersion | None, utilisation: RigUtilisation | None) -> RigRead:
    return RigRead(
        limits_version=rig.limits_version,
        limits_set_by=version.set_by if version else None,
        limits_set_at=version.set_at if version else None,
        id=rig.id,
        name=rig.name,
        kind=rig.kind,  # type: ignore[arg-type]
        description=rig.description,
        geometry=RigGeometry(**rig.geometry),
        limits=RigLimits(**rig.limits),
        plant=rig.plant,
        imperfections=rig.imperfections,
        link_address=rig.link_address,
        created_at=rig.created_at,
        updated_at=rig.updated_at,
        utilisation=utilisation,
    )


def list_rigs(session: Session, *, kind: str | None, offset: int, limit: int) -> RigList:
    rows, total = repository.page(session, kind=kind, offset=offset, limit=limit)
    return RigList(items=to_reads(session, rows), total=int(total), offset=offset, limit=limit)


# ---- the routes' use cases (each returns what the route answers) ------------------------------------


def create(session: Session, body: RigCreate, actor: Principal) -> RigRead:
    return to_read(session, create_rig(session, body, set_by=actor.label))


def read(session: Session, rig_id: int) -> RigRead:
    return to_read(session, get_rig(session, rig_id))


def update(session: Session, rig_id: int, body: RigUpdate, actor: Principal) -> RigRead:
    return to_read(session, update_rig(session, rig_id, body, actor))
