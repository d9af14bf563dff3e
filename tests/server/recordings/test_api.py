"""Recordings REST API on SQLite and PostgreSQL (the `client` fixture runs both)."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from sqlalchemy import func, select, text

from server.recordings.readers import read_recording

BELGIAN = "belgian-block-rpc3/belgian_block_20kph_pass02.rsp"
G = 9.80665


def csv_bytes(n: int = 512, rate: float = 256.0, seed: int = 0, irregular: bool = False) -> bytes:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    if irregular:
        t = np.cumsum(rng.uniform(0.5, 1.5, n)) / rate
    front = np.sin(2 * np.pi * 10 * t) + 0.1 * rng.normal(size=n)
    rear = np.cos(2 * np.pi * 10 * t)
    lines = ["time [s],az_front [g],az_rear [m/s^2]"] + [
        f"{a:.6f},{b:.6f},{c:.6f}" for a, b, c in zip(t, front, rear, strict=True)
    ]
    return ("\n".join(lines) + "\n").encode()


def upload(client, content: bytes, filename: str = "ride.csv", **fields):  # type: ignore[no-untyped-def]
    return client.post(
        "/api/recordings", files={"file": (filename, content)}, data={k: str(v) for k, v in fields.items()}
    )


def counts(client) -> tuple[int, int, int]:  # type: ignore[no-untyped-def]
    from server.db import new_session
    from server.recordings.models import ChannelData, Recording, RecordingChannel

    with new_session() as s:
        return tuple(
            s.scalar(select(func.count()).select_from(m)) or 0
            for m in (Recording, RecordingChannel, ChannelData)
        )  # type: ignore[return-value]


def test_upload_rpc3_read_back(client, shared_data: Path) -> None:  # type: ignore[no-untyped-def]
    data = (shared_data / BELGIAN).read_bytes()
    r = upload(
        client,
        data,
        "belgian.rsp",
        name="Belgian block 20 km/h",
        road_surface="cobblestones",
        speed_m_s=5.556,
        tags="proving ground,belgian",
        vehicle="3-axle truck",
        sensor_locations='{"WFT1@LF_Z_Acceler.RN_1": "front left axle"}',
    )
    assert r.status_code == 201, r.text
    body = r.json()
    assert body["format"] == "rpc3" and body["road_surface"] == "cobblestones"
    assert body["tags"] == ["proving ground", "belgian"]
    assert body["sensor_locations"] == {"WFT1@LF_Z_Acceler.RN_1": "front left axle"}
    assert body["size_bytes"] == len(data)
    assert "padding_stripped" in body["quality"]["flags"]
    assert body["file_metadata"]["padding_stripped_points"] == 112
    parsed = read_recording(shared_data / BELGIAN, "b.rsp")
    assert len(body["channels"]) == 6
    for ch, ref in zip(body["channels"], parsed.channels, strict=True):
        assert ch["name"] == ref.name and ch["unit"] == "m/s^2" and ch["original_unit"] == "g"
        assert ch["n_samples"] == 76688 and ch["sample_rate_hz"] == 256.0 and ch["uniform"]
        assert ch["stats"]["max"] == pytest.approx(ref.samples.max(), rel=1e-12)
        assert ch["stats"]["std"] == pytest.approx(ref.samples.std(), rel=1e-12)
        assert ch["header_stats"]["std"] == pytest.approx(ref.header_stats["std"])
    from server.db import new_session
    from server.recordings.service import load_channel

    with new_session() as s:
        loaded = load_channel(s, body["id"], parsed.channels[0].name)
    samples, rate, unit, time_s = loaded
    assert rate == 256.0 and unit == "m/s^2" and time_s is None
    np.testing.assert_array_equal(samples, parsed.channels[0].samples.astype(np.float32))
    got = client.get(f"/api/recordings/{body['id']}").json()
    assert got["channels"] == body["channels"] and got["quality"] == body["quality"]


def test_duplicate_upload_is_409_with_existing_id(client) -> None:  # type: ignore[no-untyped-def]
    first = upload(client, csv_bytes())
    assert first.status_code == 201
    again = upload(client, csv_bytes(), "other-name.csv")
    assert again.status_code == 409
    assert again.json()["detail"]["existing_id"] == first.json()["id"]
    assert counts(client)[0] == 1


def test_mdf4_and_mat_uploads(client, shared_data: Path) -> None:  # type: ignore[no-untyped-def]
    r = upload(client, (shared_data / "mdf4-asam-examples/Vector_SingleDZ_Deflate.mf4").read_bytes(), "x.mf4")
    assert r.status_code == 201, r.text
    assert [c["name"] for c in r.json()["channels"]] == ["Sine data", "Sawtooth data", "Triangle data"]
    buf = io.BytesIO()
    scipy.io.savemat(buf, {"az_g": np.linspace(-1, 1, 100), "fs": 50.0})
    m = upload(client, buf.getvalue(), "ride.mat")
    assert m.status_code == 201, m.text
    ch = m.json()["channels"][0]
    assert ch["unit"] == "m/s^2" and ch["stats"]["max"] == pytest.approx(G)


def test_list_pagination_and_filters(client) -> None:  # type: ignore[no-untyped-def]
    for i, (surface, tags) in enumerate(
        [
            ("asphalt", "smooth"),
            ("cobblestones", "rough,belgian"),
            ("Cobblestones", "rough"),
            ("paving stones", ""),
        ]
    ):
        assert (
            upload(client, csv_bytes(seed=i), f"r{i}.csv", road_surface=surface, tags=tags).status_code == 201
        )
    page = client.get("/api/recordings?limit=3&offset=0").json()
    assert page["total"] == 4 and len(page["items"]) == 3 and page["limit"] == 3
    rest = client.get("/api/recordings?limit=3&offset=3").json()
    assert len(rest["items"]) == 1
    ids = [x["id"] for x in page["items"] + rest["items"]]
    assert ids == sorted(ids, reverse=True) and len(set(ids)) == 4
    assert client.get("/api/recordings?surface=cobblestones").json()["total"] == 2
    assert client.get("/api/recordings?tag=rough").json()["total"] == 2
    assert client.get("/api/recordings?tag=rou").json()["total"] == 0  # whole tags only
    assert client.get("/api/recordings?tag=belgian&surface=COBBLESTONES").json()["total"] == 1
    assert client.get("/api/recordings?limit=0").status_code == 422


def test_patch_and_404(client) -> None:  # type: ignore[no-untyped-def]
    rid = upload(client, csv_bytes()).json()["id"]
    r = client.patch(
        f"/api/recordings/{rid}",
        json={"notes": "rear shock replaced", "tags": ["a", "a", "b"], "speed_m_s": 8.3},
    )
    assert r.status_code == 200
    assert (
        r.json()["notes"] == "rear shock replaced"
        and r.json()["tags"] == ["a", "b"]
        and r.json()["speed_m_s"] == 8.3
    )
    assert client.patch(f"/api/recordings/{rid}", json={"speed_m_s": -1}).status_code == 422
    assert (
        client.patch(f"/api/recordings/{rid}", json={"sensor_locations": {"nope": "frame"}}).status_code
        == 422
    )
    assert (
        client.patch(
            f"/api/recordings/{rid}", json={"sensor_locations": {"az_front": "front axle"}}
        ).status_code
        == 200
    )
    assert client.patch(f"/api/recordings/{rid}", json={"bogus": 1}).status_code == 422
    assert client.get("/api/recordings/99999").status_code == 404
    assert client.patch("/api/recordings/99999", json={"notes": "x"}).status_code == 404
    assert client.delete("/api/recordings/99999").status_code == 404


def _insert_dependent_fit(recording_id: int) -> None:
    """A row in the fits table (owned by the fits domain), filled generically from its reflected columns."""
    from sqlalchemy import JSON, Boolean, Float, Integer, MetaData, String, Table, Text

    from server.db import get_engine, utcnow

    engine = get_engine()
    fits = Table("fits", MetaData(), autoload_with=engine)
    row: dict[str, object] = {}
    for col in fits.columns:
        if col.primary_key or col.nullable or col.server_default is not None:
            continue
        t = col.type
        if col.name == "recording_id":
            row[col.name] = recording_id
        elif isinstance(t, Boolean):
            row[col.name] = False
        elif isinstance(t, Integer):
            row[col.name] = 0
        elif isinstance(t, Float):
            row[col.name] = 0.0
        elif isinstance(t, (String, Text)):
            row[col.name] = "x"
        elif isinstance(t, JSON):
            row[col.name] = {}
        else:
            row[col.name] = utcnow()
    with engine.begin() as conn:
        conn.execute(fits.insert().values(**row))


def test_delete_refused_while_a_fit_depends_on_it(client) -> None:  # type: ignore[no-untyped-def]
    rid = upload(client, csv_bytes()).json()["id"]
    _insert_dependent_fit(rid)
    r = client.delete(f"/api/recordings/{rid}")
    assert r.status_code == 409 and r.json()["detail"]["dependents"] == {"fits": 1}
    assert client.get(f"/api/recordings/{rid}").status_code == 200
    from server.db import get_engine

    with get_engine().begin() as conn:
        conn.execute(text("DELETE FROM fits WHERE recording_id = :r"), {"r": rid})
    assert client.delete(f"/api/recordings/{rid}").status_code == 204
    assert client.get(f"/api/recordings/{rid}").status_code == 404
    assert counts(client) == (0, 0, 0)


def test_any_table_with_a_foreign_key_blocks_delete(client) -> None:  # type: ignore[no-untyped-def]
    """Dependents are read from the database's foreign keys: a table no domain module knows counts too."""
    from server.db import get_engine

    rid = upload(client, csv_bytes()).json()["id"]
    with get_engine().begin() as conn:
        conn.execute(
            text(
                "CREATE TABLE lab_notes (id INTEGER PRIMARY KEY, recording_id INTEGER REFERENCES recordings (id))"
            )
        )
        conn.execute(text("INSERT INTO lab_notes (id, recording_id) VALUES (1, :r), (2, :r)"), {"r": rid})
    r = client.delete(f"/api/recordings/{rid}")
    assert r.status_code == 409 and r.json()["detail"]["dependents"] == {"lab_notes": 2}
    assert "2 lab_notes" in r.json()["detail"]["message"]
    with get_engine().begin() as conn:
        conn.execute(text("DROP TABLE lab_notes"))
    assert client.delete(f"/api/recordings/{rid}").status_code == 204


