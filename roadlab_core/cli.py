"""The `roadlab` command line: one entry point, each sub-command implemented in its own module.

Each command module exposes `add_arguments(parser)` and `run(args) -> int`. Bad input ends
with a one-line reason on stderr and a non-zero exit code, never a traceback.

The dispatcher lives in the core so that `roadlab worker` and `roadlab simulate` never load
the web stack: command modules are named by string and imported only when their command
runs (or its --help is built), which is why this module uses importlib.
"""

from __future__ import annotations

import argparse
import ctypes
import importlib
import os
import signal
import sys
from typing import Any, NoReturn

from roadlab_core.errors import RoadLabError

# name -> (module, one-line help). Modules are imported only when their command runs.
COMMANDS: dict[str, tuple[str, str]] = {
    "serve": ("server.serve_cli", "Run the API server (migrates the database first)"),
    "demo": ("server.demo_cli", "Run server + simulated-rig workers with demo data (README's first command)"),
    "user": ("server.auth.user_cli", "Add users (the first admin, too), set passwords, list them"),
    "token": ("server.auth.token_cli", "Create (printed once), list and revoke API and worker tokens"),
    "worker": ("rig_worker.cli", "Run a rig worker that claims and executes runs"),
    "fit": ("server.fits.cli", "Fit a harmonic model to one channel of a recording file"),
    "damage": ("server.fatigue.cli", "Rainflow count and pseudo-damage of one channel of a recording file"),
    "simulate": ("rig_worker.simulate_cli", "Run one closed-loop case on the simulated rig offline"),
    "iterate": (
        "rig_worker.iterate_cli",
        "Iterate a drive on the simulated rig until it replicates a response target",
    ),
    "rig-emulator": (
        "rig_worker.emulator_cli",
        "Play a physical rig on the UDP rig link from the simulated plant",
    ),
}


class CliError(Exception):
    """A user-facing command-line error: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        # No abbreviations: `--token SECRET` must not be taken for `--token-file SECRET` (a secret
        # on the command line, then read as a path); every sub-command's parser is one of these.
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:  # one line, exit 2, as argparse does, but without usage spam
        sys.stderr.write(f"roadlab: error: {message}\n")
        raise SystemExit(2)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The `roadlab` parser; with `command`, only that sub-command's options are added (only its module
    is imported: `roadlab token create` does not load SciPy for `roadlab fit`'s options)."""
    parser = _Parser(prog="roadlab", description="RoadLab: road recordings to rig runs. All quantities SI.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if command is None or name == command:
            importlib.import_module(module_name).add_arguments(p)
        p.set_defaults(_module=module_name)
    return parser


EXIT_WITH_PARENT = "ROADLAB_EXIT_WITH_PARENT"
_PR_SET_PDEATHSIG = 1


def _exit_with_parent() -> None:
    """ROADLAB_EXIT_WITH_PARENT=<pid of the parent>: this process gets SIGTERM (its graceful stop) when that
    parent dies (Linux PR_SET_PDEATHSIG), so a test run or a demo that is killed leaves no server, worker or
    emulator behind. Consumed here: this process's own children do not inherit it. Elsewhere a no-op."""
    parent = os.environ.pop(EXIT_WITH_PARENT, "")
    if not parent.isdigit():
        return
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
            return
    except (OSError, AttributeError):  # not Linux
        return
    if os.getppid() != int(parent):
        try:
            os.kill(int(parent), 0)
        except ProcessLookupError:  # it died before the signal was armed: end as if it had come
            raise SystemExit(0) from None
        except PermissionError:
            pass
        # started through another process (a shell): not ours to watch
        libc.prctl(_PR_SET_PDEATHSIG, 0, 0, 0, 0)


def main(argv: list[str] | None = None) -> int:
    _exit_with_parent()
    argv = sys.argv[1:] if argv is None else argv
    # the top-level parser has no option taking a value: its first argument names the command
    command = argv[0] if argv and argv[0] in COMMANDS else None
    args = build_parser(command).parse_args(argv)
    module = importlib.import_module(args._module)
    try:
        return int(module.run(args) or 0)
    except (CliError, RoadLabError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        detail = exc.detail if isinstance(exc, RoadLabError) else exc
        sys.stderr.write(f"roadlab {args.command}: error: {detail}\n")
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    # Under `python -m roadlab_core.cli` this file runs as `__main__`, a second copy whose CliError the
    # command modules never raise: dispatch through the imported module so their errors are caught.
    from roadlab_core import cli as _cli  # the real module, not this __main__ copy

    raise SystemExit(_cli.main())
