"""Where a command that talks to a RoadLab server gets its API token: `--token-file FILE` or the
ROADLAB_TOKEN environment variable, never a command-line argument (visible to every user in `ps`)."""

from __future__ import annotations

import argparse
import os
from collections.abc import Mapping
from pathlib import Path

from roadlab_core.errors import InvalidInput

TOKEN_ENV = "ROADLAB_TOKEN"
MAX_TOKEN_CHARS = 200


def add_token_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--token-file",
        default=None,
        metavar="FILE",
        help=f"file holding the API token (`roadlab token create`); default: ${TOKEN_ENV}",
    )


def read_token(token_file: str | None, environ: Mapping[str, str] = os.environ) -> str | None:
    """The token from `token_file` (first line), else from $ROADLAB_TOKEN, else None."""
    if token_file is not None:
        try:
            text = Path(token_file).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise InvalidInput(f"--token-file {token_file}: {exc.__class__.__name__}: {exc}") from None
        lines = text.strip().splitlines()
        token = lines[0].strip() if lines else ""
        if not token:
            raise InvalidInput(f"--token-file {token_file} is empty")
    else:
        token = environ.get(TOKEN_ENV, "").strip()
        if not token:
            return None
    if len(token) > MAX_TOKEN_CHARS or any(c.isspace() or not c.isprintable() for c in token):
        raise InvalidInput("the API token has spaces or unprintable characters: is it the right file?")
    return token


def bearer_headers(token: str | None) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"} if token else {}
