"""`roadlab worker`: run a rig worker that registers a rig, claims runs and executes them.

    roadlab worker --server URL --rig sim|udp://HOST:PORT [--rig-name NAME]
                   [--viser-port 8080] [--viser-host 127.0.0.1] [--no-viser] [--real-time]
                   [--rt-priority N] [--cpu N]

SIGTERM or Ctrl-C: the run in flight fades out, is uploaded as `aborted`, and the worker
exits 0. Simulated runs execute as fast as the simulator allows unless `--real-time`; a udp
rig always runs in real time over the rig link (docs/rig-link.md), its loop thread optionally
pinned to a CPU (`--cpu`) and at SCHED_FIFO priority (`--rt-priority`) where the OS allows.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time
from typing import Any

from roadlab_core.cli import CliError
from roadlab_core.server_token import TOKEN_ENV, add_token_argument, read_token


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--server", required=True, help="base URL of the RoadLab server, e.g. http://127.0.0.1:8000"
    )
    parser.add_argument(
        "--rig", required=True, help="'sim' (in-process simulated rig) or udp://HOST:PORT (physical rig)"
    )
    parser.add_argument(
        "--rig-name", default=None, help="rig to serve (default sim-1 for --rig sim; required for udp)"
    )
    parser.add_argument("--viser-port", type=int, default=8080, help="live view port (default %(default)s)")
    parser.add_argument(
        "--viser-host", default="127.0.0.1", help="live view bind address (default %(default)s)"
    )
    parser.add_argument("--no-viser", action="store_true", help="do not serve the live view")
    parser.add_argument(
        "--real-time",
        action="store_true",
        help="pace simulated runs to the wall clock (default: as fast as possible)",
    )
    parser.add_argument(
        "--max-runs", type=int, default=None, help="exit after this many runs (default: serve forever)"
    )
    parser.add_argument(
        "--chunk-s", type=float, default=0.1, help="simulated time per loop chunk [s] (default 0.1)"
    )
    parser.add_argument(
        "--rt-priority",
        type=int,
        default=None,
        help="udp: SCHED_FIFO priority 1..99 of the loop thread, where allowed",
    )
    parser.add_argument("--cpu", type=int, default=None, help="udp: pin the loop thread to this CPU")
    parser.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    add_token_argument(parser)


def _validate(args: argparse.Namespace) -> tuple[str, str | None, str]:
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from rig_worker.backends.base import parse_rig_url

    if not args.server.startswith(("http://", "https://")):
        raise CliError(f"--server must be an http(s) URL, got {args.server!r}")
    try:
        kind, address = parse_rig_url(args.rig)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    name = args.rig_name or ("sim-1" if kind == "sim" else None)
    if not name:
        raise CliError("--rig-name is required for a udp rig (it must exist on the server)")
    if not 1 <= args.viser_port <= 65535:
        raise CliError(f"--viser-port must be in 1..65535, got {args.viser_port}")
    if args.max_runs is not None and args.max_runs < 1:
        raise CliError("--max-runs must be at least 1")
    if args.rt_priority is not None and not 1 <= args.rt_priority <= 99:
        raise CliError("--rt-priority must be in 1..99")
    if not 0.001 <= args.chunk_s <= 1.0:
        raise CliError("--chunk-s must be between 0.001 and 1 s")
    return kind, address, name


def _backend(kind: str, address: str | None, args: argparse.Namespace) -> Any:
    # only the chosen backend is imported: the simulated one loads the compiled plant, the udp one the link
    if kind == "sim":
        from rig_worker.backends.sim import SimRigBackend

        return SimRigBackend()
    from rig_worker.backends.udp import UdpRigBackend
    from rig_worker.link.timing import RealTimeOptions

    assert address is not None
    return UdpRigBackend(address, RealTimeOptions(cpu=args.cpu, rt_priority=args.rt_priority))


def run(args: argparse.Namespace) -> int:
    kind, address, name = _validate(args)
    logging.basicConfig(
        level=getattr(logging, args.log_level),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    logging.getLogger("httpx").setLevel(logging.WARNING)  # one line per request is noise
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from rig_worker.client import ApiError, WorkerClient
    from rig_worker.worker import Worker, WorkerConfig
    from roadlab_core import __version__

    token = read_token(args.token_file)
    if token is None:
        raise CliError(
            f"no worker token: give --token-file FILE or set {TOKEN_ENV}"
            f" (create one with `roadlab token create --user NAME --rig {name}`)"
        )
    backend = _backend(kind, address, args)
    client = WorkerClient(args.server, token=token)
    worker: Worker | None = None
    stop_reason = ""

    def _on_signal(
        signum: int, _frame: Any
    ) -> None:  # installed first: a stop during warm-up is graceful too
        nonlocal stop_reason
        stop_reason = f"signal {signal.Signals(signum).name}"
        if worker is not None:
            worker.request_stop(stop_reason)
        else:
            client.stop.set()

    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    log = logging.getLogger("roadlab.worker")
    log.info(
        "compiling the closed-loop kernel (numba; cached on disk, so only a machine's first start waits, "
        "about 1-2 min)"
    )
    t0 = time.monotonic()
    backend.warm_up()
    log.info("loop ready in %.1f s; registering rig %r with %s", time.monotonic() - t0, name, args.server)
    if kind == "udp" and args.rt_priority is not None:
        # every other thread of the worker (heartbeat, live view, HTTP) inherits SCHED_FIFO one below the
        # loop thread, set after the warm-up's compile: a thread holding the interpreter lock the loop
        # needs is then never preempted by other processes (priority inversion through the GIL)
        from rig_worker.link.timing import RealTimeOptions, apply_real_time

        apply_real_time(RealTimeOptions(rt_priority=max(1, args.rt_priority - 1)))
    live_view = None
    if not args.no_viser:
        from rig_worker.live_view import LiveView  # viser is imported only when a live view is wanted

        try:
            live_view = LiveView.start(host=args.viser_host, port=args.viser_port)
            live_view.server_url = args.server.rstrip("/")  # replays of stored runs
            live_view.server_token = token
        except OSError as exc:
            client.close()
            raise CliError(f"live view cannot bind {args.viser_host}:{args.viser_port}: {exc}") from None
    config = WorkerConfig(
        rig_name=name,
        rig_kind=kind,
        real_time=args.real_time,
        chunk_s=args.chunk_s,
        max_runs=args.max_runs,
        software_version=f"roadlab {__version__}",
    )
    worker = Worker(config, backend, client, live_view=live_view)
    if stop_reason:
        worker.request_stop(stop_reason)
    if live_view is not None:
        live_view.on_abort = worker.request_abort
    try:
        return worker.run()
    except ApiError as exc:  # e.g. 404 for an unknown udp rig, or this worker unknown after a DB reset
        raise CliError(str(exc)) from None
    finally:
        client.close()
        if live_view is not None:
            live_view.stop()
