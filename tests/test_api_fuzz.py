"""Property-based fuzzing of the whole REST API: no generated or hostile request may get a 5xx.

Every operation in the app's OpenAPI document is fuzzed by schemathesis (schema-valid and
schema-violating payloads, bounded and derandomised) against a migrated SQLite database seeded
with real objects, so that path ids hit existing recordings, fits, references, rigs, runs,
campaigns and workers about half of the time. Hand-written hostile requests (oversized and deeply
nested JSON, wrong content types, non-UTF-8 bodies, huge path ids, bad pagination) follow.
"""

from __future__ import annotations

import io
import itertools
import json
import os
import re
import uuid
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import fields
from pathlib import Path
from typing import Any

import hypothesis.strategies as st
import numpy as np
import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, Phase, settings
from schemathesis.checks import not_a_server_error
from schemathesis.generation import GenerationMode

from roadlab_core.errors import RoadLabError
from server.main import create_app
from tests.api_fuzz_seed import Seeds, seed, seed_data
from tests.auth_support import bearer, mint_token, worker_headers, worker_headers_for_run

# Generated requests per operation (plus schemathesis' coverage cases); ROADLAB_FUZZ_EXAMPLES=500 for a deep run.
MAX_EXAMPLES = int(os.environ.get("ROADLAB_FUZZ_EXAMPLES", "25"))

APP = create_app()


def _without_lifespan(app: Any) -> Callable[..., Any]:
    """The app for schemathesis' in-process client: its lifespan runs once, in the module's TestClient."""

    async def asgi(scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] == "lifespan":
            # Refusing before reading a message is how an ASGI app says "no lifespan support".
            raise RuntimeError("lifespan is run by the fuzz module's TestClient")
        if scope["type"] == "http":  # schemathesis' client says Host: testserver; serve it as loopback
            headers = [(k, v) for k, v in scope["headers"] if k != b"host"]
            scope = {**scope, "headers": [(b"host", b"localhost"), *headers]}
        await app(scope, receive, send)

    return asgi


schema = schemathesis.openapi.from_asgi("/openapi.json", _without_lifespan(APP))
schema.config.generation.update(
    modes=[GenerationMode.POSITIVE, GenerationMode.NEGATIVE],
    max_examples=MAX_EXAMPLES,
    deterministic=True,
)

# The objects that exist for the operation under test (set by the `seeds` fixture, read by the hooks).
_CURRENT: dict[str, Seeds] = {}
_SEED_INDEX = itertools.count(1)


@schema.hook
def flatmap_path_parameters(context: Any, path_parameters: dict[str, Any]) -> st.SearchStrategy:
    """Each path parameter: the generated value, or one that names a seeded object."""
    seeds = _CURRENT.get("seeds")
    if seeds is None or not path_parameters:
        return st.just(path_parameters)
    choices = {}
    for name, value in path_parameters.items():
        existing = seeds.ids_for(name)
        choices[name] = st.one_of(st.just(value), st.sampled_from(existing)) if existing else st.just(value)
    return st.fixed_dictionaries(choices)


# Body fields that name other objects, and the seeded path parameter whose ids they take.
_BODY_REFERENCES = {
    "front_fit_id": "fit_id",
    "rear_fit_id": "fit_id",
    "fit_id": "fit_id",
    "reference_id": "reference_id",
    "rig_id": "rig_id",
    "recording_id": "recording_id",
    "channel": "channel_name",
}


def _with_seeded_references(value: Any, seeds: Seeds, pick: int) -> Any:
    """`value` with every field that names an object (at any depth) set to a seeded one (`pick` chooses)."""
    if isinstance(value, list):
        return [_with_seeded_references(v, seeds, pick) for v in value]
    if not isinstance(value, dict):
        return value
    out = {}
    for key, item in value.items():
        existing = seeds.ids_for(_BODY_REFERENCES.get(key, ""))
        out[key] = existing[pick % len(existing)] if existing else _with_seeded_references(item, seeds, pick)
    return out


@schema.hook
def flatmap_body(context: Any, body: Any) -> st.SearchStrategy:
    """Bodies: sometimes name seeded objects (fits, rigs, references, channels) or carry the live lease token.

    Without this almost every fuzzed POST stops at "fit 123456 not found" and the numerics behind it
    (fitting, reference shaping, run creation, result upload) never see the fuzzed parameters.
    """
    seeds = _CURRENT.get("seeds")
    if seeds is None or not isinstance(body, dict):
        return st.just(body)
    if "lease_token" in body:
        return st.one_of(st.just(body), st.just({**body, "lease_token": seeds.lease_token}))
    if isinstance(body.get("meta"), str):  # POST /api/runs/{id}/result: meta is a JSON string
        meta = st.fixed_dictionaries(
            {
                "lease_token": st.just(seeds.lease_token),
                "status": st.sampled_from(["completed", "failed", "aborted", "tripped", "bogus"]),
                "reason": st.one_of(st.none(), st.text(max_size=20)),
                "safety_events": st.just([]),
            }
        ).map(json.dumps)
        return st.one_of(st.just(body), meta.map(lambda m: {**body, "meta": m}))
    return st.one_of(
        st.just(body), st.integers(0, 2).map(lambda pick: _with_seeded_references(body, seeds, pick))
    )


