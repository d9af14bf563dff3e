"""The physical-rig backend over the UDP rig link (docs/rig-link.md), the same controllers and supervisor.

`UdpRigBackend.open` performs the handshake (protocol version, rig identity, channel layout;
a REJECT or no answer refuses the run with the reason) and starts the link thread, which from
then on exchanges one COMMAND per loop period with the rig's MEASUREMENT frames:

- idle (pre-flight): valves held at null (valves-enable flag clear), hydraulics requested, so
  `readiness()` can check "hydraulics on, no e-stop, interlock closed" and `measure()` the
  position the rig is at;
- running (`advance`): one `link_tick` per rig cycle, run as soon as the rig's MEASUREMENT
  arrives, with a monotonic deadline (one period + GRACE_S after the previous tick) as the
  fallback when none comes (rig_worker.link.timing counts late and missed deadlines);
- ended (the supervisor nulled or faded out, or the reference is done): null commands, valves
  disabled, until `close()` says BYE.

The loop thread owns the socket and the supervisor state while running; the worker's main
thread only waits in `advance`, reads finished recording rows and puts requests in
`state[S_REQUEST]` (seen on the next tick, not at the next chunk). Every received datagram is
checked (CRC, magic, version, length, session, sequence) and counted; only a newer measurement
of this session is applied.
"""

from __future__ import annotations

import gc
import logging
import math
import os
import select
import socket
import sys
import threading
import time
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rig_worker.backends.base import BackendUnavailable, RigBackend, RigSession, RunSpec
from rig_worker.backends.sim import controller_from_claim
from rig_worker.controllers.datasheet import RigDatasheet
from rig_worker.controllers.presets import DEFAULT as DEFAULT_CONTROLLER
from rig_worker.link import protocol as lp
from rig_worker.link.loop_step import link_tick
from rig_worker.link.timing import DeadlineClock, LoopStats, RealTimeOptions, apply_real_time
from rig_worker.safety import runtime as rt
from rig_worker.safety.preflight import Readiness
from roadlab_core.rig_description import BORE_M, DEFAULTS, ROD_M
from roadlab_core.wire.run_recording import RunRecording

log = logging.getLogger("roadlab.link")

DEFAULT_LINK_TIMEOUT_S = 0.020  # worker-side link watchdog when the rig's limits do not set one [s]
HANDSHAKE_TIMEOUT_S = 0.5  # per HELLO attempt [s]
HANDSHAKE_ATTEMPTS = 3
HYDRAULICS_WAIT_S = 2.0  # pre-flight waits this long for the rig to report hydraulics on [s]
GRACE_S = 0.3e-3  # a tick waits this long past one period after the last frame before it runs without one

GIL_SWITCH_INTERVAL_S = 2e-4

_IDLE, _RUNNING, _ENDED, _CLOSED = range(4)


class LinkCounters:
    """What the link saw during a session (reported in the run's live_metrics.link)."""

    def __init__(self) -> None:
        self.rx_frames = 0
        self.applied = 0
        self.corrupt = 0  # CRC, magic, length or version wrong
        self.stale_session = 0  # another session's frame
        self.unexpected = 0  # a frame type that does not belong here
        self.gate = lp.SequenceGate()  # duplicates, reordered, lost
        self.missing_ticks = 0  # ticks without a fresh measurement
        self.longest_gap_ticks = 0
        self.tx_frames = 0

    def as_dict(self) -> dict[str, Any]:
        return {
            "rx_frames": self.rx_frames,
            "applied": self.gate.applied,
            "corrupt": self.corrupt,
            "stale_session": self.stale_session,
            "duplicates": self.gate.duplicates,
            "reordered": self.gate.reordered,
            "lost": self.gate.lost,
            "unexpected": self.unexpected,
            "missing_ticks": self.missing_ticks,
            "longest_gap_ticks": self.longest_gap_ticks,
            "tx_frames": self.tx_frames,
        }


