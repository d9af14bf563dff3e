"""Helpers of the rig-link tests and benchmark: a `roadlab rig-emulator` process with its control socket."""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from roadlab_core.wire.reference_samples import ReferenceSamples
from tests.e2e.harness import REPO, exit_with_this_process, free_port

MID_STROKE_M = 0.0625  # the emulator's default plant: 125 mm stroke
RT_PRIORITY = "10"  # SCHED_FIFO for the emulator and the worker's loop thread where allowed (2 shared cores)
# ... and for the kill test's commanders one below: the emulator plays a PLC, which has a CPU of its own
COMMANDER_RT_PRIORITY = "9"


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Emulator:
    proc: subprocess.Popen[bytes]
    address: str
    control_address: tuple[str, int]

    def control(self, request: dict[str, Any], timeout_s: float = 2.0) -> dict[str, Any]:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.settimeout(timeout_s)
            s.sendto(json.dumps(request).encode(), self.control_address)
            reply: dict[str, Any] = json.loads(s.recv(65536))
        if not reply.get("ok"):
            raise AssertionError(f"emulator refused {request}: {reply}")
        return reply

    def stats(self) -> dict[str, Any]:
        return self.control({})

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.kill()


def start_emulator(*extra: str, rt_priority: str | None = RT_PRIORITY) -> Emulator:
    port, control = free_udp_port(), free_udp_port()
    argv = [sys.executable, "-m", "roadlab_core.cli", "rig-emulator", "--bind", f"127.0.0.1:{port}"]
    argv += ["--control", f"127.0.0.1:{control}", "--log-level", "WARNING", *extra]
    if rt_priority:
        argv += ["--rt-priority", rt_priority]
    proc = subprocess.Popen(
        argv, cwd=REPO, stdout=subprocess.PIPE, env={**os.environ, **exit_with_this_process()}
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if not line:
        raise AssertionError(f"rig-emulator exited with {proc.wait()}")
    info = json.loads(line)
    emulator = Emulator(proc, info["rig_link"], ("127.0.0.1", control))
    deadline = time.monotonic() + 10
    while True:  # the control socket answers once the cycle runs
        try:
            emulator.stats()
            return emulator
        except (TimeoutError, ConnectionRefusedError):
            if time.monotonic() > deadline:
                raise


class Commanders:
    """A zygote process that forks rig-link commanders (tests/e2e/link_commander.py) on demand."""

    def __init__(self, address: str, rt_priority: str | None = COMMANDER_RT_PRIORITY) -> None:
        host, port = address.split(":")
        argv = [sys.executable, "-m", "tests.e2e.link_commander", "--zygote", host, port]
        if rt_priority:  # SCHED_FIFO where allowed, as a worker's loop with --rt-priority
            argv += ["--rt-priority", rt_priority]
        self.proc = subprocess.Popen(argv, cwd=REPO, stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self._in, self._out = self.proc.stdin, self.proc.stdout
        if not self._out.readline().startswith(b"ready"):
            raise AssertionError("the commander zygote did not start")
        self.pids: list[int] = []
        self.sessions: list[str] = []  # the session id each commander was given (hex)

    def start(self, u_v: float) -> int:
        """The pid of a new commander that drives both valves to u_v [V] (once it prints `driving`)."""
        self._in.write(f"{u_v}\n".encode())
        self._in.flush()
        line = self._out.readline()
        if not line.startswith(b"driving"):
            raise AssertionError(f"commander: {line!r}")
        pid = int(line.split()[1])
        self.pids.append(pid)
        self.sessions.append(line.split()[2].decode())
        return pid

    def close(self) -> None:
        for pid in self.pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        self.proc.kill()
        self.proc.wait()


def kill_a_driving_worker(
    emulator: Emulator, commanders: Commanders, u_v: float, rng: random.Random, attempts: int = 5
) -> dict[str, float]:
    """Start a commander, let the rig follow it, SIGKILL it after 0-30 ms; the rig's null event, timed.

    The commander drives both valves at |u_v| [V] towards mid-stroke (from where the rig reports its
    pistons), so a thousand kills never walk them into the rig's hard stroke limit.

    Returns since_kill_s (kill -> valves at null), since_last_command_s (the rig's own measure),
    cycle_late_s (how late the emulator's nulling cycle started: this host's scheduling, not its rule) and
    `stalled`: commanders the rig's watchdog nulled BEFORE their kill (a live commander that stalled
    longer than the watchdog on this shared machine: the watchdog's job too, but not a kill to time),
    each replaced by a new one, at most `attempts` in all."""
    for stalled in range(attempts):
        event = _kill_one(emulator, commanders, u_v, rng)
        if event is not None:
            return {**event, "stalled": stalled}
    raise AssertionError(f"{attempts} commanders in a row stalled past the rig's watchdog before their kill")


def _kill_one(
    emulator: Emulator, commanders: Commanders, u_v: float, rng: random.Random
) -> dict[str, float] | None:
    stats = emulator.stats()
    nulls0 = stats["watchdog_nulls"]
    pid = commanders.start(abs(u_v) if sum(stats["x_m"]) / 2 < MID_STROKE_M else -abs(u_v))
    t_open = time.monotonic() + 0.5
    while (stats := emulator.stats())["valves_null"] and time.monotonic() < t_open:
        time.sleep(0.001)  # the rig follows the commands: the valves are open
    if stats["valves_null"]:
        if stats["session"] == commanders.sessions[-1] and stats["watchdog_nulls"] > nulls0:
            os.kill(pid, signal.SIGKILL)  # its session's watchdog fired while it lived: it stalled
            return None
        raise AssertionError(
            f"the rig never followed commander {pid} (session {commanders.sessions[-1]}): {stats}"
        )
    before = stats["watchdog_nulls"]
    time.sleep(rng.uniform(0.0, 0.03))
    os.kill(pid, signal.SIGKILL)
    killed = time.monotonic()
    deadline = killed + 1.0
    while (stats := emulator.stats())["watchdog_nulls"] == before and time.monotonic() < deadline:
        time.sleep(0.001)
    if stats["watchdog_nulls"] != before + 1 or not stats["valves_null"]:
        raise AssertionError(f"no valve null after the kill: {stats}")
    event = stats["null_events"][-1]
    if event["t_null_monotonic"] < killed:
        return None  # nulled before the kill: it stalled (the same clock: CLOCK_MONOTONIC of this machine)
    return {
        "since_kill_s": event["t_null_monotonic"] - killed,
        "since_last_command_s": event["since_last_command_s"],
        "cycle_late_s": event["cycle_late_s"],  # how late the emulator's nulling cycle started
    }


def sine_reference(
    duration_s: float = 4.0, amp_m: float = 0.005, f_hz: float = 2.0, mid_m: float = 0.0625
) -> ReferenceSamples:
    """A smooth two-actuator reference around mid-stroke with 0.5 s fades, sampled at 1 kHz, and its derivatives."""
    n = int(round(duration_s * 1000)) + 1
    t = np.arange(n) / 1000.0
    fade = np.clip(t / 0.5, 0, 1) * np.clip((t[-1] - t) / 0.5, 0, 1)
    env = fade**3 * (10 - 15 * fade + 6 * fade**2)  # smoothstep: zero slope at the ends
    w = 2 * np.pi * f_hz
    x = mid_m + amp_m * env[:, None] * np.stack([np.sin(w * t), np.sin(w * t - 0.6)], axis=1)
    v = np.gradient(x, t, axis=0)
    a = np.gradient(v, t, axis=0)
    j = np.gradient(a, t, axis=0)
    return ReferenceSamples(t, x, v, a, j)


__all__ = [
    "Commanders",
    "Emulator",
    "free_port",
    "free_udp_port",
    "kill_a_driving_worker",
    "sine_reference",
    "start_emulator",
]
