"""Compile the rig loops once (or load them from numba's on-disk cache) before the test processes start.

numba compiles the closed loop, the real-rig loop tick and the emulator's plant cycle on first use
(cache=True: the machine code is then kept beside the source). In a fresh clone the first use takes
a minute or more, and `./scripts/test` would otherwise pay it in several processes at once: both
pytest-xdist workers, and every `roadlab worker` / `roadlab rig-emulator` a test starts before the
cache is written (their warm-up delays the port they open). `scripts/test` runs this module first,
so all of them load the cache. Nothing here is a test: a compile error still fails the tests that
use the loop.

    .venv/bin/python -m tests.compile_loops
"""

from __future__ import annotations

import time

from rig_worker.backends.sim import SimRigBackend
from rig_worker.backends.udp import UdpRigBackend
from rig_worker.emulator import RigEmulator


def main() -> None:
    t0 = time.monotonic()
    SimRigBackend().warm_up()  # the simulated rig's closed-loop kernel (what `roadlab worker --rig sim` runs)
    UdpRigBackend("127.0.0.1:9").warm_up()  # the real-rig loop tick (no socket: a dry tick)
    emulator = RigEmulator(("127.0.0.1", 0))  # compiles the plant cycle before it binds
    emulator.sock.close()
    print(f"rig loops compiled or loaded from the cache in {time.monotonic() - t0:.1f} s", flush=True)


if __name__ == "__main__":
    main()