def test_irregular_upload_keeps_time_and_resample_option(client) -> None:  # type: ignore[no-untyped-def]
    raw = csv_bytes(n=400, irregular=True)
    r = upload(client, raw, "phone.csv")
    assert r.status_code == 201
    ch = r.json()["channels"][0]
    assert not ch["uniform"] and "irregular_time" in r.json()["quality"]["flags"]
    rid = r.json()["id"]
    s = client.get(f"/api/recordings/{rid}/channels/az_front/samples?max_points=10000").json()
    expected_t = np.loadtxt(io.BytesIO(raw), delimiter=",", skiprows=1)[:, 0]
    np.testing.assert_allclose(s["t"], expected_t, atol=1e-12)
    u = upload(client, raw.replace(b"time [s]", b"time  [s]"), "phone2.csv", resample="true")
    assert u.status_code == 201
    assert u.json()["channels"][0]["uniform"] and "resampled" in u.json()["quality"]["flags"]
    assert "irregular_time" in u.json()["quality"]["flags"]


def test_samples_window_and_envelope(client, shared_data: Path) -> None:  # type: ignore[no-untyped-def]
    rid = upload(client, (shared_data / BELGIAN).read_bytes(), "b.rsp").json()["id"]
    ref = read_recording(shared_data / BELGIAN, "b.rsp").channels[0]
    x32 = ref.samples.astype(np.float32).astype(float)
    url = f"/api/recordings/{rid}/channels/{ref.name}/samples"
    full = client.get(url, params={"max_points": 500}).json()
    assert full["decimated"] and len(full["t"]) <= 500 and full["n_samples"] == ref.n_samples
    assert max(full["max"]) == x32.max() and min(full["min"]) == x32.min()
    assert full["unit"] == "m/s^2"
    win = client.get(url, params={"start": 10.0, "end": 20.0, "max_points": 100000}).json()
    assert not win["decimated"] and win["n_samples"] == 10 * 256 + 1
    assert win["t"][0] == 10.0 and win["t"][-1] == 20.0
    np.testing.assert_array_equal(win["value"], x32[2560:5121])
    late = client.get(url, params={"start": 299.0}).json()  # spans the chunk boundary? no; near the end
    assert late["t"][-1] == pytest.approx((ref.n_samples - 1) / 256)
    assert client.get(url, params={"start": 5, "end": 1}).status_code == 422
    assert client.get(f"/api/recordings/{rid}/channels/nope/samples").status_code == 404


