"""Process-level test harness: a real `roadlab serve` process on a temp SQLite file and real
`roadlab worker` processes, plus small API helpers. Used by tests/e2e and benchmarks/throughput.py."""

from __future__ import annotations

import io
import os
import secrets
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from roadlab_core.cli import EXIT_WITH_PARENT

REPO = Path(__file__).resolve().parent.parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(predicate: Callable[[], Any], timeout_s: float, what: str, interval_s: float = 0.1) -> Any:
    """Poll until predicate() is truthy; returns its value; AssertionError naming `what` on timeout."""
    deadline = time.monotonic() + timeout_s
    last: Any = None
    while time.monotonic() < deadline:
        try:
            last = predicate()
        except httpx.TransportError as exc:
            last = exc
        else:
            if last:
                return last
        time.sleep(interval_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what} (last: {last!r})")


def exit_with_this_process() -> dict[str, str]:
    """Environment for a `roadlab ...` child that ends when this process dies (roadlab_core.cli), even by
    SIGKILL: no server, worker or emulator outlives a killed test run. Start the child from the main thread
    (Linux sends the signal when the thread that started the child ends)."""
    return {EXIT_WITH_PARENT: str(os.getpid())}


@dataclass
class ServerProcess:
    """`roadlab serve` on 127.0.0.1:<port> with its own SQLite file; restartable on the same port and file."""

    workdir: Path
    lease_seconds: float = 4.0
    env_extra: dict[str, str] = field(default_factory=dict)
    port: int = field(default_factory=free_port)
    proc: subprocess.Popen[bytes] | None = None
    starts: int = 0
    admin_name: str = "e2e-admin"
    admin_password: str = field(default_factory=lambda: secrets.token_urlsafe(12))
    admin_token: str | None = None  # made with the CLI before the first start
    worker_tokens: dict[str, str] = field(default_factory=dict)  # rig name -> worker token

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def env(self) -> dict[str, str]:
        env = dict(os.environ)
        env.update(
            {
                "ROADLAB_DATA_DIR": str(self.workdir),
                "ROADLAB_DATABASE_URL": f"sqlite:///{self.workdir / 'roadlab-e2e.sqlite3'}",
                "ROADLAB_DEMO_DATA": "false",
                "ROADLAB_LEASE_SECONDS": str(self.lease_seconds),
                "ROADLAB_HEARTBEAT_INTERVAL_S": str(min(1.0, self.lease_seconds / 5.0)),
                "ROADLAB_REAPER_INTERVAL_S": "0.25",
                "ROADLAB_RETRY_BACKOFF_S": "0.5",
                "PYTHONUNBUFFERED": "1",
                **exit_with_this_process(),
            }
        )
        env.update(self.env_extra)
        return env

    def cli(self, *args: str, stdin: str | None = None) -> str:
        """Run `roadlab ARGS` against this server's database; its stdout (AssertionError on failure)."""
        done = subprocess.run(
            [sys.executable, "-m", "roadlab_core.cli", *args],
            cwd=REPO,
            env=self.env(),
            input=stdin,
            capture_output=True,
            text=True,
            timeout=120,
        )
        if done.returncode != 0:
            raise AssertionError(f"roadlab {' '.join(args)}: exit {done.returncode}: {done.stderr[-2000:]}")
        return done.stdout

    def create_admin(self) -> str:
        """The first admin, as a lab would make it (`roadlab user add --password-stdin`), and its API token."""
        if self.admin_token is None:
            self.workdir.mkdir(parents=True, exist_ok=True)
            self.cli(
                "user",
                "add",
                self.admin_name,
                "--role",
                "admin",
                "--password-stdin",
                stdin=self.admin_password + "\n",
            )
            self.admin_token = self.token("--user", self.admin_name, "--name", "e2e harness")
        return self.admin_token

    def token(self, *args: str) -> str:
        """`roadlab token create ARGS`: the token, alone on its line."""
        out = self.cli("token", "create", *args).splitlines()
        assert len(out) == 1 and out[0].startswith("rl_"), out
        return out[0]

    def worker_token(self, rig_name: str) -> str:
        """A worker token bound to `rig_name` (`roadlab token create --rig`), one per rig."""
        if rig_name not in self.worker_tokens:
            self.create_admin()
            self.worker_tokens[rig_name] = self.token("--user", self.admin_name, "--rig", rig_name)
        return self.worker_tokens[rig_name]

    def api(self) -> Api:
        return Api(self.url, token=self.create_admin())

    def start(self, timeout_s: float = 60.0) -> None:
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.create_admin()
        self.starts += 1
        log = open(self.workdir / f"server-{self.starts}.log", "wb")  # noqa: SIM115 (owned by the process)
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "roadlab_core.cli",
                "serve",
                "--host",
                "127.0.0.1",
                "--port",
                str(self.port),
            ],
            cwd=REPO,
            env=self.env(),
            stdout=log,
            stderr=subprocess.STDOUT,
        )

        def up() -> bool:
            assert self.proc is not None
            if self.proc.poll() is not None:
                raise AssertionError(f"server exited with {self.proc.returncode}: {self.log_tail()}")
            return httpx.get(f"{self.url}/api/health", timeout=1.0).status_code == 200

        try:
            wait_for(up, timeout_s, "the server to answer /api/health")
        except BaseException:
            self.stop(signal.SIGKILL)  # a server that did not come up in time is not left running
            raise

    def stop(self, sig: int = signal.SIGTERM) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def log_tail(self, n: int = 3000) -> str:
        path = self.workdir / f"server-{self.starts}.log"
        return path.read_text(errors="replace")[-n:] if path.exists() else ""


