"""The claim a worker receives for one run (`POST /api/workers/{id}/claim`), as one typed object.

Mirrors `server/workers/schemas.py::ClaimResponse` field for field. The worker parses the
JSON once with `Claim.from_json` and never digs into the raw dict again; a malformed claim
raises `InvalidInput` naming the field (`claim.controller.kind must be a string, ...`).
Only what the worker uses is typed; `run` keeps the server's whole run record for logging.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from roadlab_core.errors import InvalidInput

Scalar = float | int | bool | str


@dataclass(frozen=True)
class ControllerChoice:
    """The run's controller: kind (adaptive | backstepping | pid, the worker checks) and its gains."""

    kind: str
    gains: dict[str, float]


@dataclass(frozen=True)
class Claim:
    """One leased run. Treat the dicts as read-only (copies are handed to the backend).

    run_id : the run's id
    lease_token : fences start, heartbeat, release and the result upload
    reference_samples_url : where the reference sampled at the loop rate is (npz, relative URL)
    controller : controller kind and gains
    limits : the run's effective limits (RigLimits fields: SI, a tunable may be None)
    geometry : the rig's geometry (RigGeometry fields, SI)
    plant, imperfections : true plant options of a simulated rig; None for a physical rig
    lease_expires_at : the server's lease expiry (ISO 8601 UTC, informational)
    run : the server's run record (RunRead) as received
    """

    run_id: int
    lease_token: str
    reference_samples_url: str
    controller: ControllerChoice
    limits: dict[str, float | None]
    geometry: dict[str, float]
    plant: dict[str, Scalar] | None
    imperfections: dict[str, Scalar] | None
    lease_expires_at: str
    run: dict[str, Any]

    @classmethod
    def from_json(cls, data: Any) -> Claim:
        """Parse the claim response body (already decoded JSON); InvalidInput names a bad field."""
        body = _mapping(data, "claim")
        run = _mapping(body.get("run"), "claim.run")
        controller = _mapping(body.get("controller"), "claim.controller")
        return cls(
            run_id=_int(run.get("id"), "claim.run.id"),
            lease_token=_text(body.get("lease_token"), "claim.lease_token"),
            reference_samples_url=_text(body.get("reference_samples_url"), "claim.reference_samples_url"),
            controller=ControllerChoice(
                kind=_text(controller.get("kind"), "claim.controller.kind"),
                gains={
                    k: _number(v, f"claim.controller.gains.{k}")
                    for k, v in _mapping(controller.get("gains", {}), "claim.controller.gains").items()
                },
            ),
            limits={
                k: None if v is None else _number(v, f"claim.limits.{k}")
                for k, v in _mapping(body.get("limits"), "claim.limits").items()
            },
            geometry={
                k: _number(v, f"claim.geometry.{k}")
                for k, v in _mapping(body.get("geometry"), "claim.geometry").items()
            },
            plant=_options(body.get("plant"), "claim.plant"),
            imperfections=_options(body.get("imperfections"), "claim.imperfections"),
            lease_expires_at=_text(body.get("lease_expires_at", ""), "claim.lease_expires_at", empty=True),
            run=dict(run),
        )

    @staticmethod
    def lease_of(data: Any) -> tuple[int, str] | None:
        """(run id, lease token) of a claim that may be malformed otherwise, None if not even those parse:
        enough to end such a run as failed with the reason instead of leaving it to its lease."""
        try:
            body = _mapping(data, "claim")
            run = _mapping(body.get("run"), "claim.run")
            return _int(run.get("id"), "claim.run.id"), _text(body.get("lease_token"), "claim.lease_token")
        except InvalidInput:
            return None


def _mapping(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        raise InvalidInput(f"{where} must be a JSON object, got {_kind(value)}")
    return value


def _int(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise InvalidInput(f"{where} must be an integer, got {_kind(value)}")
    return value


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InvalidInput(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _text(value: Any, where: str, *, empty: bool = False) -> str:
    if not isinstance(value, str) or (not value and not empty):
        raise InvalidInput(f"{where} must be a non-empty string, got {_kind(value)}")
    return value


def _options(value: Any, where: str) -> dict[str, Scalar] | None:
    if value is None:
        return None
    out: dict[str, Scalar] = {}
    for k, v in _mapping(value, where).items():
        if isinstance(v, float) and not math.isfinite(v):
            raise InvalidInput(f"{where}.{k} must be finite, got {v!r}")
        if not isinstance(v, bool | int | float | str):
            raise InvalidInput(f"{where}.{k} must be a number, a boolean or a string, got {_kind(v)}")
        out[k] = v
    return out


def _kind(value: Any) -> str:
    if value is None:
        return "nothing (missing or null)"
    if isinstance(value, str):
        return f"the string {value[:40]!r}"
    return type(value).__name__