@contextmanager
def _fuzz_database(data_dir: Path) -> Iterator[str]:
    """An empty database URL: SQLite by default, a fresh PostgreSQL schema with ROADLAB_FUZZ_BACKEND=postgres."""
    if os.environ.get("ROADLAB_FUZZ_BACKEND", "sqlite") != "postgres":
        yield f"sqlite:///{data_dir / 'fuzz.sqlite3'}"
        return
    import psycopg

    from tests.conftest import POSTGRES_ADMIN_URL

    schema_name = f"fuzz_{uuid.uuid4().hex[:12]}"
    admin = POSTGRES_ADMIN_URL.replace("+psycopg", "")
    with psycopg.connect(admin, autocommit=True) as conn:
        conn.execute(f'CREATE SCHEMA "{schema_name}"')
    try:
        sep = "&" if "?" in POSTGRES_ADMIN_URL else "?"
        yield f"{POSTGRES_ADMIN_URL}{sep}options=-csearch_path%3D{schema_name}"
    finally:
        with psycopg.connect(admin, autocommit=True) as conn:
            conn.execute(f'DROP SCHEMA "{schema_name}" CASCADE')


@pytest.fixture(scope="module")
def fuzz_client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    """One migrated database for the module; the app's lifespan (run reaper) runs throughout."""
    from server.config import get_settings
    from server.db import engine_for
    from server.migrate import upgrade

    data_dir: Path = tmp_path_factory.mktemp("api-fuzz")
    with _fuzz_database(data_dir) as url, pytest.MonkeyPatch.context() as mp:
        mp.setenv("ROADLAB_DATABASE_URL", url)
        mp.setenv("ROADLAB_DATA_DIR", str(data_dir))
        mp.setenv("ROADLAB_DEMO_DATA", "false")
        # a job still computing after 5 s answers 202 (a 4xx-free, 5xx-free answer) instead of
        # running into the fuzz client's 10 s read timeout on a loaded machine
        mp.setenv("ROADLAB_JOB_INLINE_WAIT_S", "5")
        mp.setenv("ROADLAB_ALLOWED_HOSTS", "testserver,localhost")
        # fuzzed fits with k = 1500 would hold the job slots for minutes (the seeds' own fit waits
        # behind them): the time limit ends them, which is a limit worth fuzzing too
        mp.setenv("ROADLAB_JOB_TIMEOUT_S", "20")
        mp.setenv("ROADLAB_JOB_WORKERS", "2")
        get_settings.cache_clear()
        upgrade(url)
        with TestClient(APP, headers=bearer(mint_token("admin"))) as client:
            yield client
        engine_for(get_settings().resolved_database_url).dispose()
    get_settings.cache_clear()


# 5xx bugs found by the hand-written tests below and not yet fixed by their owners: test name (with
# its [backend]) -> the bug. Strict: once a bug is fixed its test fails, so drop the entry.
# (Not for fuzzed operations: schemathesis' pytest plugin cannot report a strict XPASS.)
_BACKENDS = ("sqlite", "postgres")
KNOWN_5XX: dict[str, str] = {}

# Set while ids beyond the database's integer range still give a 500 (the hand-written
# test_huge_* tests pin that bug, strictly, through KNOWN_5XX). Meanwhile the fuzzer keeps its
# integers inside the range, so that it goes on finding other bugs in the same operations
# instead of stopping at this one. None once fixed.
ID_OVERFLOW_500: str | None = None


@pytest.fixture(autouse=True)
def _known_5xx(request: pytest.FixtureRequest) -> None:
    reason = KNOWN_5XX.get(request.node.name)
    if reason and getattr(request.node, "operation_label", None) is None:
        request.applymarker(pytest.mark.xfail(strict=True, reason=reason))


def _id_limit() -> int:
    """Largest integer the fuzz database stores (PostgreSQL ids are INTEGER, SQLite's are 64-bit)."""
    return 2**31 - 1 if os.environ.get("ROADLAB_FUZZ_BACKEND") == "postgres" else 2**63 - 1


