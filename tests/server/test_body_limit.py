"""Request body caps (server/body_limit.py): JSON endpoints stop at ROADLAB_MAX_JSON_BYTES, file
uploads at ROADLAB_MAX_UPLOAD_BYTES; 413 with the limit, with or without Content-Length, nothing stored."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Iterator
from typing import Any

import pytest

from server.body_limit import BodySizeLimit, BodyTooLarge, upload_endpoint
from tests.server.runs.lab import Lab, configure, make_recording, make_reference

JSON_CAP = 4096


def _chunked(data: bytes, size: int = 1000) -> Iterator[bytes]:
    """A body without Content-Length (the test client sends a generator chunked)."""
    for i in range(0, len(data), size):
        yield data[i : i + size]


def _rig_body(description_chars: int) -> bytes:
    return json.dumps({"name": "big", "kind": "sim", "description": "d" * description_chars}).encode()


def test_json_bodies_over_the_cap_are_413_with_the_limit_and_store_nothing(client, monkeypatch) -> None:
    configure(monkeypatch, max_json_bytes=JSON_CAP)
    headers = {"content-type": "application/json"}
    over = _rig_body(JSON_CAP)  # one description longer than the whole cap
    assert len(over) > JSON_CAP
    for what, content in (("with Content-Length", over), ("chunked", _chunked(over))):
        r = client.post("/api/rigs", content=content, headers=headers)
        assert r.status_code == 413, what
        detail = r.json()["detail"]
        assert f"limit of {JSON_CAP} bytes" in detail and "ROADLAB_MAX_JSON_BYTES" in detail, what
    assert client.get("/api/rigs").json()["total"] == 0

    # just under the cap (the description limit is 2000 characters, so stay inside it): accepted
    under = _rig_body(1900)
    assert len(under) <= JSON_CAP
    r = client.post("/api/rigs", content=_chunked(under), headers=headers)
    assert r.status_code == 201, r.text


def test_the_route_not_the_content_type_picks_the_cap(client, monkeypatch) -> None:
    """A multipart body sent to a JSON endpoint gets the JSON cap, not the upload one."""
    configure(monkeypatch, max_json_bytes=JSON_CAP)
    r = client.post("/api/rigs", files={"file": ("a.bin", b"x" * (2 * JSON_CAP), "application/octet-stream")})
    assert r.status_code == 413 and "ROADLAB_MAX_JSON_BYTES" in r.json()["detail"]


def test_uploads_have_their_own_cap_above_the_json_cap(client, monkeypatch) -> None:
    """Recording and result uploads larger than the JSON cap are accepted; past max_upload_bytes
    a result upload is 413, stores nothing, and the lease survives for the real upload."""
    lab = Lab(client)
    rig = lab.rig()
    run = lab.run(rig["id"], make_reference())
    claim = lab.claim(lab.register())
    assert claim is not None and claim["run"]["id"] == run["id"]
    token = claim["lease_token"]
    assert lab.start(run["id"], token).status_code == 200
    recording = make_recording(n=3000).to_npz_bytes()
    configure(monkeypatch, max_json_bytes=JSON_CAP, max_upload_bytes=len(recording) // 2)
    assert len(recording) > JSON_CAP

    r = lab.upload(run["id"], token, recording=recording)
    assert r.status_code == 413 and "ROADLAB_MAX_UPLOAD_BYTES" in r.json()["detail"]
    assert lab.heartbeat(run["id"], token).status_code == 200  # lease intact
    assert client.get(f"/api/runs/{run['id']}/report").status_code == 404  # nothing stored

    configure(monkeypatch, max_json_bytes=JSON_CAP, max_upload_bytes=10 * len(recording))
    r = lab.upload(run["id"], token, recording=recording)
    assert r.status_code == 200, r.text
    assert lab.get_run(run["id"])["state"] == "completed"

    csv = b"t,az\n" + b"".join(f"{i / 100},{i * 0.001}\n".encode() for i in range(2000))
    assert len(csv) > JSON_CAP
    r = client.post("/api/recordings", files={"file": ("ride.csv", csv, "text/csv")})
    assert r.status_code == 201, r.text


# ---- the middleware alone, with a stand-in app ---------------------------------------------------


def _drive(endpoint: Any, headers: list[tuple[bytes, bytes]], chunks: list[bytes]) -> tuple[int, list[str]]:
    """Run BodySizeLimit around an app that reads the whole body; (bytes read, receive log)."""
    log: list[str] = []
    pending = list(chunks)

    async def receive() -> dict[str, Any]:
        log.append("receive")
        body = pending.pop(0)
        return {"type": "http.request", "body": body, "more_body": bool(pending)}

    read = 0

    async def app(scope: dict[str, Any], rcv: Any, _send: Any) -> None:
        nonlocal read
        scope["endpoint"] = endpoint  # what the router does before the endpoint reads the body
        more = True
        while more:
            message = await rcv()
            read += len(message["body"])
            more = message["more_body"]

    scope = {"type": "http", "headers": headers}
    asyncio.run(BodySizeLimit(app)(scope, receive, None))  # type: ignore[arg-type]
    return read, log


def test_a_declared_length_over_the_cap_is_refused_before_reading(monkeypatch) -> None:
    configure(monkeypatch, max_json_bytes=100)
    with pytest.raises(BodyTooLarge) as err:
        _drive(object(), [(b"content-length", b"101")], [b"x" * 101])
    assert err.value.status_code == 413 and "of 101 bytes" in str(err.value.detail)
    assert err.value.detail.endswith("(ROADLAB_MAX_JSON_BYTES)")


def test_the_count_not_the_header_decides(monkeypatch) -> None:
    """A body longer than it declared (or undeclared) is cut off at the chunk that passes the cap."""
    configure(monkeypatch, max_json_bytes=100)
    for headers in ([(b"content-length", b"10")], []):
        log: list[str] = []
        with pytest.raises(BodyTooLarge):
            _, log = _drive(object(), headers, [b"x" * 60, b"x" * 60, b"x" * 60])
    read, log = _drive(object(), [], [b"x" * 50, b"x" * 50])
    assert read == 100 and log == ["receive", "receive"]  # exactly the cap is fine


def test_upload_endpoints_get_the_upload_cap(monkeypatch) -> None:
    configure(monkeypatch, max_json_bytes=100, max_upload_bytes=1000)

    @upload_endpoint
    def upload() -> None: ...

    read, _ = _drive(upload, [(b"content-length", b"900")], [b"x" * 900])
    assert read == 900
    with pytest.raises(BodyTooLarge) as err:
        _drive(upload, [], [b"x" * 600, b"x" * 600])
    assert "limit of 1000 bytes" in str(err.value.detail)


def test_no_413_once_the_response_has_started(monkeypatch) -> None:
    """A streaming response (ASGI spec 2.3) reads the request while it sends, to notice a disconnect:
    a GET declaring a huge body must not be cut off mid-download (it raised after the 200 before)."""
    configure(monkeypatch, max_json_bytes=100)
    sent: list[str] = []
    messages = iter(
        [{"type": "http.request", "body": b"x" * 500, "more_body": False}, {"type": "http.disconnect"}]
    )

    async def receive() -> dict[str, Any]:
        return next(messages)

    async def send(message: dict[str, Any]) -> None:
        sent.append(message["type"])

    async def streaming_app(scope: dict[str, Any], rcv: Any, snd: Any) -> None:
        scope["endpoint"] = object()
        await snd({"type": "http.response.start", "status": 200, "headers": []})
        await rcv()  # the disconnect listener
        await snd({"type": "http.response.body", "body": b"data", "more_body": False})

    scope = {"type": "http", "headers": [(b"content-length", b"10000000000")]}
    asyncio.run(BodySizeLimit(streaming_app)(scope, receive, send))  # type: ignore[arg-type]
    assert sent == ["http.response.start", "http.response.body"]
