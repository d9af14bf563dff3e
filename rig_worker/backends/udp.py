"""The physical-rig backend over the UDP rig link: a documented slot, implemented by a later issue.

Plan (ARCHITECTURE.md "Rig link"): fixed-size little-endian frames at 1 kHz with protocol
version, session id, sequence number and checksum; rig -> worker positions, pressures,
supply pressure and status bits (hydraulics on, e-stop, interlock); worker -> rig valve
commands and enable. The session will stamp `state[S_LINK_T]` with the time of every fresh
frame and set `limits[L_LINK_TIMEOUT_S]`, so `check_and_limit` nulls the valves (link
watchdog trip) when frames stop; `readiness()` will map the status bits (hydraulics on,
no e-stop, interlock closed). Until then `open` refuses with a clear reason, and the
worker refuses to start for `--rig udp://...`.
"""

from __future__ import annotations

from rig_worker.backends.base import BackendUnavailable, RigBackend, RigSession, RunSpec


class UdpRigBackend(RigBackend):
    kind = "udp"

    def __init__(self, address: str) -> None:
        self.address = address

    def open(self, spec: RunSpec) -> RigSession:
        raise BackendUnavailable(f"the UDP rig link ({self.address}) is not implemented yet")

    def describe(self) -> str:
        return f"udp://{self.address}"
