"""`roadlab rig-emulator`: play a physical rig on the UDP rig link from the simulated plant, in real time.

    roadlab rig-emulator --bind 127.0.0.1:PORT [--plant KEY=VALUE ...] [--watchdog-ms 20]
                         [--control 127.0.0.1:PORT] [--loss P] [--burst-ms MS --burst-every-s S]
                         [--delay-ms MS] [--duplicate P] [--reorder P] [--corrupt P]
                         [--sensor-fault stuck|nan|out_of_range --sensor-actuator front|rear
                          --sensor-channel position|pressure] [--pressure-loss] [--estop]

`--plant` takes the same keys, units and ranges as a simulated rig's `plant` over the API
(roadlab_core/rig_description.py). The control socket takes JSON datagrams
(`{"faults": {"estop": true}}`, `{}` for the stats) and answers with the emulator's counters;
docs/rig-link.md describes both. SIGTERM/Ctrl-C: BYE to the worker, valves to null, exit 0.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
from typing import Any

from roadlab_core.cli import CliError
from roadlab_core.rig_description import PLANT_PARAMETERS, plant_problems


def _host_port(value: str, what: str) -> tuple[str, int]:
    host, sep, port = value.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise CliError(f"{what} must be HOST:PORT, got {value!r}")
    return host, int(port)


def parse_plant(items: list[str]) -> dict[str, Any]:
    """KEY=VALUE pairs -> a plant dict with the rig description's kinds; CliError names a bad one."""
    plant: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep:
            raise CliError(f"--plant takes KEY=VALUE, got {item!r}")
        spec = PLANT_PARAMETERS.get(key)
        value: Any = raw
        if spec is not None:
            try:
                if spec.kind == "bool":
                    if raw.lower() not in ("true", "false", "1", "0"):
                        raise ValueError(raw)
                    value = raw.lower() in ("true", "1")
                elif spec.kind == "int":
                    value = int(raw)
                else:
                    value = float(raw)
            except ValueError:
                kind = {"bool": "true or false", "int": "an integer", "float": "a number"}[spec.kind]
                raise CliError(f"--plant {key}: must be {kind}, got {raw!r}") from None
        plant[key] = value
    problems = plant_problems(plant)
    if problems:
        raise CliError("--plant " + "; ".join(problems))
    return plant


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bind", required=True, help="HOST:PORT of the rig link, e.g. 127.0.0.1:9870")
    parser.add_argument("--plant", action="append", default=[], metavar="KEY=VALUE", help="a plant parameter")
    parser.add_argument(
        "--watchdog-ms", type=float, default=20.0, help="valves to null after this long without commands"
    )
    parser.add_argument(
        "--stroke-limit-mm", type=float, default=1.0, help="hard limits this far inside each end"
    )
    parser.add_argument(
        "--hold", choices=("on", "off"), default="on", help="standby: hold mid-stroke with the PLC's own loop"
    )
    parser.add_argument(
        "--identity", default="roadlab-rig-emulator", help="rig identity sent in the handshake"
    )
    parser.add_argument("--hydraulics", choices=("on", "off"), default="on", help="hydraulics at start")
    parser.add_argument(
        "--control", default=None, metavar="HOST:PORT", help="JSON control socket (faults, stats)"
    )
    parser.add_argument(
        "--rt-priority", type=int, default=None, help="SCHED_FIFO priority 1..99 where allowed"
    )
    parser.add_argument("--cpu", type=int, default=None, help="pin the emulator to this CPU")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sensor noise and the fault draws")
    group = parser.add_argument_group("fault injection")
    group.add_argument("--loss", type=float, default=0.0, help="random frame loss, both directions [0..1]")
    group.add_argument(
        "--burst-ms", type=float, default=0.0, help="length of periodic total-loss bursts [ms]"
    )
    group.add_argument("--burst-every-s", type=float, default=0.0, help="a burst starts this often [s]")
    group.add_argument("--delay-ms", type=float, default=0.0, help="extra delay of every frame sent [ms]")
    group.add_argument("--duplicate", type=float, default=0.0, help="probability a frame is sent twice")
    group.add_argument(
        "--reorder", type=float, default=0.0, help="probability a frame is sent after the next"
    )
    group.add_argument("--corrupt", type=float, default=0.0, help="probability a byte of a frame is flipped")
    group.add_argument("--sensor-fault", choices=("stuck", "nan", "out_of_range"), default=None)
    group.add_argument("--sensor-actuator", choices=("front", "rear"), default="front")
    group.add_argument("--sensor-channel", choices=("position", "pressure"), default="position")
    group.add_argument(
        "--pressure-loss", action="store_true", help="supply pressure collapses (hydraulics lost)"
    )
    group.add_argument("--estop", action="store_true", help="start with the e-stop pressed")
    group.add_argument("--interlock-open", action="store_true", help="start with a guard interlock open")
    parser.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))


