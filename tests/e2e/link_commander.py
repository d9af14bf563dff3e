"""A minimal rig-link commander (stdlib + the protocol module only): what the rig sees of a worker driving it.

    python -m tests.e2e.link_commander HOST PORT U_V      # one commander
    python -m tests.e2e.link_commander --zygote HOST PORT [--rt-priority N]  # forks one per line "U_V" on stdin

A commander handshakes, prints `driving <pid> <session>` and then commands both valves to U_V
with valves enabled every millisecond until it is killed. The zygote forks commanders (a fork
takes ~1 ms, a fresh interpreter ~50 ms), so the watchdog kill test can kill 50 of them in a
few seconds and the benchmark 1000; a rig refusing a new session as busy (the killed one's
commands are still fresh) is asked again every 2 ms.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import socket
import sys
import time

from rig_worker.link import protocol as lp


def drive(host: str, port: int, u: float) -> int:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.connect((host, port))
    sock.settimeout(0.002)
    nonce = int.from_bytes(os.urandom(4), "little") or 1
    deadline = time.monotonic() + 2.0
    session = None
    while session is None:
        if time.monotonic() > deadline:
            print("no session", flush=True)
            return 1
        sock.send(lp.Hello(nonce).frame())
        try:
            header, payload = lp.unpack(sock.recv(2048))
        except (TimeoutError, lp.FrameError, ConnectionRefusedError):
            continue
        if header.kind == lp.WELCOME and lp.Welcome.parse(payload).nonce == nonce:
            session = header.session
        elif header.kind == lp.REJECT:
            nonce = int.from_bytes(os.urandom(4), "little") or 1  # busy: ask again
    sock.setblocking(False)
    flags = lp.CMD_HYDRAULICS_ENABLE | lp.CMD_VALVES_ENABLE
    seq = 0
    next_t = time.monotonic()
    while True:
        seq += 1
        sock.send(lp.command_frame(session, seq, u, u, 0, flags))
        if seq == 5:
            print(f"driving {os.getpid()} {session:08x}", flush=True)
        try:
            while True:
                sock.recv(2048)
        except (BlockingIOError, ConnectionRefusedError):
            pass
        next_t += 1e-3
        wait = next_t - time.monotonic()
        if wait > 0:
            time.sleep(wait)


def _die_with_parent() -> None:
    """SIGKILL when the parent dies (Linux PR_SET_PDEATHSIG): no commander outlives a killed test run."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6").prctl(1, int(signal.SIGKILL), 0, 0, 0)


def zygote(host: str, port: int, rt_priority: int | None = None) -> int:
    signal.signal(signal.SIGCHLD, signal.SIG_IGN)  # killed children are reaped by the kernel
    _die_with_parent()
    if rt_priority is not None:  # the commanders inherit it: a worker's loop runs at SCHED_FIFO too
        with contextlib.suppress(OSError):  # not allowed here: normal priority (stalls are likelier)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt_priority))
    print("ready", flush=True)
    for line in sys.stdin:
        if os.fork() == 0:
            _die_with_parent()
            os._exit(drive(host, port, float(line)))
    return 0


def main() -> int:
    if sys.argv[1] == "--zygote":
        rt = int(sys.argv[5]) if len(sys.argv) > 5 and sys.argv[4] == "--rt-priority" else None
        return zygote(sys.argv[2], int(sys.argv[3]), rt)
    return drive(sys.argv[1], int(sys.argv[2]), float(sys.argv[3]))


if __name__ == "__main__":
    raise SystemExit(main())
