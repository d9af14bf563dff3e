"""`roadlab demo`: server + one simulated-rig worker on this machine, with demo data loaded.

This is README's first command. The worker is a child process; both stop together.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import threading

from server.config import get_settings


def add_arguments(parser: argparse.ArgumentParser) -> None:
    settings = get_settings()
    parser.add_argument("--host", default=settings.host, help="bind address (default %(default)s)")
    parser.add_argument("--port", type=int, default=settings.port, help="TCP port (default %(default)s)")
    parser.add_argument("--no-worker", action="store_true", help="do not start the simulated-rig worker")


def _worker_available() -> bool:
    try:
        return importlib.util.find_spec("rig_worker.cli") is not None
    except ModuleNotFoundError:
        return False


def _start_worker(url: str) -> subprocess.Popen[bytes]:
    cmd = [
        sys.executable,
        "-m",
        "server.cli",
        "worker",
        "--server",
        url,
        "--rig",
        "sim",
        "--rig-name",
        "sim-1",
    ]
    return subprocess.Popen(cmd)


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from server.main import create_app
    from server.serve_cli import prepare_database

    prepare_database()
    from server.demo_pipeline import seed_demo_pipeline

    seed_demo_pipeline()

    config = uvicorn.Config(create_app(), host=args.host, port=args.port, log_level="info")
    server = uvicorn.Server(config)
    worker: subprocess.Popen[bytes] | None = None
    if not args.no_worker and _worker_available():
        url = f"http://{'127.0.0.1' if args.host in ('0.0.0.0', '::') else args.host}:{args.port}"

        def _launch_when_up() -> None:
            nonlocal worker
            while not server.started and not server.should_exit:
                threading.Event().wait(0.1)
            if server.started:
                worker = _start_worker(url)

        threading.Thread(target=_launch_when_up, daemon=True).start()
    try:
        server.run()
    finally:
        if worker is not None and worker.poll() is None:
            worker.terminate()  # SIGTERM: the worker fades out and releases its run
            try:
                worker.wait(timeout=15)
            except subprocess.TimeoutExpired:
                worker.kill()
    return 0