def test_export_csv_and_rpc3_round_trip(client, shared_data: Path) -> None:  # type: ignore[no-untyped-def]
    rid = upload(client, (shared_data / BELGIAN).read_bytes(), "b.rsp").json()["id"]
    ref = read_recording(shared_data / BELGIAN, "b.rsp")
    r = client.get(f"/api/recordings/{rid}/export?format=rpc3")
    assert r.status_code == 200
    back = read_recording(io.BytesIO(r.content), "export.rsp")
    assert back.metadata["DATA_TYPE"] == "FLOATING_POINT"
    assert (
        back.metadata["measured_points"] == int(back.metadata["SAMPLES"]) == 76688
    )  # SAMPLES decides, not the hold rule
    for a, b in zip(back.channels, ref.channels, strict=True):
        assert a.name == b.name and a.unit == "m/s^2" and a.sample_rate_hz == 256.0
        np.testing.assert_array_equal(a.samples, b.samples.astype(np.float32))
    q = client.get(f"/api/recordings/{rid}/export?format=rpc3&rpc3_data_type=int16")
    back16 = read_recording(io.BytesIO(q.content), "export.rsp")
    for a, b in zip(back16.channels, ref.channels, strict=True):
        step = np.abs(b.samples).max() / 32752
        np.testing.assert_allclose(a.samples, b.samples, atol=0.51 * step + 1e-5 * step)
    c = client.get(
        f"/api/recordings/{rid}/export?format=csv&channels=WFT1@LF_Z_Acceler.RN_1,WFT1@RF_Z_Acceler.RN_1"
    )
    assert c.status_code == 200 and c.headers["content-type"].startswith("text/csv")
    again = read_recording(io.BytesIO(c.content), "again.csv")
    assert [ch.name for ch in again.channels] == ["WFT1@LF_Z_Acceler.RN_1", "WFT1@RF_Z_Acceler.RN_1"]
    np.testing.assert_allclose(
        again.channels[0].samples, ref.channels[0].samples.astype(np.float32), rtol=1e-8, atol=1e-12
    )
    assert again.channels[0].sample_rate_hz == pytest.approx(256.0, rel=1e-9)
    assert client.get(f"/api/recordings/{rid}/export?format=xlsx").status_code == 422
    assert client.get(f"/api/recordings/{rid}/export?channels=nope").status_code == 404


