"""The rig backend interface: what the worker needs from a simulated or a physical rig.

A `RigBackend` opens one `RigSession` per run. The session owns the supervisor state and
limits vectors (`rig_worker.safety.runtime`), advances the 1 kHz loop in chunks, and records
every tick. Requests from outside the loop (operator abort, SIGTERM, lease lost) are put in
`state[S_REQUEST]` between chunks with `request()`; the loop sees them on the next tick.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rig_worker.safety import runtime as rt
from rig_worker.safety.preflight import Readiness
from roadlab_core.wire.reference_samples import ReferenceSamples
from roadlab_core.wire.run_recording import RunRecording


class BackendUnavailable(Exception):
    """The requested backend cannot be used here (one-line reason)."""


@dataclass(frozen=True)
class RunSpec:
    """Everything a backend needs to execute one run (from the claim response).

    reference: sampled at the loop rate, positions in actuator coordinates [m]
    rig: RigRead-like dict (geometry, limits, plant, imperfections)
    controller_kind / gains: controller choice and its gains (SI or normalised, per controller)
    limits: the supervisor's limits vector (L_SIZE,)
    plant: true plant options for simulated rigs (None for physical rigs)
    """

    run_id: int
    reference: ReferenceSamples
    rig: dict[str, Any]
    controller_kind: str
    gains: dict[str, Any]
    limits: NDArray[np.float64]
    plant: dict[str, Any] | None = None
    imperfections: dict[str, Any] = field(default_factory=dict)


class RigSession(abc.ABC):
    """One run on one rig. Not thread-safe: only the worker's loop thread calls it."""

    dt_s: float
    n_ticks: int

    @property
    @abc.abstractmethod
    def tick(self) -> int:
        """Ticks executed so far."""

    @property
    @abc.abstractmethod
    def state(self) -> NDArray[np.float64]:
        """The supervisor state vector (S_SIZE,), live."""

    @property
    @abc.abstractmethod
    def limits(self) -> NDArray[np.float64]:
        """The supervisor limits vector (L_SIZE,)."""

    @abc.abstractmethod
    def readiness(self) -> Readiness:
        """Whether the rig may be enabled now (hydraulics on, no e-stop, link up...)."""

    @abc.abstractmethod
    def measure(self) -> NDArray[np.float64]:
        """(2, 3) current x [m] (actuator coordinate), p_A, p_B [Pa] without moving anything."""

    @abc.abstractmethod
    def advance(self, n_ticks: int) -> int:
        """Run up to n_ticks loop ticks; returns how many ran (fewer when the loop ended)."""

    @property
    def done(self) -> bool:
        """True when the reference is exhausted or the supervisor ended the loop."""
        mode = int(self.state[rt.S_MODE])
        return self.tick >= self.n_ticks or mode in (rt.MODE_NULLED, rt.MODE_FADED)

    def request(self, code: int) -> None:
        """Ask the loop to stop: one of runtime.REQUEST_CODES; the first request wins."""
        if code not in rt.REQUEST_CODES:
            raise ValueError(f"not a request code: {code}")
        if int(self.state[rt.S_REQUEST]) == rt.TRIP_NONE:
            self.state[rt.S_REQUEST] = code

    @abc.abstractmethod
    def recording(self) -> RunRecording:
        """Every channel recorded so far (ticks 0..tick-1)."""

    @abc.abstractmethod
    def window(self, n_last: int) -> dict[str, NDArray[np.float64]]:
        """The last n_last ticks: t_s (n,), ref_x_m, x_m, u_v, p_a_pa, p_b_pa (n, 2), cheap (no copy of all)."""

    def diagnostics(self) -> dict[str, Any]:
        """What the backend measured about the run itself (loop timing, link counters) for the report."""
        return {}

    def end_reason(self) -> str | None:
        """Why the loop ended early without a supervisor trip (e.g. the simulation went unstable)."""
        return None

    def close(self) -> None:
        """Leave the rig safe (valves at null) and release resources."""
        return None


class RigBackend(abc.ABC):
    """A rig the worker can drive: `sim` (in-process plant) or `udp` (real rig over the link)."""

    kind: str

    @abc.abstractmethod
    def open(self, spec: RunSpec) -> RigSession:
        """A new session for one run; raises BackendUnavailable with the reason if the rig cannot run."""

    def warm_up(self) -> None:
        """Compile or connect ahead of the first claim (so a claimed run is not held by a JIT)."""
        return None

    def describe(self) -> str:
        return self.kind


def parse_rig_url(value: str) -> tuple[str, str | None]:
    """`sim` -> ("sim", None); `udp://HOST:PORT` -> ("udp", "HOST:PORT"); ValueError otherwise."""
    if value == "sim":
        return "sim", None
    if value.startswith("udp://"):
        address = value[len("udp://") :]
        host, sep, port = address.rpartition(":")
        if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
            raise ValueError(f"--rig udp://HOST:PORT needs a host and a port in 1..65535, got {value!r}")
        return "udp", address
    raise ValueError(f"--rig must be 'sim' or 'udp://HOST:PORT', got {value!r}")
