"""The `roadlab` command line: one entry point, each sub-command implemented in its own module.

Each command module exposes `add_arguments(parser)` and `run(args) -> int`. Bad input ends
with a one-line reason on stderr and a non-zero exit code, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from typing import NoReturn

from server.errors import DomainError

# name -> (module, one-line help). Modules are imported only when their command runs.
COMMANDS: dict[str, tuple[str, str]] = {
    "serve": ("server.serve_cli", "Run the API server (migrates the database first)"),
    "demo": ("server.demo_cli", "Run server + simulated-rig worker with demo data (README's first command)"),
    "worker": ("rig_worker.cli", "Run a rig worker that claims and executes runs"),
    "fit": ("server.fits.cli", "Fit a harmonic model to one channel of a recording file"),
    "simulate": ("rig_worker.simulate_cli", "Run one closed-loop case on the simulated rig offline"),
    "rig-emulator": ("rig_worker.emulator_cli", "Play a real rig on the UDP rig link"),
}


class CliError(Exception):
    """A user-facing command-line error: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2, as argparse does, but without usage spam
        sys.stderr.write(f"roadlab: error: {message}\n")
        raise SystemExit(2)


def _available(module_name: str) -> bool:
    try:
        return importlib.util.find_spec(module_name) is not None
    except ModuleNotFoundError:  # its parent package is not there (yet)
        return False


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="roadlab", description="RoadLab: road recordings to rig runs. All quantities SI.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)
    for name, (module_name, help_text) in COMMANDS.items():
        if not _available(module_name):
            continue
        p = sub.add_parser(name, help=help_text, description=help_text)
        importlib.import_module(module_name).add_arguments(p)
        p.set_defaults(_module=module_name)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    module = importlib.import_module(args._module)
    try:
        return int(module.run(args) or 0)
    except (CliError, DomainError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        detail = exc.detail if isinstance(exc, DomainError) else exc
        sys.stderr.write(f"roadlab {args.command}: error: {detail}\n")
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
