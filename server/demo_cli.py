"""`roadlab demo`: server + two simulated-rig workers on this machine, with demo data loaded.

This is README's first command. `sim-1` runs as fast as it can; `sim-live` paces one run to real
time and serves the live view. The workers are child processes; all stop together. With
`--with-rig-emulator` the demo also plays a physical rig: a `roadlab rig-emulator` on
127.0.0.1:9870 (`--rig-emulator-bind`; docs/rig-link.md), the udp rig `bench-emulated` pointing at
it, and a third worker driving it over the UDP rig link (live view on --viser-port + 1). The
emulator and that worker's loop ask for SCHED_FIFO (`--rt-priority 10`; granted where the OS
allows, else normal priority with a warning): the fast worker keeps a core busy, and a 1 kHz
link loop starved for 20 ms is a rig watchdog trip. Every child ends with the demo, even when the
demo is killed (ROADLAB_EXIT_WITH_PARENT, roadlab_core/cli.py).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import threading

from roadlab_core.cli import EXIT_WITH_PARENT
from server.config import get_settings

EMULATOR_LINK = "127.0.0.1:9870"
EMULATED_RIG = "bench-emulated"
DEMO_ADMIN = "demo-admin"
PASSWORD_FILE = "demo-admin-password.txt"  # in the data dir, readable by its owner only
DEMO_WORKER_TOKEN = "demo worker"  # name of the worker tokens the demo makes (older ones are revoked)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    settings = get_settings()
    parser.add_argument("--host", default=settings.host, help="bind address (default %(default)s)")
    parser.add_argument("--port", type=int, default=settings.port, help="TCP port (default %(default)s)")
    parser.add_argument("--no-worker", action="store_true", help="do not start the simulated-rig workers")
    parser.add_argument(
        "--viser-port",
        type=int,
        default=8080,
        help="live view port of the real-time demo worker (rig sim-live; default %(default)s)",
    )
    parser.add_argument(
        "--with-rig-emulator",
        action="store_true",
        help=f"also start a rig emulator and a worker driving it as the udp rig {EMULATED_RIG}",
    )
    parser.add_argument(
        "--rig-emulator-bind",
        default=EMULATOR_LINK,
        metavar="HOST:PORT",
        help="UDP address of the demo's rig emulator (default %(default)s)",
    )


def _worker_available() -> bool:
    try:
        return importlib.util.find_spec("rig_worker.cli") is not None
    except ModuleNotFoundError:
        return False


def demo_admin() -> tuple[str, str | None]:
    """The demo's admin (created with a random password on the first start, never a default one)
    and its password from the data dir (None when the file was removed: the password was changed)."""
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    import secrets

    from server.auth import repository, service
    from server.auth.schemas import UserCreate
    from server.db import new_session

    path = get_settings().data_dir / PASSWORD_FILE
    with new_session() as session:
        if repository.user_by_name(session, DEMO_ADMIN) is None:
            password = secrets.token_urlsafe(12)
            body = UserCreate.model_validate({"name": DEMO_ADMIN, "role": "admin", "password": password})
            service.create_user(session, body, by="roadlab demo")
            session.commit()
            path.touch(mode=0o600)
            path.write_text(password + "\n", encoding="utf-8")
    try:
        return DEMO_ADMIN, path.read_text(encoding="utf-8").strip()
    except OSError:
        return DEMO_ADMIN, None


def worker_token(rig_name: str) -> str:
    """A fresh worker token for the demo worker of `rig_name`; the demo's older ones for it are revoked."""
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from server.auth import repository, service
    from server.db import new_session

    with new_session() as session:
        tokens, _ = repository.list_tokens(session, 0, 10_000)
        for old in tokens:
            if old.name == DEMO_WORKER_TOKEN and old.rig_name == rig_name and old.revoked_at is None:
                service.revoke_token(session, old.id)
        _, secret = service.create_token(session, user_name=DEMO_ADMIN, rig=rig_name, name=DEMO_WORKER_TOKEN)
        session.commit()
    return secret


def _child(
    argv: list[str], env_extra: dict[str, str] | None = None, stdout: int | None = None
) -> subprocess.Popen[bytes]:
    """A `roadlab ...` child that ends with this process (SIGTERM when it dies, even by SIGKILL)."""
    env = {**os.environ, EXIT_WITH_PARENT: str(os.getpid()), **(env_extra or {})}
    return subprocess.Popen([sys.executable, "-m", "roadlab_core.cli", *argv], env=env, stdout=stdout)


def _start_worker(url: str, rig_name: str, *extra: str) -> subprocess.Popen[bytes]:
    token = {"ROADLAB_TOKEN": worker_token(rig_name)}  # in the environment, never on the command line
    return _child(["worker", "--server", url, "--rig", "sim", "--rig-name", rig_name, *extra], token)


