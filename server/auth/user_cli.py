"""`roadlab user add|list|passwd`: manage users directly in the database (the first admin, too)."""

from __future__ import annotations

import argparse
import getpass
import sys

from roadlab_core.cli import CliError

ROLES = ("viewer", "engineer", "operator", "admin")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    add = sub.add_parser("add", help="create a user (asks for the password, or reads it from stdin)")
    add.add_argument("name")
    add.add_argument("--role", required=True, choices=ROLES)
    add.add_argument(
        "--password-stdin", action="store_true", help="read the password from stdin's first line"
    )
    add.add_argument("--no-password", action="store_true", help="no sign-in: the user only owns tokens")
    passwd = sub.add_parser("passwd", help="set a user's password (signs out every browser of the user)")
    passwd.add_argument("name")
    passwd.add_argument("--password-stdin", action="store_true")
    sub.add_parser("list", help="users, roles and whether they can sign in")


def read_password(from_stdin: bool) -> str:
    """The new password: stdin's first line with --password-stdin, else asked twice on the terminal."""
    if from_stdin:
        line = sys.stdin.readline()
        password = line[:-1] if line.endswith("\n") else line
        if not password:
            raise CliError("--password-stdin: stdin gave no password")
        return password
    if not sys.stdin.isatty():
        raise CliError("no terminal to ask for the password: pipe it in with --password-stdin")
    first = getpass.getpass("password: ")
    if first != getpass.getpass("again: "):
        raise CliError("the two passwords differ")
    return first


def run(args: argparse.Namespace) -> int:
    # imported when the command runs: roadlab_core.cli imports every command module to build its parser
    from server.auth import repository, service
    from server.auth.cli_support import database_session
    from server.auth.schemas import UserCreate, UserUpdate

    if args.action == "list":
        with database_session() as session:
            users, _ = repository.list_users(session, 0, 10_000)
            for user in users:
                state = "active" if user.active else "disabled"
                login = "password" if user.password_hash else "tokens only"
                print(f"{user.id}\t{user.name}\t{user.role}\t{state}\t{login}")
        return 0
    if args.action == "add":
        if args.no_password and args.password_stdin:
            raise CliError("--no-password and --password-stdin exclude each other")
        if not service.USER_NAME.match(args.name):
            raise CliError("a user name is 1-64 letters, digits or ._@- and starts with a letter or digit")
        password = None if args.no_password else read_password(args.password_stdin)
        with database_session() as session:
            body = UserCreate.model_validate({"name": args.name, "role": args.role, "password": password})
            user = service.create_user(session, body, by="roadlab user add")
        print(f"user {user.name} ({user.role}) created", file=sys.stderr)
        return 0
    password = read_password(args.password_stdin)
    with database_session() as session:
        found = repository.user_by_name(session, args.name)
        if found is None:
            raise CliError(f"no user named {args.name!r}")
        service.update_user(session, found.id, UserUpdate(password=password))
    print(f"password of {args.name} set", file=sys.stderr)
    return 0