def datasheet_of(rig: dict[str, Any]) -> RigDatasheet:
    """The design model of a physical rig: the catalogue datasheet with the rig record's geometry: stroke,
    and the chamber areas from bore, rod and cylinder type (single-rod differential: A the full bore, B the
    annulus; double-rod: both the annulus). Missing keys take the defaults of the rig geometry (the paper's
    80/56 mm cylinder, the simulated rig's default type), the rig the emulator plays by default."""
    geometry = rig.get("geometry") or {}
    stroke = float(geometry.get("stroke_m") or RigDatasheet().stroke_m)
    bore = float(geometry.get("piston_diameter_m") or BORE_M)
    rod = float(geometry.get("rod_diameter_m") or ROD_M)
    if not 0.0 < rod < bore:
        raise ValueError(f"rig geometry: rod diameter {rod} m must be smaller than the bore {bore} m")
    double_rod = bool(geometry.get("double_rod", DEFAULTS["double_rod"]))
    annulus = math.pi / 4.0 * (bore**2 - rod**2)
    cap = annulus if double_rod else math.pi / 4.0 * bore**2
    return replace(RigDatasheet(), stroke_m=stroke, area_a_m2=cap, area_b_m2=annulus)


def _address(address: str) -> tuple[str, int]:
    host, _, port = address.rpartition(":")
    return host.strip("[]"), int(port)