def test_export_refuses_mixed_time_bases(client, shared_data: Path) -> None:  # type: ignore[no-untyped-def]
    rid = upload(client, (shared_data / "mdf4-asam-examples/Vector_CANape.MF4").read_bytes(), "c.mf4").json()[
        "id"
    ]
    r = client.get(f"/api/recordings/{rid}/export?format=csv")
    assert r.status_code == 422 and "separately" in r.json()["detail"]
    ok = client.get(f"/api/recordings/{rid}/export?format=csv&channels=channel1,channel2")
    assert ok.status_code == 200


def _multipart(content: bytes, filename: str = "big.csv") -> tuple[bytes, str]:
    boundary = "roadlabtestboundary"
    body = (
        (
            f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="{filename}"\r\n'
            "Content-Type: text/csv\r\n\r\n"
        ).encode()
        + content
        + f"\r\n--{boundary}--\r\n".encode()
    )
    return body, f"multipart/form-data; boundary={boundary}"


def test_size_limit_413_with_and_without_content_length(client, monkeypatch: pytest.MonkeyPatch) -> None:  # type: ignore[no-untyped-def]
    from server.config import get_settings

    monkeypatch.setenv("ROADLAB_MAX_UPLOAD_BYTES", "20000")
    get_settings.cache_clear()
    big = csv_bytes(n=2000)
    assert len(big) > 20000
    assert upload(client, big).status_code == 413
    body, ctype = _multipart(big)

    def chunks():  # type: ignore[no-untyped-def]
        for i in range(0, len(body), 4096):
            yield body[i : i + 4096]

    r = client.post("/api/recordings", content=chunks(), headers={"content-type": ctype})
    assert r.status_code == 413
    small, ctype2 = _multipart(csv_bytes(n=100), "small.csv")
    lying = client.post("/api/recordings", content=iter([small]), headers={"content-type": ctype2})
    assert lying.status_code == 201  # under the limit, chunked, no Content-Length
    assert counts(client)[0] == 1
    get_settings.cache_clear()


