"""The rig emulator: the simulated plant in real time behind the UDP rig link, with a PLC's own rules.

It plays a physical two-actuator rig (docs/rig-link.md) from the same plant model, parameters
and sensor models as the simulated rig (`rig_worker.plant`), cycling at 1 kHz on the monotonic
clock. Each cycle j: apply the newest valid COMMAND (if the rig's rules allow), sample the
sensors of the state y_j and send a MEASUREMENT, then integrate y_j -> y_j+1. A command computed
from measurement j-1 is therefore applied over [j, j+1]: one cycle of I/O delay, as the
simulated loop's default `io_delay_ticks = 1` (more ticks add a queue).

PLC-side rules, enforced whatever the worker does:
- command watchdog: no valid COMMAND for `watchdog_s` (default 20 ms), counted from the
  session's first one -> valves to null, status ST_COMMAND_WATCHDOG, latched until a new session;
- valves follow commands only with the valves-enable flag, hydraulics on, no e-stop, no
  interlock open, no stroke-limit trip; otherwise the rig is in standby: its own slow position
  loop holds the home position (mid-stroke; `hold=False`: valves at null), except after its
  command watchdog or stroke limit nulled the valves of the current session (null until a new
  session), without hydraulics, with an e-stop or an open interlock (null);
- hydraulics: on at start (`hydraulics_on`), off on e-stop (supply vented) and back on when a
  session asks for it (hydraulics-enable flag) with the e-stop released;
- hard stroke limits (default 1 mm inside each end): a piston beyond -> valves null, status
  ST_STROKE_LIMIT, latched for the session;
- BYE or a new session: valves to null.

Fault injection (`Faults`, set at start or at run time over the JSON control socket): random
and burst loss (both directions), delay, duplication, reordering and corruption of the frames it
sends, sensor faults (stuck, NaN, out of range), pressure loss, e-stop, interlock open.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import math
import os
import random
import select
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rig_worker.link import protocol as lp
from rig_worker.link.plant_cycle import _cycle
from rig_worker.link.timing import DeadlineClock, LoopStats
from rig_worker.plant.model import Y_SIZE, Y_TH, Y_V, Y_X, Y_ZS, equilibrium_state
from rig_worker.plant.params import P_PS, PlantParams
from rig_worker.plant.sensors import N_NOISE, _output, _pressure_alpha

log = logging.getLogger("roadlab.emulator")

DEFAULT_WATCHDOG_S = 0.020  # valves to null when commands stop this long [s]
DEFAULT_STROKE_LIMIT_M = 1e-3  # the rig's hard limits this far inside each stroke end [m]
HOLD_GAIN_V_M = 300.0  # standby: the PLC's own position loop (P) towards the home position [V/m] ...
HOLD_MAX_V = 1.0  # ... with at most this command [V] (10 % valve opening)
SENSOR_FAULTS = ("stuck", "nan", "out_of_range")


@dataclass
class Faults:
    """Injected faults; probabilities per frame, times in ms. Change at run time with `set_faults`."""

    loss: float = 0.0  # random loss, both directions
    burst_ms: float = 0.0  # periodic bursts of total loss (both directions) ...
    burst_every_s: float = 0.0  # ... starting every this many seconds (0: never)
    delay_ms: float = 0.0  # extra delay of every frame sent
    duplicate: float = 0.0  # send a frame twice
    reorder: float = 0.0  # hold a frame back and send it after the next one
    corrupt: float = 0.0  # flip one byte of a frame sent (its CRC then fails)
    sensor: str | None = None  # stuck | nan | out_of_range
    sensor_actuator: int = 0  # 0 front, 1 rear
    sensor_channel: str = "position"  # position | pressure
    pressure_loss: bool = False  # supply pressure collapses to 10 %
    estop: bool = False
    interlock_open: bool = False

    def update(self, values: dict[str, Any]) -> None:
        names = {f.name for f in dataclasses.fields(self)}
        unknown = set(values) - names - {"burst_now_ms"}
        if unknown:
            raise ValueError(f"unknown faults: {', '.join(sorted(unknown))}")
        for key, value in values.items():
            if key in names:
                setattr(self, key, value)
        if self.sensor is not None and self.sensor not in SENSOR_FAULTS:
            raise ValueError(f"sensor fault must be one of {', '.join(SENSOR_FAULTS)}")


@dataclass
class _Session:
    sid: int
    peer: tuple[str, int]
    started: float
    last_command: float
    gate: lp.SequenceGate = field(default_factory=lp.SequenceGate)
    u: tuple[float, float] = (0.0, 0.0)
    flags: int = 0
    ack: int = 0
    armed: bool = False  # the command watchdog runs from the session's first valid COMMAND
    nonce: int = 0
    watchdog: bool = False  # latched: commands stopped
    limit: bool = False  # latched: hard stroke limit
    seq_out: int = 0


class RigEmulator:
    """A rig on the link. `serve()` runs until `stop()`; thread-safe `set_faults` and `stats`."""

    def __init__(
        self,
        bind: tuple[str, int],
        plant: PlantParams | None = None,
        *,
        watchdog_s: float = DEFAULT_WATCHDOG_S,
        identity: str = "roadlab-rig-emulator",
        hydraulics_on: bool = True,
        stroke_limit_m: float = DEFAULT_STROKE_LIMIT_M,
        faults: Faults | None = None,
        seed: int = 0,
        control: tuple[str, int] | None = None,
        period_s: float = 1e-3,
        hold: bool = True,
        home_m: float | None = None,
    ) -> None:
        self.plant = plant or PlantParams()
        self.watchdog_s = watchdog_s
        self.identity = identity
        self.stroke_limit_m = stroke_limit_m
        self.faults = faults or Faults()
        self.period_s = period_s
        self.hold = hold
        self.home_m = self.plant.stroke_m / 2.0 if home_m is None else home_m
        self._p = self.plant.to_array()
        self._supply_pa = float(self._p[P_PS])
        self._y = equilibrium_state(self.plant)
        self._pfilt = np.array([[self._y[6 * i + 2], self._y[6 * i + 3]] for i in range(2)])
        self._alpha = float(_pressure_alpha(self._p, period_s))
        self._rng = np.random.default_rng(seed)
        self._rand = random.Random(seed)
        self._meas = np.zeros((2, 3))
        self._k = np.zeros((4, Y_SIZE))
        self._ytmp = np.zeros(Y_SIZE)
        self._u = np.zeros(2)
        self._delay = deque([(0.0, 0.0)] * max(self.plant.io_delay_ticks - 1, 0))
        self._hydraulics = hydraulics_on
        self._session: _Session | None = None
        self._stuck: float | None = None
        self._prev_v = np.zeros(2)
        self._prev_zs_v = 0.0
        self._burst_until = -math.inf
        self._next_burst = math.inf
        self._held: bytes | None = None  # a frame held back for reordering
        self._outbox: deque[tuple[float, bytes]] = deque()  # (send at, frame) for delayed frames
        self._sent_log: deque[bytes] = deque(maxlen=200)  # the frames sent last, for replay tests ...
        self._previous_frames: list[bytes] = []  # ... and the last ones of the session before
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.loop = LoopStats(1 << 16, period_s)
        self.counters: dict[str, int] = {
            "cycles": 0,
            "sessions": 0,
            "rejected": 0,
            "commands_applied": 0,
            "corrupt": 0,
            "stale_session": 0,
            "duplicates": 0,
            "reordered": 0,
            "dropped_in": 0,
            "dropped_out": 0,
            "watchdog_nulls": 0,
            "limit_trips": 0,
        }
        self.null_events: list[dict[str, float]] = []  # one per command-watchdog null
        # compile the plant step first (minutes on a cold numba cache): the port opens only when it can answer
        _cycle(self._y.copy(), self._p, self._alpha, self._pfilt.copy(), np.zeros(N_NOISE), self._meas,
               np.zeros(2), 0.0, period_s, self._k, self._ytmp)  # fmt: skip
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.control: socket.socket | None = None
        if control is not None:
            self.control = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.control.bind(control)
            self.control.setblocking(False)
        self._t0 = time.monotonic()

    # ---- control --------------------------------------------------------------------------------
    def stop(self) -> None:
        self._stop.set()

    def set_faults(self, values: dict[str, Any]) -> None:
        with self._lock:
            self.faults.update(values)
            if "burst_now_ms" in values:
                self._burst_until = time.monotonic() + float(values["burst_now_ms"]) / 1e3
            if "burst_every_s" in values or "burst_ms" in values:
                every = self.faults.burst_every_s
                self._next_burst = time.monotonic() + every if every > 0 else math.inf

    def stats(self) -> dict[str, Any]:
        with self._lock:
            s = self._session
            return {
                **self.counters,
                "loop": self.loop.summary(),
                "null_events": self.null_events[-20:],  # the newest (one reply is one datagram)
                "session": None if s is None else f"{s.sid:08x}",
                "valves_null": bool(self._u[0] == 0.0 and self._u[1] == 0.0),
                "hydraulics_on": self._hydraulics_ok(),
                "x_m": [float(self._y[Y_X]), float(self._y[6 + Y_X])],
                "faults": dataclasses.asdict(self.faults),
            }

    def _replay(self, n: int) -> int:
        with self._lock:
            s = self._session
            frames = self._previous_frames + list(self._sent_log)[-n:]
            if s is not None:
                for fr in frames:
                    self._send_now(fr, s.peer)
            self.counters["replayed"] = self.counters.get("replayed", 0) + (len(frames) if s else 0)
            return len(frames)

    def _on_control(self) -> None:
        assert self.control is not None
        while True:
            try:
                data, peer = self.control.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            try:
                request = json.loads(data)
                if "faults" in request:
                    self.set_faults(dict(request["faults"]))
                if "replay" in request:  # send the last N frames again, old sessions' included
                    self._replay(int(request["replay"]))
                reply: dict[str, Any] = {"ok": True, **self.stats()}
            except (ValueError, TypeError, KeyError) as exc:
                reply = {"ok": False, "error": str(exc)}
            self.control.sendto(json.dumps(reply).encode()[:65000], peer)

    # ---- the cycle ------------------------------------------------------------------------------
    def serve(self) -> None:
        """Cycle at 1 kHz until stop(); says BYE to the session on the way out."""
        clock = DeadlineClock(time.monotonic() + self.period_s, self.period_s)
        sockets = [self.sock] + ([self.control] if self.control is not None else [])
        try:
            while not self._stop.is_set():
                while True:  # receive until the cycle's deadline
                    wait = clock.next - time.monotonic()
                    if wait <= 0:
                        break
                    ready, _, _ = select.select(sockets, [], [], wait)
                    if self.sock in ready:
                        self._receive()
                    if self.control is not None and self.control in ready:
                        self._on_control()
                self._receive()  # late after a stall: read what arrived meanwhile before judging the watchdog
                start = time.monotonic()
                late_s = start - clock.next  # behind this cycle's deadline (this host's scheduling)
                skipped = clock.overrun(start)
                self.loop.tick(start, clock.next, skipped)
                with self._lock:
                    self._step(start, late_s)
                clock.advance()
        finally:
            s = self._session
            if s is not None:
                self._send_now(lp.bye_frame(s.sid, s.seq_out + 1, lp.REASON_SHUTDOWN), s.peer)
            self.sock.close()
            if self.control is not None:
                self.control.close()

    def _in_burst(self, now: float) -> bool:
        f = self.faults
        if now >= self._next_burst:
            self._burst_until = now + f.burst_ms / 1e3
            self._next_burst = now + f.burst_every_s if f.burst_every_s > 0 else math.inf
        return now < self._burst_until

    def _receive(self) -> None:
        while True:
            try:
                data, peer = self.sock.recvfrom(2048)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:
                continue
            now = time.monotonic()
            with self._lock:
                if self._in_burst(now) or (self.faults.loss and self._rand.random() < self.faults.loss):
                    self.counters["dropped_in"] += 1
                    continue
                self._on_frame(data, peer, now)

    def _on_frame(self, data: bytes, peer: tuple[str, int], now: float) -> None:
        try:
            header, payload = lp.unpack(data)
        except lp.FrameError:
            self.counters["corrupt"] += 1
            return
        s = self._session
        if header.kind == lp.HELLO:
            self._hello(header, payload, peer, now)
            return
        if s is None or header.session != s.sid or peer != s.peer:
            self.counters["stale_session"] += 1
            return
        if header.kind == lp.BYE:
            self._end_session("bye")
            return
        if header.kind != lp.COMMAND:
            return
        dup, reo = s.gate.duplicates, s.gate.reordered
        if not s.gate.accept(header.seq):
            self.counters["duplicates"] += s.gate.duplicates - dup
            self.counters["reordered"] += s.gate.reordered - reo
            return
        u0, u1, _ack, flags = lp.parse_command(payload)
        if not (math.isfinite(u0) and math.isfinite(u1)):
            u0 = u1 = 0.0  # a PLC never passes a non-finite command to its DAC
        if (
            flags & lp.CMD_HYDRAULICS_ENABLE
            and not s.flags & lp.CMD_HYDRAULICS_ENABLE
            and not self.faults.estop
        ):
            self._hydraulics = True  # rising edge of the enable request
        s.u, s.flags, s.ack, s.last_command, s.armed = (u0, u1), flags, header.seq, now, True

    def _hello(self, header: lp.Header, payload: bytes, peer: tuple[str, int], now: float) -> None:
        try:
            hello = lp.Hello.parse(payload)
        except Exception:  # noqa: BLE001 - a HELLO of another version may have another layout
            hello = lp.Hello(0)
        if header.version != lp.VERSION:
            self._reject(
                hello.nonce,
                lp.REASON_VERSION,
                f"protocol version {header.version} not supported; rig speaks {lp.VERSION}",
                peer,
            )
            return
        if hello.actuators != 2:
            self._reject(
                hello.nonce, lp.REASON_LAYOUT, f"{hello.actuators} actuators asked; this rig has 2", peer
            )
            return
        s = self._session
        if s is not None and s.peer == peer and s.nonce == hello.nonce:  # a repeated HELLO: the same answer
            self._send_now(self._welcome(hello.nonce).frame(s.sid), peer)
            return
        if s is not None and s.peer != peer and not s.watchdog and now - s.last_command < self.watchdog_s:
            self._reject(hello.nonce, lp.REASON_BUSY, "another worker drives this rig", peer)
            return
        if s is not None:
            self._end_session("new session")
        sid = int.from_bytes(os.urandom(4), "little") or 1
        self._session = _Session(sid, peer, now, now, nonce=hello.nonce)
        self.counters["sessions"] += 1
        self._send_now(self._welcome(hello.nonce).frame(sid), peer)
        log.info("session %08x with %s:%s", sid, *peer)

    def _welcome(self, nonce: int) -> lp.Welcome:
        cycle_us, watchdog_ms = int(round(self.period_s * 1e6)), int(round(self.watchdog_s * 1e3))
        return lp.Welcome(nonce, cycle_us, watchdog_ms, 2, lp.N_RESPONSES, self.identity, (1, 2, 3, 4))

    def _reject(self, nonce: int, reason: int, text: str, peer: tuple[str, int]) -> None:
        self.counters["rejected"] += 1
        self._send_now(lp.Reject(nonce, reason, text).frame(), peer)
        log.info("refused a session from %s:%s: %s", *peer, text)

    def _end_session(self, why: str) -> None:
        if self._session is not None:
            log.info("session %08x ended (%s): valves to null", self._session.sid, why)
        self._session = None
        self._previous_frames = list(self._sent_log)[-50:]
        self._sent_log.clear()
        self._u[:] = 0.0
        self._stuck = None

    def _hydraulics_ok(self) -> bool:
        return self._hydraulics and not self.faults.estop and not self.faults.pressure_loss

    def _status(self) -> int:
        s = self._session
        bits = 0
        if self._hydraulics_ok():
            bits |= lp.ST_HYDRAULICS_ON
        if self.faults.estop:
            bits |= lp.ST_ESTOP
        if self.faults.interlock_open:
            bits |= lp.ST_INTERLOCK_OPEN
        if s is not None and s.limit:
            bits |= lp.ST_STROKE_LIMIT
        if s is not None and s.watchdog:
            bits |= lp.ST_COMMAND_WATCHDOG
        if self._valves_enabled():
            bits |= lp.ST_VALVES_ENABLED
        return bits

    def _valves_enabled(self) -> bool:
        s = self._session
        return (
            s is not None
            and bool(s.flags & lp.CMD_VALVES_ENABLE)
            and not (s.watchdog or s.limit)
            and self._hydraulics_ok()
            and not self.faults.interlock_open
        )

    def _standby_hold(self) -> bool:
        """Standby: hold the home position with the PLC's own loop; never after a watchdog or limit null of
        the current session, nor without hydraulics, with an e-stop or an open interlock."""
        s = self._session
        if not self.hold or not self._hydraulics_ok() or self.faults.interlock_open:
            return False
        return s is None or not (s.watchdog or s.limit)

    def _step(self, now: float, late_s: float = 0.0) -> None:
        """One PLC cycle (started late_s after its deadline): the rules, apply the command, sense + send, integrate."""
        self.counters["cycles"] += 1
        f = self.faults
        s = self._session
        if f.estop:
            self._hydraulics = False
        if s is not None and s.armed and not s.watchdog and now - s.last_command > self.watchdog_s:
            s.watchdog = True
            self.counters["watchdog_nulls"] += 1
            self.null_events.append(
                {
                    "t_null_monotonic": now,
                    "last_command_monotonic": s.last_command,
                    "since_last_command_s": now - s.last_command,
                    "cycle_late_s": late_s,  # a PLC's cycle is on time; this process's may start late
                }
            )
            if len(self.null_events) > 5000:
                del self.null_events[:1000]
            log.info(
                "session %08x: no command for %.1f ms: valves to null", s.sid, (now - s.last_command) * 1e3
            )
        x = (self._y[Y_X], self._y[6 + Y_X])
        lo, hi = self.stroke_limit_m, self.plant.stroke_m - self.stroke_limit_m
        if (
            s is not None
            and not s.limit
            and any(xi < lo or xi > hi for xi in x)
            and s.flags & lp.CMD_VALVES_ENABLE
        ):
            s.limit = True
            self.counters["limit_trips"] += 1
            log.info("session %08x: hard stroke limit at x = %.4f / %.4f m: valves to null", s.sid, *x)
        if self._valves_enabled():
            assert s is not None
            cmd = (float(_output(s.u[0], self._p)), float(_output(s.u[1], self._p)))
            self.counters["commands_applied"] += 1
        elif self._standby_hold():
            hold = [min(max(HOLD_GAIN_V_M * (self.home_m - xi), -HOLD_MAX_V), HOLD_MAX_V) for xi in x]
            cmd = (float(_output(hold[0], self._p)), float(_output(hold[1], self._p)))
        else:
            cmd = (0.0, 0.0)
        if self._delay:  # io_delay_ticks > 1: the extra cycles of the rig's I/O
            self._delay.append(cmd)
            cmd = self._delay.popleft()
        self._u[0], self._u[1] = cmd
        self._p[P_PS] = (
            self._supply_pa if self._hydraulics_ok() else (0.1 * self._supply_pa if f.pressure_loss else 0.0)
        )
        y = self._y
        v = np.array([y[Y_V], y[6 + Y_V]])
        noise = self._rng.standard_normal(N_NOISE)
        _cycle(
            y,
            self._p,
            self._alpha,
            self._pfilt,
            noise,
            self._meas,
            self._u,
            self.counters["cycles"] * self.period_s,
            self.period_s,
            self._k,
            self._ytmp,
        )
        if s is not None:
            self._send_measurement(s, now, v)
        self._flush_outbox(now)

    def _send_measurement(self, s: _Session, now: float, v: np.ndarray) -> None:
        m = self._meas
        f = self.faults
        if f.sensor is not None:
            i = f.sensor_actuator
            col = 0 if f.sensor_channel == "position" else 1
            if f.sensor == "nan":
                m[i, col] = math.nan
            elif f.sensor == "out_of_range":
                m[i, col] += 0.5 if col == 0 else 500e5
            elif f.sensor == "stuck":
                if self._stuck is None:
                    self._stuck = float(m[i, col])
                m[i, col] = self._stuck
        else:
            self._stuck = None
        dt = self.period_s
        acc = (v - self._prev_v) / dt
        self._prev_v = v
        zs_v = float(self._y[Y_ZS + 4])
        heave = (zs_v - self._prev_zs_v) / dt
        self._prev_zs_v = zs_v
        s.seq_out += 1
        frame = lp.measurement_frame(
            s.sid, s.seq_out, int((now - self._t0) * 1e6), s.ack, self._status(),
            (float(m[0, 0]), float(m[1, 0])), (float(m[0, 1]), float(m[0, 2]), float(m[1, 1]), float(m[1, 2])),
            float(self._p[P_PS]), (float(acc[0]), float(acc[1]), heave, float(self._y[Y_TH + 4])),
        )  # fmt: skip
        self._send(frame, s.peer, now)

    def _send(self, frame: bytes, peer: tuple[str, int], now: float) -> None:
        f, r = self.faults, self._rand
        if self._in_burst(now) or (f.loss and r.random() < f.loss):
            self.counters["dropped_out"] += 1
            return
        if f.corrupt and r.random() < f.corrupt:
            i = r.randrange(len(frame))
            frame = frame[:i] + bytes([frame[i] ^ 0x5A]) + frame[i + 1 :]
        frames = [frame, frame] if f.duplicate and r.random() < f.duplicate else [frame]
        if f.reorder and self._held is None and r.random() < f.reorder:
            self._held = frame
            return
        if self._held is not None:
            frames.append(self._held)  # the held frame goes out after a newer one
            self._held = None
        for fr in frames:
            if f.delay_ms > 0:
                self._outbox.append((now + f.delay_ms / 1e3, fr))
            else:
                self._send_now(fr, peer)

    def _flush_outbox(self, now: float) -> None:
        s = self._session
        while self._outbox and self._outbox[0][0] <= now:
            _, fr = self._outbox.popleft()
            if s is not None:
                self._send_now(fr, s.peer)

    def _send_now(self, frame: bytes, peer: tuple[str, int]) -> None:
        self._sent_log.append(frame)
        with contextlib.suppress(OSError):  # the worker is gone: the watchdog nulls the valves
            self.sock.sendto(frame, peer)
