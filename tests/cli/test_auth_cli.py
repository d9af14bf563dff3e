"""`roadlab user` and `roadlab token` on the configured database; tokens never as an argument;
`roadlab serve` refuses a network bind while no user exists."""

from __future__ import annotations

import io

import pytest

from roadlab_core.cli import main


def _run(monkeypatch, capsys, *argv: str, stdin: str = "") -> tuple[int, str, str]:
    monkeypatch.setattr("sys.stdin", io.StringIO(stdin))
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _principal(token: str):
    from server.auth import service
    from server.db import new_session

    with new_session() as session:
        return service.principal_from_token(session, token, "test")


def test_first_admin_then_a_token_printed_alone(sqlite_url, monkeypatch, capsys) -> None:
    code, _, err = _run(monkeypatch, capsys, "user", "add", "root", "--role", "admin", "--password-stdin",
                        stdin="a long enough password\n")  # fmt: skip
    assert code == 0 and "root (admin) created" in err
    code, out, _ = _run(monkeypatch, capsys, "token", "create", "--user", "root", "--role", "engineer")
    assert code == 0
    lines = out.splitlines()
    assert len(lines) == 1 and lines[0].startswith("rl_") and len(lines[0]) > 40
    principal = _principal(lines[0])
    assert principal is not None and principal.user_name == "root" and principal.role == "engineer"
    code, out, _ = _run(monkeypatch, capsys, "token", "create", "--user", "root", "--rig", "bench-1")
    assert code == 0 and _principal(out.strip()).rig_name == "bench-1"
    code, out, _ = _run(monkeypatch, capsys, "token", "list")
    assert code == 0 and "bench-1" in out and lines[0] not in out  # never the secret
    token_id = out.splitlines()[-1].split("\t")[0]
    assert _run(monkeypatch, capsys, "token", "revoke", token_id)[0] == 0
    assert _principal(lines[0]) is None  # revoked at once


def test_refusals_are_one_line(sqlite_url, monkeypatch, capsys) -> None:
    code, _, err = _run(monkeypatch, capsys, "user", "add", "ann", "--role", "viewer")
    assert code == 2 and "--password-stdin" in err and err.count("\n") == 1  # no terminal to ask on
    code, _, err = _run(monkeypatch, capsys, "user", "add", "ann", "--role", "viewer", "--password-stdin",
                        stdin="short\n")  # fmt: skip
    assert code == 2 and "at least" in err and err.count("\n") == 1
    assert _run(monkeypatch, capsys, "user", "add", "ann", "--role", "viewer", "--no-password")[0] == 0
    code, _, err = _run(monkeypatch, capsys, "user", "add", "ann", "--role", "viewer", "--no-password")
    assert code == 2 and "exists" in err
    code, _, err = _run(monkeypatch, capsys, "token", "create", "--user", "ann", "--role", "admin")
    assert code == 2 and "at most its owner's" in err
    code, _, err = _run(monkeypatch, capsys, "token", "create", "--user", "ann", "--rig", "sim-1")
    assert code == 2 and "operator or admin" in err
    code, _, err = _run(monkeypatch, capsys, "token", "create", "--user", "nobody")
    assert code == 2 and "no user named 'nobody'" in err


def test_the_worker_takes_its_token_from_a_file_or_the_environment_only(
    sqlite_url, monkeypatch, capsys, tmp_path
) -> None:
    from roadlab_core.server_token import read_token

    monkeypatch.delenv("ROADLAB_TOKEN", raising=False)
    code, _, err = _run(monkeypatch, capsys, "worker", "--server", "http://127.0.0.1:9", "--rig", "sim")
    assert code == 2 and "--token-file" in err and "ROADLAB_TOKEN" in err
    # no option takes the token itself (it would show in `ps`), and `--token X` is refused as an
    # unknown option: abbreviations are off (before, it was taken for --token-file and X read as a path)
    with pytest.raises(SystemExit) as exit_:
        _run(monkeypatch, capsys, "worker", "--server", "http://x:9", "--rig", "sim", "--token", "rl_x")
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "unrecognized arguments: --token rl_x" in err, err
    from roadlab_core.cli import build_parser

    for argv, missing in (
        (["token", "create", "--us", "x"], "--user"),
        (["user", "add", "x", "--ro", "admin"], "--role"),
    ):
        with pytest.raises(SystemExit) as exit_:
            build_parser().parse_args(argv)
        err = capsys.readouterr().err
        assert exit_.value.code == 2 and f"required: {missing}" in err, (argv, err)
    empty = tmp_path / "empty"
    empty.write_text("\n")
    code, _, err = _run(
        monkeypatch, capsys, "worker", "--server", "http://x:9", "--rig", "sim", "--token-file", str(empty)
    )
    assert code == 2 and "is empty" in err
    good = tmp_path / "token"
    good.write_text("rl_abc\n")
    assert read_token(str(good), {}) == "rl_abc"
    assert read_token(None, {"ROADLAB_TOKEN": " rl_env "}) == "rl_env"
    assert read_token(None, {}) is None


def test_serve_refuses_a_network_bind_until_a_user_exists(sqlite_url, monkeypatch, capsys) -> None:
    from server.migrate import upgrade
    from server.serve_cli import refuse_open_bind_without_users

    upgrade(sqlite_url)
    code, _, err = _run(monkeypatch, capsys, "serve", "--host", "0.0.0.0", "--port", "9")
    assert code == 2 and "no user exists" in err and "roadlab user add" in err
    refuse_open_bind_without_users("127.0.0.1")  # loopback is fine without users
    _run(monkeypatch, capsys, "user", "add", "root", "--role", "admin", "--no-password")
    refuse_open_bind_without_users("0.0.0.0")  # a user exists: allowed