class UdpRigSession(RigSession):
    """One run on a physical rig (or `roadlab rig-emulator`) over the link."""

    def __init__(self, spec: RunSpec, address: str, rt_options: RealTimeOptions) -> None:
        self.address = address
        self.rt_options = rt_options
        ref = spec.reference
        self.t_s = np.ascontiguousarray(ref.t_s, dtype=float)
        self.reference = np.ascontiguousarray(
            np.stack(
                [np.asarray(getattr(ref, n), dtype=float) for n in ("x_m", "v_m_s", "a_m_s2", "j_m_s3")], -1
            )
        )
        if self.t_s.size < 2 or self.reference.shape != (self.t_s.size, 2, 4):
            raise ValueError("reference needs t_s (N,) with N >= 2 and x/v/a/jerk arrays of shape (N, 2)")
        self.dt_s = float(self.t_s[1] - self.t_s[0])
        self.n_ticks = int(self.t_s.size)
        datasheet = datasheet_of(spec.rig)
        self.controller = controller_from_claim(spec.controller_kind, spec.gains)
        self._kind, self._cparams, self._cstate = self.controller.build(datasheet, self.dt_s)
        self._u_max = float(datasheet.output_max_v)
        _dry_tick(self._kind, self._cparams, self._cstate)  # the run's own controller, before the link
        self._limits = np.array(spec.limits, dtype=float)
        if self._limits[rt.L_LINK_TIMEOUT_S] <= 0.0:
            self._limits[rt.L_LINK_TIMEOUT_S] = DEFAULT_LINK_TIMEOUT_S
        self._state = rt.new_state()
        self.hold_m = self.reference[0, :, 0].copy()
        n = self.n_ticks
        self._rec_ref = np.zeros((n, 2, 3))
        self._rec_meas = np.zeros((n, 2, 3))
        self._rec_u = np.zeros((n, 2))
        self._rec_theta = np.zeros((n, 2, 3))
        self._rec_status = np.zeros(n, dtype=np.int64)  # status bits of the measurement each tick used
        self._rec_seq = np.zeros(n, dtype=np.int64)  # its sequence number (0: none yet)
        self._rec_resp = np.zeros((n, lp.N_RESPONSES))  # its response slots (the used ones are recorded)
        self._tick = 0
        self.stats = LoopStats(n, self.dt_s)
        self.counters = LinkCounters()
        self.granted: dict[str, Any] = {}
        # the newest applied measurement and its status
        self._meas = np.full((2, 3), np.nan)
        self._resp = np.full(lp.N_RESPONSES, np.nan)
        self._status = 0
        self._supply_pa = math.nan
        self._rig_clock_us = 0
        self._last_rx = -math.inf  # monotonic arrival of the newest applied measurement
        self._rig_bye: int | None = None
        self._seq_out = 0
        self._last_seq = 0
        self.session_id = 0
        self.watchdog_s = 0.0
        self._mode = _IDLE
        self._error: BaseException | None = None
        self._lock = threading.Condition()
        # the loop thread needs the GIL within a fraction of a period of waking up, not after the
        # interpreter's default 5 ms switch interval (process-wide; harmless for the worker's other threads)
        sys.setswitchinterval(min(sys.getswitchinterval(), GIL_SWITCH_INTERVAL_S))
        # a full garbage collection walks every object of the process with the GIL held (tens of ms in a
        # worker that has loaded numba and scipy): collect now, before the link runs, and exempt what exists
        gc.collect()
        gc.freeze()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.connect(_address(address))
            self.welcome = self._handshake()
        except BaseException:
            self._sock.close()
            raise
        self._sock.setblocking(False)
        self._thread = threading.Thread(target=self._thread_main, name="rig-link", daemon=True)
        self._thread.start()

    # ---- handshake -----------------------------------------------------------------------------
    def _handshake(self) -> lp.Welcome:
        nonce = int.from_bytes(os.urandom(4), "little") or 1
        hello = lp.Hello(nonce, int(round(self.dt_s * 1e6)), 2, lp.N_RESPONSES).frame()
        self._sock.settimeout(HANDSHAKE_TIMEOUT_S)
        for _ in range(HANDSHAKE_ATTEMPTS):
            try:
                self._sock.send(hello)
            except OSError as exc:
                raise BackendUnavailable(f"rig link {self.address}: cannot send: {exc}") from None
            deadline = time.monotonic() + HANDSHAKE_TIMEOUT_S
            while time.monotonic() < deadline:
                try:
                    data = self._sock.recv(2048)
                except TimeoutError:
                    break
                except OSError as exc:  # ECONNREFUSED: nothing listens there
                    raise BackendUnavailable(f"rig link {self.address}: no rig answers ({exc})") from None
                try:
                    header, payload = lp.unpack(data)
                except lp.FrameError:
                    self.counters.corrupt += 1
                    continue
                if header.kind == lp.REJECT:
                    rej = lp.Reject.parse(payload)
                    if rej.nonce == nonce:
                        raise BackendUnavailable(
                            f"rig link {self.address}: the rig refused the session: {rej.text}"
                        )
                elif header.kind == lp.WELCOME:
                    welcome = lp.Welcome.parse(payload)
                    if welcome.nonce == nonce:
                        return self._agree(welcome, header.session)
        raise BackendUnavailable(
            f"rig link {self.address}: no answer to the handshake ({HANDSHAKE_ATTEMPTS} x {HANDSHAKE_TIMEOUT_S:g} s)"
        )

    def _agree(self, welcome: lp.Welcome, session: int) -> lp.Welcome:
        if welcome.actuators != 2:
            raise BackendUnavailable(
                f"rig {welcome.identity!r} has {welcome.actuators} actuators; this worker drives 2"
            )
        if abs(welcome.cycle_us - self.dt_s * 1e6) > 0.5:
            raise BackendUnavailable(
                f"rig {welcome.identity!r} cycles every {welcome.cycle_us} us; the loop runs every {self.dt_s * 1e6:.0f} us"
            )
        unknown = [c for c in welcome.response_codes if c not in lp.RESPONSE_CHANNELS]
        if unknown:
            raise BackendUnavailable(f"rig {welcome.identity!r} offers unknown response channels {unknown}")
        used = [c for c in welcome.response_codes[: lp.N_RESPONSES] if c]
        if len(set(used)) != len(used):
            raise BackendUnavailable(f"rig {welcome.identity!r} offers a response channel twice {used}")
        self.session_id = session
        self.watchdog_s = welcome.watchdog_ms / 1000.0
        log.info(
            "rig link %s: session %08x with %r (cycle %d us, command watchdog %d ms)",
            self.address,
            session,
            welcome.identity,
            welcome.cycle_us,
            welcome.watchdog_ms,
        )
        return welcome

    # ---- the link thread -----------------------------------------------------------------------
    def _thread_main(self) -> None:
        try:
            self.granted = apply_real_time(self.rt_options)
            self._send(0.0, 0.0, lp.CMD_HYDRAULICS_ENABLE)  # the rig's command watchdog runs from the first
            self._serve()
        except BaseException as exc:  # surfaced by advance()/done: the run fails with the reason
            log.exception("rig link thread failed")
            self._error = exc
        finally:
            with self._lock:
                if self._mode != _CLOSED:
                    self._mode = _ENDED
                self._lock.notify_all()

    def _receive_until(self, deadline: float, trigger_after: float = math.inf) -> bool:
        """Receive frames until `deadline` (monotonic), or until a fresh measurement arrives after
        `trigger_after`; True if a fresh measurement was applied."""
        fresh = False
        while True:
            wait = deadline - time.monotonic()
            if wait > 0:
                ready, _, _ = select.select([self._sock], [], [], wait)
                if not ready:
                    return fresh
            while True:
                try:
                    data = self._sock.recv(2048)
                except (BlockingIOError, InterruptedError):
                    break
                except ConnectionRefusedError:  # ICMP port unreachable: the rig's socket is gone
                    break
                fresh |= self._on_datagram(data, time.monotonic())
            if wait <= 0 or (fresh and self._last_rx >= trigger_after):
                return fresh

    def _on_datagram(self, data: bytes, now: float) -> bool:
        c = self.counters
        c.rx_frames += 1
        try:
            header, payload = lp.unpack(data)
        except lp.FrameError:
            c.corrupt += 1
            return False
        if header.session != self.session_id:
            c.stale_session += 1
            return False
        if header.kind == lp.BYE:
            self._rig_bye = lp.BYE_PAYLOAD.unpack(payload)[0]
            return False
        if header.kind != lp.MEASUREMENT:
            c.unexpected += 1
            return False
        if not c.gate.accept(header.seq):
            return False
        clock, _ack, status, values, supply, resp = lp.parse_measurement(payload)
        self._resp[:] = resp
        m = self._meas
        m[0, 0], m[1, 0] = values[0], values[1]
        m[0, 1], m[0, 2], m[1, 1], m[1, 2] = values[2], values[3], values[4], values[5]
        self._status = status
        self._supply_pa = supply
        self._rig_clock_us = clock
        self._last_rx = now
        self._last_seq = header.seq
        return True

    def _send(self, u0: float, u1: float, flags: int) -> None:
        self._seq_out += 1
        frame = lp.command_frame(self.session_id, self._seq_out, u0, u1, self._last_seq, flags)
        try:
            self._sock.send(frame)
            self.counters.tx_frames += 1
        except (BlockingIOError, ConnectionRefusedError):
            pass  # a full buffer or an ICMP error: the rig's watchdog and ours handle a dead link

    def _serve(self) -> None:
        period = self.dt_s
        clock = DeadlineClock(time.monotonic() + period, period)
        idle_flags = lp.CMD_HYDRAULICS_ENABLE
        while True:
            with self._lock:
                mode = self._mode
            if mode == _CLOSED:
                return
            if mode == _RUNNING:
                self._run_loop(clock)
                continue
            self._receive_until(clock.next)
            clock.overrun(time.monotonic())
            clock.advance()
            self._send(0.0, 0.0, idle_flags)

    def _run_loop(self, clock: DeadlineClock) -> None:
        """The 1 kHz loop of the run: one link_tick per deadline until the supervisor or the reference ends it."""
        period = self.dt_s
        # rig-clocked: a tick runs when the rig's MEASUREMENT arrives; its deadline (one period + GRACE_S
        # after the previous tick) is the fallback when none comes
        clock.next = time.monotonic() + GRACE_S
        # fresh data came in pre-flight: the link watchdog is armed from tick 0
        self._state[rt.S_LINK_T] = self.t_s[0]
        ref = np.empty((2, 4))
        u = np.empty(2)
        gap = 0
        flags = lp.CMD_HYDRAULICS_ENABLE | lp.CMD_VALVES_ENABLE
        k = self._tick
        while k < self.n_ticks:
            fresh = self._receive_until(clock.next, trigger_after=clock.next - period)
            start = time.monotonic()
            skipped = clock.overrun(start)
            self.stats.tick(start, clock.next, skipped)
            if fresh:
                gap = 0
            else:
                gap += 1
                self.counters.missing_ticks += 1
                self.counters.longest_gap_ticks = max(self.counters.longest_gap_ticks, gap)
            if self._rig_bye is not None and int(self._state[rt.S_REQUEST]) == rt.TRIP_NONE:
                self._state[rt.S_REQUEST] = rt.TRIP_LINK_WATCHDOG  # the rig ended the session
            status = self._status
            rig_fault = bool(status & lp.ST_FAULTS) or not status & lp.ST_HYDRAULICS_ON
            mode = link_tick(
                k, float(self.t_s[k]), self.reference, self.hold_m, self._kind, self._cparams, self._cstate,
                self._state, self._limits, self._meas, fresh, rig_fault, float(status), self._u_max, ref, u,
                self._rec_ref, self._rec_meas, self._rec_u, self._rec_theta,
            )  # fmt: skip
            self._rec_status[k] = status
            self._rec_seq[k] = self._last_seq
            self._rec_resp[k] = self._resp
            ended = mode in (rt.MODE_NULLED, rt.MODE_FADED)
            self._send(float(u[0]), float(u[1]), lp.CMD_HYDRAULICS_ENABLE if ended else flags)
            k += 1
            clock.next = (start if fresh else clock.next) + period + (GRACE_S if fresh else 0.0)
            with self._lock:
                self._tick = k
                if ended or k >= self.n_ticks or self._mode == _CLOSED:
                    if self._mode != _CLOSED:
                        self._mode = _ENDED
                    self._lock.notify_all()
                    return
                if k % 10 == 0:
                    self._lock.notify_all()

    # ---- RigSession ----------------------------------------------------------------------------
    @property
    def tick(self) -> int:
        return self._tick

    @property
    def state(self) -> NDArray[np.float64]:
        return self._state

    @property
    def limits(self) -> NDArray[np.float64]:
        return self._limits

    @property
    def done(self) -> bool:
        # Only what the link thread has published: the supervisor's mode in `state` turns NULLED inside
        # link_tick (nogil) before that tick's trace row and `_tick` are written, so reading it here
        # would end the run one tick short of its own trip.
        return self._error is not None or (self._mode == _ENDED and self._tick > 0)

    def readiness(self) -> Readiness:
        """Hydraulics on (the rig got our enable request), no e-stop, interlock closed, link fresh."""
        deadline = time.monotonic() + HYDRAULICS_WAIT_S
        while time.monotonic() < deadline:
            status, fresh = self._status, time.monotonic() - self._last_rx < 5 * self.dt_s
            if fresh and status & lp.ST_HYDRAULICS_ON and not status & lp.ST_FAULTS:
                break
            time.sleep(0.01)
        status = self._status
        ident = self.welcome.identity
        if time.monotonic() - self._last_rx > 5 * self.dt_s:
            return Readiness(False, f"rig {ident!r}: no measurement frames over the link")
        if status & lp.ST_FAULTS or not status & lp.ST_HYDRAULICS_ON:
            return Readiness(False, f"rig {ident!r} not ready: {lp.describe_status(status)}")
        return Readiness(
            True,
            f"rig {ident!r}: link session {self.session_id:08x}, hydraulics on "
            f"({self._supply_pa / 1e5:.0f} bar), no e-stop, interlock closed",
        )

    def measure(self) -> NDArray[np.float64]:
        if time.monotonic() - self._last_rx > 5 * self.dt_s:
            return np.full((2, 3), np.nan)  # nothing fresh: pre-flight refuses non-finite feedback
        return self._meas.copy()

    def advance(self, n_ticks: int) -> int:
        start = self._tick
        target = min(start + max(n_ticks, 0), self.n_ticks)
        with self._lock:
            if self._mode == _IDLE and self._error is None:
                self._mode = _RUNNING
                self._lock.notify_all()
            while self._tick < target and self._mode == _RUNNING and self._error is None:
                self._lock.wait(timeout=1.0)
        if self._error is not None:
            raise RuntimeError(f"rig link loop failed: {self._error.__class__.__name__}: {self._error}")
        return self._tick - start

    def end_reason(self) -> str | None:
        if self._rig_bye is not None:
            return f"the rig ended the session (reason code {self._rig_bye})"
        return None

    def recording(self) -> RunRecording:
        return self._recording(0, self._tick)

    def response_channels(self) -> list[tuple[int, str, str]]:
        """(slot, name, unit) of the response channels the rig offered in its WELCOME (code 0: slot unused)."""
        out = []
        for slot, code in enumerate(self.welcome.response_codes[: lp.N_RESPONSES]):
            if code:
                name, unit = lp.RESPONSE_CHANNELS[code]
                out.append((slot, name, unit))
        return out

    def _recording(self, a: int, b: int) -> RunRecording:
        names = self.controller.theta_names
        channels = self.response_channels()
        return RunRecording(
            t_s=self.t_s[a:b].copy(),
            ref_x_m=self._rec_ref[a:b, :, 0].copy(),
            ref_v_m_s=self._rec_ref[a:b, :, 1].copy(),
            ref_a_m_s2=self._rec_ref[a:b, :, 2].copy(),
            x_m=self._rec_meas[a:b, :, 0].copy(),
            p_a_pa=self._rec_meas[a:b, :, 1].copy(),
            p_b_pa=self._rec_meas[a:b, :, 2].copy(),
            u_v=self._rec_u[a:b].copy(),
            theta=self._rec_theta[a:b, :, : len(names)].copy(),
            theta_names=names,
            theta_true=np.full((2, len(names)), np.nan) if names else np.zeros((2, 0)),
            response=self._rec_resp[a:b, [slot for slot, _, _ in channels]].copy(),
            response_names=tuple(name for _, name, _ in channels),
            response_units=tuple(unit for _, _, unit in channels),
        )

    def window(self, n_last: int) -> dict[str, NDArray[np.float64]]:
        b = self._tick
        a = max(b - n_last, 0)
        return {
            "t_s": self.t_s[a:b],
            "ref_x_m": self._rec_ref[a:b, :, 0],
            "x_m": self._rec_meas[a:b, :, 0],
            "u_v": self._rec_u[a:b],
            "p_a_pa": self._rec_meas[a:b, :, 1],
            "p_b_pa": self._rec_meas[a:b, :, 2],
        }

    def link_trace(self) -> dict[str, NDArray[np.int64]]:
        """Per tick so far: the status bits and the sequence number of the measurement the loop used."""
        return {"status": self._rec_status[: self._tick].copy(), "seq": self._rec_seq[: self._tick].copy()}

    def diagnostics(self) -> dict[str, Any]:
        return {
            "loop_timing": {**self.stats.summary(), "real_time": self.granted},
            "link": {
                **self.counters.as_dict(),
                "session": f"{self.session_id:08x}",
                "rig": self.welcome.identity,
                "rig_watchdog_s": self.watchdog_s,
                "link_timeout_s": float(self._limits[rt.L_LINK_TIMEOUT_S]),
            },
        }

    def close(self) -> None:
        """Valves to null, BYE, stop the thread, close the socket."""
        with self._lock:
            self._mode = _CLOSED
            self._lock.notify_all()
        self._thread.join(timeout=2.0)
        try:
            self._send(0.0, 0.0, 0)
            self._sock.send(lp.bye_frame(self.session_id, self._seq_out + 1, lp.REASON_END_OF_RUN))
        except OSError:
            pass
        self._sock.close()