def test_malformed_bodies_are_4xx(client) -> None:  # type: ignore[no-untyped-def]
    assert client.post("/api/recordings", json={"file": "x"}).status_code == 415
    body, ctype = _multipart(csv_bytes(n=50))
    assert (
        client.post(
            "/api/recordings", content=body[: len(body) // 2], headers={"content-type": ctype}
        ).status_code
        == 422
    )
    assert (
        client.post("/api/recordings", content=b"garbage", headers={"content-type": ctype}).status_code == 422
    )
    assert upload(client, csv_bytes(), "r.csv", speed_m_s="fast").status_code == 422
    assert upload(client, csv_bytes(), "r.csv", unknown_field="1").status_code == 422
    assert upload(client, csv_bytes(), "../../etc/passwd.csv").json()["original_filename"] == "passwd.csv"
    assert upload(client, b"", "empty.csv").status_code == 422
    assert upload(client, csv_bytes(seed=5), "r.exe").status_code == 415
    assert counts(client)[0] == 1


def test_failure_while_storing_leaves_nothing(
    client, monkeypatch: pytest.MonkeyPatch, shared_data: Path
) -> None:  # type: ignore[no-untyped-def]
    from server.recordings import service

    original = service._store_channel_data
    calls = {"n": 0}

    def failing(session, channel_id, chunks):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        if calls["n"] == 3:
            raise RuntimeError("disk full (simulated)")
        original(session, channel_id, chunks)

    monkeypatch.setattr(service, "_store_channel_data", failing)
    with pytest.raises(RuntimeError, match="simulated"):
        upload(client, (shared_data / BELGIAN).read_bytes(), "b.rsp")
    assert counts(client) == (0, 0, 0)
    monkeypatch.setattr(service, "_store_channel_data", original)
    assert upload(client, (shared_data / BELGIAN).read_bytes(), "b.rsp").status_code == 201


def test_client_disconnect_mid_stream_leaves_nothing(client) -> None:  # type: ignore[no-untyped-def]
    import anyio

    body, ctype = _multipart(csv_bytes(n=3000))
    parts = [body[: len(body) // 3], body[len(body) // 3 : 2 * len(body) // 3]]
    sent: list[dict] = []

    async def run(disconnect: bool) -> None:
        queue = list(parts)

        async def receive():  # type: ignore[no-untyped-def]
            if queue:
                return {"type": "http.request", "body": queue.pop(0), "more_body": True}
            if disconnect:
                return {"type": "http.disconnect"}
            raise ConnectionResetError("peer reset (simulated)")

        async def send(message):  # type: ignore[no-untyped-def]
            sent.append(message)

        scope = {
            "type": "http",
            "asgi": {"version": "3.0"},
            "http_version": "1.1",
            "method": "POST",
            "scheme": "http",
            "path": "/api/recordings",
            "raw_path": b"/api/recordings",
            "query_string": b"",
            "headers": [(b"content-type", ctype.encode()), (b"host", b"testserver")],
            "client": ("127.0.0.1", 1),
            "server": ("testserver", 80),
            "root_path": "",
        }
        with contextlib.suppress(ConnectionResetError):
            await client.app(scope, receive, send)

    import os

    counts(client)  # open the pooled DB connection now, so it is not counted as a leak
    fds_before = {f: os.path.realpath(f"/proc/self/fd/{f}") for f in os.listdir("/proc/self/fd")}
    anyio.run(run, True)
    starts = [m for m in sent if m["type"] == "http.response.start"]
    assert all(m["status"] < 500 for m in starts)
    anyio.run(run, False)
    assert counts(client) == (0, 0, 0)
    # the half-received upload's temporary file was closed (it never had a name on disk)
    fds_after = {f: os.path.realpath(f"/proc/self/fd/{f}") for f in os.listdir("/proc/self/fd")}
    new = {f: p for f, p in fds_after.items() if fds_before.get(f) != p}
    assert not [p for p in new.values() if "tmp" in p or "(deleted)" in p], new


def test_text_that_cannot_be_stored_is_4xx_on_both_backends(client) -> None:  # type: ignore[no-untyped-def]
    long_name = "a" * 250
    r = upload(client, f"t,{long_name}\n0,1\n1,2\n".encode(), "long.csv")
    assert r.status_code == 422 and "longer than 200" in r.json()["detail"]
    r = upload(client, b"t,az [" + b"m" * 60 + b"]\n0,1\n1,2\n", "unit.csv")
    assert r.status_code == 422
    padding = "x" * 70_000  # past the 64 KiB binary sniff
    r = upload(client, f"t,{padding}\x00\n0,1\n1,2\n".encode(), "nul.csv")
    assert r.status_code == 422
    assert upload(client, csv_bytes(), "ok.csv", notes="bad\x00note").status_code == 422
    rid = upload(client, csv_bytes(), "ok.csv").json()["id"]
    assert client.patch(f"/api/recordings/{rid}", json={"tags": ["a\u0000b"]}).status_code == 422
    assert client.patch(f"/api/recordings/{rid}", json={"notes": "fine"}).status_code == 200


def test_extreme_but_finite_values_store_and_read(client) -> None:  # type: ignore[no-untyped-def]
    r = upload(client, b"t,az\n0,1e30\n1,3e30\n2,-1e30\n", "big.csv")
    assert r.status_code == 201, r.text
    stats = r.json()["channels"][0]["stats"]
    assert stats["max"] == 3e30 and stats["rms"] == pytest.approx(np.sqrt((1 + 9 + 1) / 3) * 1e30)
    s = client.get(f"/api/recordings/{r.json()['id']}/channels/az/samples")
    assert s.status_code == 200 and s.json()["max"][1] == pytest.approx(3e30, rel=1e-6)
    too_big = upload(client, b"t,az\n0,1e308\n1,1.7e308\n2,-1e308\n", "huge.csv")
    assert too_big.status_code == 422 and "float32" in too_big.json()["detail"]


def test_sqlite_write_lock_is_free_while_the_upload_is_parsed(
    sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Workers heartbeat while big files are parsed: the upload must not hold SQLite's write lock then."""
    import sqlite3

    from server.main import create_app
    from server.migrate import upgrade
    from server.recordings import service
    from tests.auth_support import signed_in_client

    upgrade(sqlite_url)
    db_path = sqlite_url.removeprefix("sqlite:///")
    real = service.call_in_child  # the parse runs in a child process: probe as it is handed over
    seen: list[str] = []

    def probing_reader(*args, **kwargs):  # type: ignore[no-untyped-def]
        other = sqlite3.connect(db_path, timeout=0.2, isolation_level=None)
        try:
            other.execute("BEGIN IMMEDIATE")  # fails with 'database is locked' if the request holds it
            other.execute("ROLLBACK")
            seen.append("free")
        finally:
            other.close()
        return real(*args, **kwargs)

    monkeypatch.setattr(service, "call_in_child", probing_reader)  # the upload use case lives in the service
    with signed_in_client(create_app()) as c:
        first = upload(c, csv_bytes(seed=1))
        assert first.status_code == 201
        assert upload(c, csv_bytes(seed=1)).status_code == 409  # the pre-check still answers early
    assert seen == ["free"]


def test_hostile_form_fields(client) -> None:  # type: ignore[no-untyped-def]
    deep = "[" * 30_000 + "]" * 30_000
    assert upload(client, csv_bytes(), "a.csv", tags=deep).status_code == 422
    assert upload(client, csv_bytes(), "a.csv", sensor_locations="{" * 30_000).status_code == 422
    assert upload(client, csv_bytes(), "a.csv", sensor_locations="[1, 2]").status_code == 422
    assert upload(client, csv_bytes(), "a.csv", tags="[1, 2]").status_code == 422
    assert (
        upload(client, csv_bytes(), "a.csv", notes="x" * 70_000).status_code == 422
    )  # over 64 KiB per field
    assert counts(client)[0] == 0


def test_multi_chunk_storage_and_windows_across_chunk_boundaries(
    client, monkeypatch: pytest.MonkeyPatch, shared_data: Path
) -> None:  # type: ignore[no-untyped-def]
    from server.recordings import codec, service

    monkeypatch.setattr(codec, "CHUNK_SAMPLES", 1000)  # 77 chunks per channel instead of one
    # ...which a parse in a child process would not see: parse in this process instead
    monkeypatch.setattr(service, "call_in_child", lambda fn, *args, what: fn(*args))
    rid = upload(client, (shared_data / BELGIAN).read_bytes(), "b.rsp").json()["id"]
    ref = read_recording(shared_data / BELGIAN, "b.rsp").channels[3]
    x32 = ref.samples.astype(np.float32).astype(float)
    from server.db import new_session
    from server.recordings.models import ChannelData
    from server.recordings.service import load_channel

    with new_session() as s:
        assert s.scalar(select(func.count()).select_from(ChannelData)) == 6 * 77
        np.testing.assert_array_equal(load_channel(s, rid, ref.name).samples, x32)
    url = f"/api/recordings/{rid}/channels/{ref.name}/samples"
    win = client.get(
        url, params={"start": 3.9, "end": 11.8, "max_points": 100000}
    ).json()  # samples 999..3020
    i0, i1 = int(np.ceil(3.9 * 256)), int(np.floor(11.8 * 256))
    np.testing.assert_array_equal(win["value"], x32[i0 : i1 + 1])
    np.testing.assert_allclose(win["t"], np.arange(i0, i1 + 1) / 256.0)
    irregular = upload(client, csv_bytes(n=2500, irregular=True), "irr.csv").json()["id"]
    full = client.get(
        f"/api/recordings/{irregular}/channels/az_rear/samples", params={"max_points": 100000}
    ).json()
    assert full["n_samples"] == 2500 and np.all(np.diff(full["t"]) > 0)