@dataclass
class WorkerProcess:
    proc: subprocess.Popen[bytes]
    log_path: Path

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)

    def wait(self, timeout_s: float) -> int:
        return self.proc.wait(timeout=timeout_s)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def start_worker(
    server: ServerProcess,
    rig_name: str,
    *extra: str,
    tag: str = "",
    env_extra: dict[str, str] | None = None,
    viser_port: int | None = None,
) -> WorkerProcess:
    log_path = server.workdir / f"worker-{rig_name}{tag}-{time.monotonic_ns()}.log"
    log = open(log_path, "wb")  # noqa: SIM115 (owned by the process)
    env = server.env()
    env["ROADLAB_TOKEN"] = server.worker_token(rig_name)  # from the environment, never an argument
    env.update(env_extra or {})
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "roadlab_core.cli",
            "worker",
            "--server",
            server.url,
            "--rig",
            "sim",
            "--rig-name",
            rig_name,
            *(("--viser-port", str(viser_port)) if viser_port else ("--no-viser",)),
            *extra,
        ],
        cwd=REPO,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    return WorkerProcess(proc, log_path)


# ---- API helpers --------------------------------------------------------------------------------
class Api:
    """Thin JSON helpers over httpx for the tests (raise with the server's detail on errors)."""

    def __init__(self, base_url: str, token: str | None = None) -> None:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.http = httpx.Client(base_url=base_url, timeout=30.0, headers=headers)

    def _check(self, resp: httpx.Response) -> Any:
        if resp.status_code >= 400:
            raise AssertionError(
                f"{resp.request.method} {resp.request.url}: {resp.status_code} {resp.text[:800]}"
            )
        return resp.json() if resp.content else None

    def get(self, path: str, **kw: Any) -> Any:
        return self._check(self.http.get(path, **kw))

    def post(self, path: str, json: Any = None, **kw: Any) -> Any:
        return self._check(self.http.post(path, json=json, **kw))

    def close(self) -> None:
        self.http.close()

    def run(self, run_id: int) -> dict[str, Any]:
        return self.get(f"/api/runs/{run_id}")

    def wait_run(self, run_id: int, states: set[str], timeout_s: float) -> dict[str, Any]:
        return wait_for(
            lambda: (r := self.run(run_id))["state"] in states and r,
            timeout_s,
            f"run {run_id} in {sorted(states)}",
        )


def reference_csv(
    duration_s: float = 3.0, amp_m: float = 0.01, f_hz: float = 1.5, delay_s: float = 0.1
) -> bytes:
    """A smooth two-actuator displacement reference (t, x_front, x_rear) in m with built-in rest ends."""
    t = np.arange(int(duration_s * 1000) + 1) / 1000.0
    env = np.sin(np.pi * t / duration_s) ** 4
    xf = amp_m * env * np.sin(2 * np.pi * f_hz * t)
    xr = (
        amp_m
        * np.sin(np.pi * np.clip(t - delay_s, 0, None) / duration_s) ** 4
        * np.sin(2 * np.pi * f_hz * (t - delay_s))
    )
    xr[t < delay_s] = 0.0
    buf = io.StringIO()
    buf.write("t,x_front,x_rear\n")
    for row in zip(t, xf, xr, strict=True):
        buf.write(f"{row[0]:.6f},{row[1]:.9f},{row[2]:.9f}\n")
    return buf.getvalue().encode()