def _dry_tick(kind: int, cparams: NDArray[np.float64], cstate: NDArray[np.float64]) -> None:
    """One loop tick of this controller on scratch copies of its state (nothing is sent): the first tick of
    a run is then neither a JIT compile nor the first execution of the controller's code path."""
    z3 = np.zeros((1, 2, 3))
    ref = np.zeros((1, 2, 4))
    ref[0, :, 0] = RigDatasheet().stroke_m / 2.0
    meas = np.zeros((2, 3))
    meas[:, 0] = ref[0, :, 0]
    link_tick(
        0, 0.0, ref, ref[0, :, 0].copy(), kind, cparams.copy(), cstate.copy(), rt.new_state(),
        rt.make_limits(stroke_m=0.125, margin_m=0.005, following_error_m=0.03, pressure_max_pa=2.3e7),
        meas, True, False, 1.0, 10.0, np.empty((2, 4)), np.empty(2), z3, z3.copy(), np.zeros((1, 2)), z3.copy(),
    )  # fmt: skip


class UdpRigBackend(RigBackend):
    kind = "udp"

    def __init__(self, address: str, rt_options: RealTimeOptions | None = None) -> None:
        self.address = address
        self.rt_options = rt_options or RealTimeOptions()

    def open(self, spec: RunSpec) -> RigSession:
        return UdpRigSession(spec, self.address, self.rt_options)

    def warm_up(self, controller_kind: str = DEFAULT_CONTROLLER, gains: dict[str, Any] | None = None) -> None:
        """Compile (or load from the cache) the loop tick before the first claim, with the controller the runs
        use: the default preset unless told otherwise, built from the design model of the rig the emulator
        plays by default (each run then dry-runs its own controller again when its session opens)."""
        controller = controller_from_claim(controller_kind, gains or {})
        kind, cparams, cstate = controller.build(datasheet_of({}), 1e-3)
        _dry_tick(kind, cparams, cstate)

    def describe(self) -> str:
        return f"udp://{self.address}"
