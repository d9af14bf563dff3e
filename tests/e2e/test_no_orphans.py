"""A killed test run (or demo) leaves no roadlab process behind: children started with
`exit_with_this_process()` end when their parent dies, even by SIGKILL (roadlab_core.cli)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from tests.e2e.harness import REPO

# a stand-in for pytest or `roadlab demo`: starts a worker (its server unreachable: it retries for ever)
# and a rig emulator, prints their pids, then waits to be killed
_PARENT = """
import os, subprocess, sys, time
from tests.e2e.harness import exit_with_this_process
env = {**os.environ, **(exit_with_this_process() if sys.argv[1] == "watched" else {})}
env["ROADLAB_TOKEN"] = "unused"  # a worker refuses to start without a token; this one never reaches a server
cli = [sys.executable, "-m", "roadlab_core.cli"]
children = [
    subprocess.Popen([*cli, "worker", "--server", "http://127.0.0.1:9", "--rig", "sim", "--no-viser"], env=env,
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
    subprocess.Popen([*cli, "rig-emulator", "--bind", "127.0.0.1:0"], env=env, stdout=subprocess.DEVNULL,
                     stderr=subprocess.DEVNULL),
]
print(" ".join(str(c.pid) for c in children), flush=True)
time.sleep(600)
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie (exited, not yet reaped by init) is gone too
        return f.read().split(")")[-1].split()[0] != "Z"


def _children_after_killing_their_parent(mode: str) -> tuple[list[int], list[int]]:
    parent = subprocess.Popen([sys.executable, "-c", _PARENT, mode], cwd=REPO, stdout=subprocess.PIPE)
    assert parent.stdout is not None
    pids = [int(p) for p in parent.stdout.readline().split()]
    time.sleep(3.0)  # both are up (past their start-up, the worker retrying its registration)
    assert all(_alive(p) for p in pids)
    parent.kill()
    parent.wait()
    deadline = time.monotonic() + 20.0
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    return pids, [p for p in pids if _alive(p)]


def test_a_worker_and_an_emulator_end_when_their_parent_is_killed() -> None:
    _pids, left = _children_after_killing_their_parent("watched")
    assert left == []


def test_without_it_they_would_be_orphans() -> None:
    """The contrast that shows the test above detects orphans (cleaned up here by pid)."""
    pids, left = _children_after_killing_their_parent("unwatched")
    try:
        assert left == pids
    finally:
        for pid in left:
            os.kill(pid, signal.SIGKILL)