def _in_id_range(value: Any) -> Any:
    """`value` with integers (also integral floats, digit strings) clamped into the database's range."""
    limit = _id_limit()
    if isinstance(value, bool):
        return value
    if isinstance(value, int) or (isinstance(value, float) and value.is_integer()):
        return type(value)(max(-limit, min(limit, value)))
    if isinstance(value, str) and re.fullmatch(r"-?[0-9]+", value) and abs(int(value)) > limit:
        return str(max(-limit, min(limit, int(value))))
    if isinstance(value, dict):
        return {k: _in_id_range(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_in_id_range(v) for v in value]
    return value


@schema.hook
def map_path_parameters(context: Any, path_parameters: dict[str, Any]) -> dict[str, Any]:
    return _in_id_range(path_parameters) if ID_OVERFLOW_500 else path_parameters


@schema.hook
def map_query(context: Any, query: dict[str, Any]) -> dict[str, Any]:
    return _in_id_range(query) if ID_OVERFLOW_500 else query


@schema.hook
def map_body(context: Any, body: Any) -> Any:
    return _in_id_range(body) if ID_OVERFLOW_500 else body


# Operations that change or consume the seeded objects get objects of their own.
_MUTATING_SUFFIXES = (
    "/abort",
    "/cancel",
    "/pause",
    "/resume",
    "/start",
    "/release",
    "/heartbeat",
    "/result",
    "/claim",
)


# Of those, the ones that change the recordings, fits or references themselves (the others only
# consume the rig-side objects: rigs, workers, runs, campaigns, jobs, users).
_DATA_PREFIXES = ("/api/recordings", "/api/fits", "/api/references")


def _mutates(label: str) -> bool:
    method, _, path = label.partition(" ")
    return method in ("DELETE", "PATCH") or path.endswith(_MUTATING_SUFFIXES)


def _mutates_data(label: str) -> bool:
    return _mutates(label) and label.partition(" ")[2].startswith(_DATA_PREFIXES)


@pytest.fixture
def seeds(fuzz_client: TestClient, request: pytest.FixtureRequest) -> Iterator[Seeds]:
    """Live objects for the operation under test: shared by read-only operations, fresh for mutating
    ones (a mutating operation that leaves recordings, fits and references alone gets fresh rig-side
    objects on the shared recording, fit and reference, as long as those still exist)."""
    label = getattr(request.node, "operation_label", "") or ""
    # the seeding admin's token may have been revoked (or its user disabled) by a fuzzed request
    fuzz_client.headers["Authorization"] = bearer(mint_token("admin", user=_fuzz_admin()))["Authorization"]
    shared = _CURRENT.get("shared")
    if shared is None or _mutates_data(label):
        made = seed(fuzz_client, next(_SEED_INDEX))
        if shared is None and not _mutates(label):
            _CURRENT["shared"] = made
    elif _mutates(label):
        data = shared.data if shared.data.exist(fuzz_client) else None
        made = seed(fuzz_client, next(_SEED_INDEX), data)
    else:
        made = shared
    _CURRENT["seeds"] = made
    yield made
    _CURRENT.pop("seeds", None)


@schema.parametrize()
@settings(
    max_examples=MAX_EXAMPLES,
    derandomize=True,
    deadline=None,
    # No shrinking, so a failing operation costs no more than a passing one; the failing request is
    # reported as found, with its curl line.
    phases=[Phase.explicit, Phase.reuse, Phase.generate, Phase.target],
    database=None,
    suppress_health_check=[
        HealthCheck.function_scoped_fixture,
        HealthCheck.too_slow,
        HealthCheck.filter_too_much,
    ],
)
def test_no_operation_answers_5xx(case: Any, seeds: Seeds) -> None:
    """Authenticated: as an admin, and the worker protocol with a worker token of the seeded rig (an
    anonymous fuzzer would only ever meet the 401 in front of the code it is meant to reach)."""
    admin = _fuzz_admin()
    worker = _is_worker_route(case.path)
    token = (
        mint_token("worker", rig=seeds.rig_name, user=admin) if worker else mint_token("admin", user=admin)
    )
    response = case.call_and_validate(checks=[not_a_server_error], headers=bearer(token))
    if case.path != "/api/auth/login":  # a fuzzed sign-in is refused as it should be
        assert response.status_code != 401, f"the fuzzer's token was refused: {response.text[:200]}"


_ADMINS = itertools.count(1)
_ADMIN: dict[str, str] = {}


def _fuzz_admin() -> str:
    """The fuzzer's admin user: a fresh one whenever a fuzzed request revoked its token or disabled
    or demoted it (PATCH /api/users/{id}, POST /api/tokens/{id}/revoke are fuzzed too)."""
    from fastapi.testclient import TestClient

    name = _ADMIN.get("name", "admin")
    try:
        headers = bearer(mint_token("admin", user=name))
    except RoadLabError:  # demoted or disabled: no admin token for it any more
        headers = {}
    me = TestClient(APP, base_url="http://localhost").get("/api/auth/me", headers=headers)
    if me.status_code != 200 or me.json()["role"] != "admin":
        from server.auth import service
        from server.auth.schemas import UserCreate
        from server.db import new_session

        name = f"fuzz-admin-{next(_ADMINS)}"
        with new_session() as session:
            service.create_user(session, UserCreate(name=name, role="admin"), by="fuzz")
            session.commit()
        _ADMIN["name"] = name
    return name


# --- Hand-written hostile requests (both backends via the `client` fixture) -------------------------

HUGE_IDS = (
    "99999999999999999999",
    str(2**31),
    str(2**63 - 1),
    str(2**63),
    str(2**64),
    "-1",
    "0",
    str(-(2**63) - 1),
)
LIST_PATHS = ("/api/recordings", "/api/references", "/api/rigs", "/api/runs", "/api/campaigns")
JSON_POSTS = ("/api/rigs", "/api/runs", "/api/references", "/api/campaigns", "/api/workers/register")
MULTIPART_POSTS = ("/api/recordings", "/api/references/upload")


def _id_routes() -> list[tuple[str, str]]:
    """(method, path template) of every operation with an integer id in its path."""
    routes = []
    for path, operations in APP.openapi()["paths"].items():
        for method, operation in operations.items():
            params = [p for p in operation.get("parameters", []) if p["in"] == "path"]
            if any(p["schema"].get("type") == "integer" for p in params):
                routes.append((method.upper(), path))
    return routes


def _fill(path: str, value: str) -> str:
    """`path` with every integer id set to `value` and a channel name where one is needed."""
    return path.replace("{channel_name}", "az_front").format_map(_AnyId(value))


class _AnyId(dict[str, str]):
    def __init__(self, value: str) -> None:
        super().__init__()
        self.value = value

    def __missing__(self, key: str) -> str:
        return self.value


WORKER_SUFFIXES = ("/start", "/release", "/heartbeat", "/result", "/claim")


def _is_worker_route(path: str) -> bool:
    """The worker protocol's routes (paths or templates): only a worker token may call them."""
    return path.startswith("/api/workers/") or path.endswith(WORKER_SUFFIXES)


class _Probe:
    """Sends hostile requests and collects every answer that is not what it should be (all reported at once).

    The test client re-raises an app exception instead of answering 500; that counts as a 500 here.
    """

    def __init__(self, client: TestClient) -> None:
        self.client = client
        self.problems: list[str] = []

    def _worker_headers(self, path: str, body: Any) -> dict[str, str]:
        """A worker token of the rig the call is about (a run's rig, or the rig it registers)."""
        run = re.match(r"/api/runs/([0-9]+)/", path)
        if run and len(run.group(1)) < 12 and self.client.get(f"/api/runs/{run.group(1)}").status_code == 200:
            return worker_headers_for_run(self.client, int(run.group(1)))
        name = body.get("rig_name") if isinstance(body, dict) else None
        if isinstance(name, str) and name.strip() and "\x00" not in name:
            return worker_headers(name.strip()[:200])
        return worker_headers("fuzz-any")

    def send(self, what: str, method: str, path: str, **kwargs: Any) -> tuple[int, Any]:
        if "headers" not in kwargs and _is_worker_route(path.split("?")[0]):
            kwargs["headers"] = self._worker_headers(path, kwargs.get("json"))
        try:
            r = self.client.request(method, path, **kwargs)
        except Exception as exc:  # an unhandled exception in the app: the 5xx we hunt
            self.problems.append(f"{what}: 500 ({type(exc).__name__}: {str(exc)[:200]})")
            return 500, None
        try:
            body = r.json()
        except ValueError:
            body = None
        if r.status_code >= 500:
            self.problems.append(f"{what}: {r.status_code} {r.text[:200]}")
        return r.status_code, body

    def client_error(self, what: str, method: str, path: str, **kwargs: Any) -> None:
        """The request must be refused with a 4xx carrying a JSON `detail`."""
        status, body = self.send(what, method, path, **kwargs)
        if status < 500 and not (400 <= status < 500 and isinstance(body, dict) and "detail" in body):
            self.problems.append(f"{what}: expected a 4xx with 'detail', got {status} {str(body)[:200]}")

    def check(self) -> None:
        assert not self.problems, "\n".join(self.problems)


def test_huge_and_negative_path_ids_are_4xx(client: TestClient) -> None:
    """Ids beyond the database's 64-bit integers (or below 1) name nothing: 404/422, never an overflow 500."""
    routes = _id_routes()
    assert len(routes) >= 20, routes  # the whole API, not an empty schema
    probe = _Probe(client)
    for method, template in routes:
        for value in HUGE_IDS:
            path = _fill(template, value)
            what = f"{method} {path}"
            if template.endswith("/result"):
                meta = json.dumps({"lease_token": "x", "status": "completed"})
                probe.client_error(
                    what, method, path, data={"meta": meta}, files={"recording": ("r.npz", b"x")}
                )
            elif template.endswith(("/start", "/heartbeat")):
                probe.client_error(what, method, path, json={"lease_token": "x"})
            else:
                probe.client_error(what, method, path)
    probe.check()


def test_pagination_bounds(client: TestClient) -> None:
    """Negative offsets/limits are 422; a huge limit is 422 or a capped page; a huge offset is an empty page."""
    probe = _Probe(client)
    for path in LIST_PATHS:
        for params in ({"offset": -1}, {"limit": -1}, {"limit": 0}, {"offset": "x"}, {"limit": 1.5}):
            status, _ = probe.send(f"GET {path} {params}", "GET", path, params=params)
            if status != 422:
                probe.problems.append(f"GET {path} {params}: expected 422, got {status}")
        for params in (
            {"limit": 10**9},
            {"limit": 10**30},
            {"offset": 10**9},
            {"offset": 2**63},
            {"offset": 10**30},
        ):
            status, body = probe.send(f"GET {path} {params}", "GET", path, params=params)
            if status == 200:
                if len(body["items"]) > 1000 or ("offset" in params and body["items"]):
                    probe.problems.append(f"GET {path} {params}: page of {len(body['items'])} items")
            elif status != 422:
                probe.problems.append(f"GET {path} {params}: expected 200 or 422, got {status}")
    probe.check()


def test_oversized_json_is_4xx(client: TestClient) -> None:
    """Megabytes of JSON (one long string, a long array) are refused with a 4xx, not parsed into a 500."""
    probe = _Probe(client)
    probe.client_error("8 MB rig name", "POST", "/api/rigs", json={"name": "r" * 8_000_000, "kind": "sim"})
    blocks = [{"reference_id": 1, "repetitions": 1}] * 20_000
    probe.client_error(
        "20k campaign blocks", "POST", "/api/campaigns", json={"name": "big", "rig_id": 1, "blocks": blocks}
    )
    for path in JSON_POSTS:
        probe.client_error(f"POST {path} 100k-element array", "POST", path, json=[0.0] * 100_000)
    probe.check()


def test_deeply_nested_json_is_4xx(client: TestClient) -> None:
    """Nesting deeper than any parser's recursion limit: 4xx (the JSON decoder's RecursionError must not leak)."""
    depth = 100_000
    probe = _Probe(client)
    for body in ("[" * depth + "]" * depth, '{"a":' * depth + "1" + "}" * depth):
        for path in JSON_POSTS:
            probe.client_error(
                f"POST {path} nested {body[:2]}...",
                "POST",
                path,
                content=body.encode(),
                headers={"content-type": "application/json"},
            )
    probe.client_error(
        "rig with 200-deep plant", "POST", "/api/rigs", json={"name": "n", "plant": _nest(200)}
    )
    probe.check()


def _nest(depth: int) -> Any:
    value: Any = 1.0
    for _ in range(depth):
        value = {"x": value}
    return value


def test_wrong_content_types_are_4xx(client: TestClient) -> None:
    """JSON endpoints given form/text/XML, multipart endpoints given JSON or a bare body: 4xx."""
    probe = _Probe(client)
    good_rig = json.dumps({"name": "ct", "kind": "sim"}).encode()
    for path in JSON_POSTS:
        for ctype in (
            "text/plain",
            "application/xml",
            "application/x-www-form-urlencoded",
            "multipart/form-data",
        ):
            probe.client_error(
                f"POST {path} as {ctype}", "POST", path, content=good_rig, headers={"content-type": ctype}
            )
        probe.client_error(f"POST {path} multipart", "POST", path, files={"file": ("a.json", good_rig)})
        probe.client_error(f"POST {path} empty", "POST", path)
    for path in MULTIPART_POSTS + ("/api/runs/1/result",):
        probe.client_error(f"POST {path} JSON", "POST", path, json={"file": "abc", "lease_token": "x"})
        for ctype in (
            "multipart/form-data",
            "multipart/form-data; boundary=",
            "multipart/form-data; boundary=zz",
        ):
            probe.client_error(
                f"POST {path} broken {ctype}",
                "POST",
                path,
                content=b"--zz\r\ngarbage",
                headers={"content-type": ctype},
            )
        probe.client_error(
            f"POST {path} bare CSV", "POST", path, content=b"t,x\n0,1\n", headers={"content-type": "text/csv"}
        )
    probe.check()


def test_non_utf8_bodies_are_4xx(client: TestClient) -> None:
    """Bytes that are not UTF-8 (as JSON, as multipart metadata fields, as a file name) never give a 5xx."""
    probe = _Probe(client)
    for body in (b'{"name": "caf\xe9", "kind": "sim"}', b"\xff\xfe{\x00}\x00", b"\x80\x81\x82"):
        for path in JSON_POSTS:
            probe.client_error(
                f"POST {path} non-UTF-8 JSON {body[:8]!r}",
                "POST",
                path,
                content=body,
                headers={"content-type": "application/json"},
            )
    csv = b"t [s],x [m]\n" + b"".join(b"%.3f,%d\n" % (i / 1000, i % 2) for i in range(64))
    boundary = b"fuzzboundary"
    parts = [
        (b'form-data; name="name"', b"caf\xe9 \xff"),
        (b'form-data; name="file"; filename="r\xe9\xff.csv"', csv),
    ]
    body = (
        b"".join(
            b"--" + boundary + b"\r\nContent-Disposition: " + disp + b"\r\n\r\n" + payload + b"\r\n"
            for disp, payload in parts
        )
        + b"--"
        + boundary
        + b"--\r\n"
    )
    headers = {"content-type": "multipart/form-data; boundary=fuzzboundary"}
    for path in MULTIPART_POSTS:
        probe.send(f"POST {path} non-UTF-8 fields", "POST", path, content=body, headers=headers)
    latin1 = "t [s],h\xf6he [m]\n0,1\n0.001,2\n0.002,1\n".encode("latin-1")
    probe.send(
        "POST /api/recordings latin-1 CSV", "POST", "/api/recordings", files={"file": ("latin1.csv", latin1)}
    )
    probe.check()


def test_huge_query_numbers_are_4xx(client: TestClient) -> None:
    """Sampling knobs far beyond their range (points, rates, windows) are refused, not allocated."""
    from tests.server.fits.recording_helpers import create_fit, created, upload_recording

    fit_id = create_fit(client, upload_recording(client))["id"]
    r = client.post("/api/references", json={"front_fit_id": fit_id, "delay_s": 0.1, "scale_to_fit": True})
    # 202 + job when the reference takes longer than the module's 5 s inline wait (a loaded machine)
    assert created(client, r)["id"] == 1, r.text
    probe = _Probe(client)
    cases = [
        ("/api/recordings/1/channels/az_front/samples", {"max_points": 10**9}),
        ("/api/recordings/1/channels/az_front/samples", {"start": "nan"}),
        ("/api/recordings/1/channels/az_front/samples", {"start": 1e308, "end": "inf"}),
        ("/api/recordings/1/channels/az_front/samples", {"end": 1e308}),
        ("/api/recordings/1/channels/az_front/samples", {"start": "-inf"}),
        ("/api/references/1/samples", {"rate": 1e12}),
        ("/api/references/1/samples", {"rate": 5e-324}),
        ("/api/references/1/samples", {"rate": 5e-324, "start": 0, "end": 0, "format": "json"}),
        ("/api/references/1/samples", {"rate": "nan"}),
        ("/api/references/1/samples", {"start": "-inf", "end": "inf"}),
        ("/api/fits/1", {"max_points": 10**9}),
    ]
    for path, params in cases:
        probe.client_error(f"GET {path} {params}", "GET", path, params=params)
    probe.check()


def test_huge_ids_in_query_and_body_are_4xx(client: TestClient) -> None:
    """Ids beyond 64 (PostgreSQL: 32) bits in query filters and in JSON bodies name nothing: 4xx."""
    from tests.server.fits.recording_helpers import create_fit, upload_recording

    fit_id = create_fit(client, upload_recording(client))["id"]
    probe = _Probe(client)
    for huge in (2**31, 2**63, 10**20):
        for path, name in (
            ("/api/runs", "campaign_id"),
            ("/api/runs", "rig_id"),
            ("/api/references", "fit_id"),
            ("/api/campaigns", "rig_id"),
        ):
            status, page = probe.send(f"GET {path}?{name}={huge}", "GET", path, params={name: huge})
            if status < 500 and not (status == 422 or (status == 200 and page["items"] == [])):
                probe.problems.append(
                    f"GET {path}?{name}={huge}: expected 422 or an empty page, got {status}"
                )
        bodies = [
            ("/api/runs", {"rig_id": huge, "reference_id": 1}),
            ("/api/runs", {"rig_id": 1, "reference_id": huge}),
            ("/api/references", {"front_fit_id": huge}),
            ("/api/references", {"front_fit_id": fit_id, "rear_fit_id": huge}),
            ("/api/references", {"front_fit_id": fit_id, "rig_id": huge}),
            (
                "/api/campaigns",
                {"name": "c", "rig_id": huge, "blocks": [{"reference_id": 1, "repetitions": 1}]},
            ),
            (
                "/api/campaigns",
                {"name": "c", "rig_id": 1, "blocks": [{"reference_id": huge, "repetitions": 1}]},
            ),
            ("/api/recordings/1/fits", {"channel": "az_front", "k": huge}),
        ]
        for path, body in bodies:
            probe.client_error(f"POST {path} {body}", "POST", path, json=body)
        # a worker's pid is information only: storing it (or refusing it) is fine, an overflow 500 is not
        register = {"rig_name": f"pid-{huge}", "rig_kind": "sim", "pid": huge}
        probe.send(f"POST /api/workers/register {register}", "POST", "/api/workers/register", json=register)
    probe.check()


def test_non_ascii_lease_token_is_409(client: TestClient) -> None:
    """A lease token that is not ASCII cannot be the run's token: a fenced 409, not a compare_digest TypeError."""
    seeds = seed(client, 0)
    probe = _Probe(client)
    for token in ("\u00e9", "\u0000", "\U0001f600" * 8, seeds.lease_token[:-1] + "\u00e9"):
        for action in ("start", "heartbeat"):
            path = f"/api/runs/{seeds.leased_run_id}/{action}"
            status, _ = probe.send(f"POST {path} token {token!r}", "POST", path, json={"lease_token": token})
            if status < 500 and status not in (409, 422):
                probe.problems.append(f"POST {path} token {token!r}: expected 409/422, got {status}")
        meta = json.dumps({"lease_token": token, "status": "completed"})
        path = f"/api/runs/{seeds.leased_run_id}/result"
        probe.client_error(
            f"POST {path} token {token!r}",
            "POST",
            path,
            data={"meta": meta},
            files={"recording": ("r.npz", b"x")},
        )
    # the real token still works afterwards: nothing above consumed the lease
    assert (
        client.post(
            f"/api/runs/{seeds.leased_run_id}/heartbeat",
            json={"lease_token": seeds.lease_token},
            headers=worker_headers(seeds.rig_name),
        ).status_code
        == 200
    )
    probe.check()


def test_nul_bytes_in_text_are_not_5xx(client: TestClient) -> None:
    """NUL in a text field or text filter never gives a 5xx (PostgreSQL cannot store or compare it; SQLite can)."""
    seeds = seed(client, 0)
    nul = "a\x00b"
    probe = _Probe(client)
    block = [{"reference_id": seeds.reference_id, "repetitions": 1}]
    writes = [
        ("POST", "/api/rigs", {"name": nul}),
        ("POST", "/api/rigs", {"name": "nul-description", "description": nul}),
        ("POST", "/api/rigs", {"name": "nul-link", "kind": "udp", "link_address": nul}),
        ("PATCH", f"/api/rigs/{seeds.rig_id}", {"description": nul}),
        ("PATCH", f"/api/recordings/{seeds.recording_id}", {"name": nul}),
        ("PATCH", f"/api/recordings/{seeds.recording_id}", {"tags": [nul]}),
        ("POST", "/api/references", {"front_fit_id": seeds.fit_id, "name": nul, "scale_to_fit": True}),
        ("POST", "/api/campaigns", {"name": nul, "rig_id": seeds.rig_id, "blocks": block}),
        ("POST", f"/api/campaigns/{seeds.campaign_id}/pause", {"reason": nul}),
        ("POST", "/api/workers/register", {"rig_name": nul, "rig_kind": "sim"}),
        ("POST", "/api/workers/register", {"rig_name": "nul-host", "rig_kind": "sim", "hostname": nul}),
        ("POST", f"/api/recordings/{seeds.recording_id}/fits", {"channel": nul}),
    ]
    for method, path, body in writes:  # a 2xx is fine too where the server strips NUL; a 5xx is the bug
        probe.send(f"{method} {path} {body}", method, path, json=body)
    reads = [
        ("/api/recordings", {"tag": nul}),
        ("/api/recordings", {"surface": nul}),
        (f"/api/recordings/{seeds.recording_id}/fits", {"channel": nul}),
        (f"/api/recordings/{seeds.recording_id}/channels/a%00b/samples", {}),
        (f"/api/recordings/{seeds.recording_id}/export", {"channels": nul}),
    ]
    for path, params in reads:
        probe.send(f"GET {path} {params}", "GET", path, params=params)
    probe.check()


def test_issue_15_five_hundreds_are_4xx(client: TestClient) -> None:
    """Found by probing (issue 15): a segmented fit with a 1e-9 s window tried to allocate 331 GiB; a
    campaign start_at at datetime's ends overflowed. All three are refused with 422 naming the field."""
    seeds = seed(client, 0)
    block = [{"reference_id": seeds.reference_id, "repetitions": 1}]
    r = client.post(
        f"/api/recordings/{seeds.recording_id}/fits",
        json={"channel": seeds.channel_names[0], "segmented": True, "window_s": 1e-9, "overlap_s": 1e-10},
    )
    assert r.status_code == 422, r.text
    assert "window" in r.text
    for start_at in ("9999-12-31T23:59:59Z", "0001-01-01T00:00:00+14:00"):
        body = {"name": "overflow", "rig_id": seeds.rig_id, "blocks": block, "start_at": start_at}
        r = client.post("/api/campaigns", json=body)
        assert r.status_code == 422, (start_at, r.text)
        assert "start_at" in r.text
    # the connection still serves requests afterwards
    assert client.get("/api/health").status_code == 200


def _npz(arrays: dict[str, Any]) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def _hostile_recordings() -> dict[str, bytes]:
    """Run-result uploads a broken or malicious worker could send, by name."""
    from tests.server.runs.lab import make_recording

    good = make_recording(n=200)
    base: dict[str, Any] = {f.name: getattr(good, f.name) for f in fields(good) if f.name != "theta_names"}
    base["theta_names"] = np.array(good.theta_names, dtype=str)

    def variant(**changes: Any) -> bytes:
        return _npz({**base, **changes})

    return {
        "scalar t_s": variant(t_s=np.float64(1.0)),
        "0-d theta_names": variant(theta_names=np.array("f1")),
        "3-d x_m": variant(x_m=np.zeros((200, 2, 5))),
        "t_s of strings": variant(t_s=np.array(["a"] * 200)),
        "8 TB header": _claimed_npz(base),
        "not a zip": b"PK\x03\x04" + b"\x00" * 64,
    }


def _claimed_npz(base: dict[str, Any]) -> bytes:
    """An uncompressed npz whose t_s header promises 10**12 float64 samples (8 TB) but holds 64 bytes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as archive:
        for name, value in base.items():
            if name != "t_s":
                member = io.BytesIO()
                np.save(member, value)
                archive.writestr(f"{name}.npy", member.getvalue())
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(
            header, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)}
        )
        archive.writestr("t_s.npy", header.getvalue() + b"\x00" * 64)
    return buf.getvalue()


def test_hostile_run_recordings_are_4xx(client: TestClient) -> None:
    """Malformed result uploads (bad shapes, 0-d arrays, a header promising 8 TB) are a 422, and the lease survives."""
    seeds = seed(client, 0)
    probe = _Probe(client)
    path = f"/api/runs/{seeds.leased_run_id}/result"
    meta = json.dumps(
        {"lease_token": seeds.lease_token, "status": "completed", "reason": None, "safety_events": []}
    )
    for name, data in _hostile_recordings().items():
        files = {"recording": ("r.npz", data, "application/octet-stream")}
        probe.client_error(f"POST {path} recording: {name}", "POST", path, data={"meta": meta}, files=files)
    status, _ = probe.send(
        "heartbeat after the refused uploads",
        "POST",
        path.replace("/result", "/heartbeat"),
        json={"lease_token": seeds.lease_token},
    )
    if status != 200:
        probe.problems.append(f"the lease did not survive refused uploads: heartbeat {status}")
    probe.check()


def test_reads_of_odd_accepted_recordings_are_not_5xx(client: TestClient) -> None:
    """Whatever result the server accepts, its report and channel export answer without a 5xx (whole body)."""
    from tests.server.runs.lab import make_recording

    good = make_recording(n=200)
    base: dict[str, Any] = {f.name: getattr(good, f.name) for f in fields(good) if f.name != "theta_names"}
    base["theta_names"] = np.array(good.theta_names, dtype=str)
    one = make_recording(n=1)
    odd = {  # raw archives: the server, not the client library, decides what it accepts
        "decreasing t_s": _npz({**base, "t_s": -good.t_s}),
        "constant t_s": _npz({**base, "t_s": np.zeros(200)}),
        "NaN positions": _npz({**base, "x_m": np.full((200, 2), np.nan)}),
        "one tick": one.to_npz_bytes(),
    }
    probe = _Probe(client)
    data = seed_data(client, 0)  # one recording, fit and reference; a leased run of its own per archive
    for index, (name, archive) in enumerate(odd.items()):
        seeds = seed(client, index, data)
        meta = json.dumps(
            {"lease_token": seeds.lease_token, "status": "completed", "reason": None, "safety_events": []}
        )
        files = {"recording": ("r.npz", archive, "application/octet-stream")}
        status, _ = probe.send(
            f"upload {name}",
            "POST",
            f"/api/runs/{seeds.leased_run_id}/result",
            data={"meta": meta},
            files=files,
        )
        if status != 200:
            continue  # refused: fine
        for read in ("report", "channels", "channels?format=csv"):
            probe.send(
                f"GET /api/runs/{{id}}/{read} after {name}", "GET", f"/api/runs/{seeds.leased_run_id}/{read}"
            )
    probe.check()