def _check(args: argparse.Namespace) -> None:
    for name in ("loss", "duplicate", "reorder", "corrupt"):
        if not 0.0 <= getattr(args, name) <= 1.0:
            raise CliError(f"--{name} must be a probability in [0, 1]")
    for name in ("burst_ms", "burst_every_s", "delay_ms"):
        if not 0.0 <= getattr(args, name) <= 60_000:
            raise CliError(f"--{name.replace('_', '-')} must be >= 0")
    if args.rt_priority is not None and not 1 <= args.rt_priority <= 99:
        raise CliError("--rt-priority must be in 1..99")
    if not 2.0 <= args.watchdog_ms <= 1000.0:
        raise CliError("--watchdog-ms must be in [2, 1000]")


def run(args: argparse.Namespace) -> int:
    bind = _host_port(args.bind, "--bind")
    control = _host_port(args.control, "--control") if args.control else None
    _check(args)
    plant_values = parse_plant(args.plant)
    logging.basicConfig(
        level=getattr(logging, args.log_level),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    # imported here: `roadlab --help` builds every command's parser and must not load numba
    from rig_worker.backends.sim import plant_from_options
    from rig_worker.emulator import Faults, RigEmulator
    from rig_worker.link.timing import RealTimeOptions, apply_real_time

    faults = Faults(
        loss=args.loss,
        burst_ms=args.burst_ms,
        burst_every_s=args.burst_every_s,
        delay_ms=args.delay_ms,
        duplicate=args.duplicate,
        reorder=args.reorder,
        corrupt=args.corrupt,
        sensor=args.sensor_fault,
        sensor_actuator=0 if args.sensor_actuator == "front" else 1,
        sensor_channel=args.sensor_channel,
        pressure_loss=args.pressure_loss,
        estop=args.estop,
        interlock_open=args.interlock_open,
    )
    try:
        plant = plant_from_options(plant_values, None)
        emulator = RigEmulator(
            bind,
            plant,
            watchdog_s=args.watchdog_ms / 1e3,
            identity=args.identity,
            hydraulics_on=args.hydraulics == "on",
            stroke_limit_m=args.stroke_limit_mm / 1e3,
            faults=faults,
            seed=args.seed,
            control=control,
            hold=args.hold == "on",
        )
    except OSError as exc:
        raise CliError(f"cannot bind {args.bind}: {exc}") from None
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if faults.burst_every_s > 0:
        emulator.set_faults({"burst_every_s": faults.burst_every_s})

    def _on_signal(_signum: int, _frame: Any) -> None:
        emulator.stop()

    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    host, port = emulator.address[:2]
    sys.stdout.write(json.dumps({"rig_link": f"{host}:{port}", "control": args.control}) + "\n")
    sys.stdout.flush()
    logging.getLogger("roadlab.emulator").info("rig emulator on udp://%s:%s", host, port)
    granted = apply_real_time(RealTimeOptions(cpu=args.cpu, rt_priority=args.rt_priority))
    logging.getLogger("roadlab.emulator").info("real-time settings granted: %s", granted)
    emulator.serve()
    return 0