def _ensure_emulated_rig(link: str) -> None:
    """The udp rig record, created once and pointed at `link` (in the database: the demo owns it)."""
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from server.db import new_session
    from server.rigs import service as rigs
    from server.rigs.schemas import RigCreate, RigUpdate

    with new_session() as session:
        rig = rigs.rig_by_name(session, EMULATED_RIG)
        if rig is None:
            body = {"name": EMULATED_RIG, "kind": "udp", "link_address": link,
                    "description": "roadlab rig-emulator playing a physical rig over the UDP rig link (demo)"}  # fmt: skip
            rigs.create_rig(session, RigCreate.model_validate(body))
        elif rig.link_address != link:
            rigs.update_rig(session, rig.id, RigUpdate.model_validate({"link_address": link}))
        session.commit()


def _wait_until_listening(emulator: subprocess.Popen[bytes]) -> bool:
    """True once the emulator printed its `{"rig_link": ...}` line: it answers handshakes from then on.

    Its first start compiles the plant (minutes on a cold numba cache); a worker started before would
    send its handshake into the silence and refuse its first run. The emulator's later output is
    passed on to this process's stdout, so the pipe never fills."""
    assert emulator.stdout is not None
    line = emulator.stdout.readline()  # b"" when it ended first

    def _pass_on() -> None:
        for rest in emulator.stdout:  # type: ignore[union-attr]
            sys.stdout.buffer.write(rest)
            sys.stdout.flush()

    threading.Thread(target=_pass_on, daemon=True).start()
    sys.stdout.buffer.write(line)
    sys.stdout.flush()
    return line.startswith(b'{"rig_link"')


def _start_emulated_rig(url: str, viser_port: int, link: str) -> list[subprocess.Popen[bytes]]:
    """The emulator, the udp rig record (created once, pointed at `link`) and, once the emulator
    listens, a worker attached to it."""
    emulator = _child(
        ["rig-emulator", "--bind", link, "--identity", EMULATED_RIG, "--rt-priority", "10"],
        stdout=subprocess.PIPE,
    )
    _ensure_emulated_rig(link)
    if not _wait_until_listening(emulator):
        print(f"roadlab demo: the rig emulator did not start on {link} (see its message above); "
              "the udp rig gets no worker", file=sys.stderr, flush=True)  # fmt: skip
        return [emulator]
    udp = ("--rig", f"udp://{link}", "--viser-port", str(viser_port), "--rt-priority", "10")
    return [emulator, _start_worker(url, EMULATED_RIG, *udp)]


def run(args: argparse.Namespace) -> int:
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    import uvicorn

    from server.main import create_app
    from server.serve_cli import prepare_database

    if not 1 <= args.viser_port <= 65535:
        raise SystemExit(f"--viser-port must be in 1..65535, got {args.viser_port}")
    os.environ["ROADLAB_LIVE_VIEW_PORT"] = str(args.viser_port)  # the run pages link to it
    get_settings.cache_clear()
    prepare_database()
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from server.demo_pipeline import DEMO_RIG, LIVE_RIG, seed_demo_pipeline

    seed_demo_pipeline()
    admin, password = demo_admin()
    shown = f"{'127.0.0.1' if args.host in ('0.0.0.0', '::') else args.host}:{args.port}"
    print(
        f"\nRoadLab demo: sign in at http://{shown}/login.html as {admin}, password "
        + (
            f"{password}\n  (also in {get_settings().data_dir / PASSWORD_FILE})"
            if password
            else "as you set it"
        )
        + "\n  more users: roadlab user add NAME --role viewer|engineer|operator|admin\n",
        flush=True,
    )

    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from server.http_limits import uvicorn_options

    config = uvicorn.Config(
        create_app(), host=args.host, port=args.port, log_level="info", **uvicorn_options(get_settings())
    )
    server = uvicorn.Server(config)
    workers: list[subprocess.Popen[bytes]] = []
    if not args.no_worker and _worker_available():
        url = f"http://{'127.0.0.1' if args.host in ('0.0.0.0', '::') else args.host}:{args.port}"

        def _launch_when_up() -> None:
            while not server.started and not server.should_exit:
                threading.Event().wait(0.1)
            if server.started:
                # sim-1 runs the demo campaign as fast as it can; sim-live paces its run to the
                # wall clock and serves the live 3D view, so a newcomer can watch and abort it
                workers.append(_start_worker(url, DEMO_RIG, "--no-viser"))
                workers.append(
                    _start_worker(url, LIVE_RIG, "--real-time", "--viser-port", str(args.viser_port))
                )
                if args.with_rig_emulator:
                    workers.extend(_start_emulated_rig(url, args.viser_port + 1, args.rig_emulator_bind))
            # Linux signals a child whose parent THREAD ends (PR_SET_PDEATHSIG): this one lives as long
            # as the server, so the children end with the demo, not with this thread
            while not server.should_exit:
                threading.Event().wait(0.2)

        threading.Thread(target=_launch_when_up, daemon=True).start()
    try:
        server.run()
    finally:
        for worker in workers:
            if worker.poll() is None:
                worker.terminate()  # SIGTERM: a worker fades out and releases its run; the emulator says BYE
        for worker in workers:
            try:
                worker.wait(timeout=15)
            except subprocess.TimeoutExpired:
                worker.kill()
    return 0
