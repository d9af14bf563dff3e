"""`roadlab token create|list|revoke`: API tokens and rig-bound worker tokens, in the database.

`create` prints the token alone on one line (stdout), shown this once: only its hash is stored."""

from __future__ import annotations

import argparse
import sys

TOKEN_ROLES = ("viewer", "engineer", "operator", "admin", "worker")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    create = sub.add_parser("create", help="a new token, printed alone on one line")
    create.add_argument("--user", required=True, help="owner of the token")
    create.add_argument("--role", choices=TOKEN_ROLES, default=None, help="at most the owner's (default)")
    create.add_argument("--rig", default=None, help="a worker token for this rig (owner: operator or admin)")
    create.add_argument("--name", default="", help="what the token is for")
    create.add_argument("--expires-days", type=float, default=None, help="expiry (default: never)")
    listing = sub.add_parser("list", help="tokens (never their secrets)")
    listing.add_argument("--user", default=None)
    revoke = sub.add_parser("revoke", help="revoke a token by id, with immediate effect")
    revoke.add_argument("id", type=int)


def run(args: argparse.Namespace) -> int:
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from roadlab_core.cli import CliError
    from server.auth import repository, service
    from server.auth.cli_support import database_session

    with database_session() as session:
        if args.action == "create":
            if args.expires_days is not None and not 0 < args.expires_days <= 3650:
                raise CliError("--expires-days must be in (0, 3650]")
            token, secret = service.create_token(
                session,
                user_name=args.user,
                role=args.role,
                rig=args.rig,
                name=args.name,
                expires_in_days=args.expires_days,
            )
            session.commit()
            print(secret)
            what = f"worker token for rig {token.rig_name}" if token.rig_name else f"{token.role} token"
            print(f"token {token.id}: {what} of {args.user}; shown once, store it now", file=sys.stderr)
            return 0
        if args.action == "revoke":
            service.revoke_token(session, args.id)
            print(f"token {args.id} revoked", file=sys.stderr)
            return 0
        user_id = None
        if args.user is not None:
            user = repository.user_by_name(session, args.user)
            if user is None:
                raise CliError(f"no user named {args.user!r}")
            user_id = user.id
        tokens, _ = repository.list_tokens(session, 0, 10_000, user_id)
        for t in tokens:
            read = service.to_token_read(session, t)
            state = "revoked" if t.revoked_at else "active"
            print(
                f"{t.id}\t{read.prefix}...\t{read.user}\t{read.role}\t{t.rig_name or '-'}\t{state}\t{t.name}"
            )
    return 0
