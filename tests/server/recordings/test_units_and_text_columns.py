"""Units given at upload and corrected later, CSV text columns, rails by the histogram (issue 11)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.server.recordings.test_api import upload

G = 9.80665


def phone_csv(
    n: int = 4000, rate: float = 100.0, rail_g: float = 8.0, seed: int = 3
) -> tuple[bytes, np.ndarray]:
    """A phone logger's export: device-id text column, time in ms, AccZ in g without a unit,
    single samples at the sensor's +-8 g rail (no runs of equal samples)."""
    rng = np.random.default_rng(seed)
    t_ms = np.arange(n) * 1000.0 / rate
    acc = 3.0 * rng.standard_normal(n)
    acc = np.clip(acc, -rail_g, rail_g)
    # make sure the rail hits are single samples: the detector of runs would see nothing
    lines = ["ID,time_ms,AccZ,AccX"] + [
        f"{'Abj' if i % 2 else 'HS'},{t:.1f},{a:.5f},{0.1 * a:.5f}"
        for i, (t, a) in enumerate(zip(t_ms, acc, strict=True))
    ]
    return ("\n".join(lines) + "\n").encode(), acc


def test_text_column_skipped_and_listed(client) -> None:  # type: ignore[no-untyped-def]
    content, _ = phone_csv(400)
    r = upload(client, content, "phone.csv")
    assert r.status_code == 201, r.text
    rec = r.json()
    assert [c["name"] for c in rec["channels"]] == ["AccZ", "AccX"]
    assert rec["file_metadata"]["skipped_columns"] == [
        {"name": "ID", "column": 1, "reason": "text", "example": "HS"}
    ]


def test_text_value_inside_numeric_column_is_still_refused(client) -> None:  # type: ignore[no-untyped-def]
    lines = ["t,az"] + [f"{i / 100},{i}" for i in range(100)] + ["1.0,oops"]
    r = upload(client, ("\n".join(lines) + "\n").encode(), "bad.csv")
    assert r.status_code == 422
    assert "unparseable number 'oops' at line 102, column 2 ('az')" in r.json()["detail"]


def test_units_at_upload_star_and_named(client) -> None:  # type: ignore[no-untyped-def]
    content, acc = phone_csv(1000)
    r = upload(client, content, "phone.csv", units=json.dumps({"*": "g", "AccX": "m/s^2"}))
    assert r.status_code == 201, r.text
    rec = r.json()
    ch = {c["name"]: c for c in rec["channels"]}
    assert ch["AccZ"]["unit"] == "m/s^2" and ch["AccZ"]["original_unit"] == "g" and ch["AccZ"]["unit_known"]
    assert ch["AccZ"]["stats"]["max"] == pytest.approx(acc.max() * G, rel=1e-5)
    assert ch["AccX"]["original_unit"] == "m/s^2"
    assert ch["AccX"]["stats"]["max"] == pytest.approx(0.1 * acc.max(), rel=1e-4)
    assert "unknown_unit" not in rec["quality"]["flags"]
    given = {g["channel"]: g for g in rec["file_metadata"]["units_given"]}
    assert given["AccZ"]["factor"] == G and given["AccZ"]["file_unit"] == ""


def test_units_refused_with_reasons(client) -> None:  # type: ignore[no-untyped-def]
    content, _ = phone_csv(200, seed=9)
    r = upload(client, content, "phone.csv", units=json.dumps({"AccY": "g"}))
    assert r.status_code == 422 and "AccY" in r.json()["detail"] and "AccZ" in r.json()["detail"]
    r = upload(client, content, "phone.csv", units=json.dumps({"*": "furlongs"}))
    assert r.status_code == 422 and "unknown unit 'furlongs'" in r.json()["detail"]
    r = upload(client, content, "phone.csv", units="{not json")
    assert r.status_code == 422 and "units: not a JSON object" in r.json()["detail"]


def test_patch_channel_unit_converts_records_and_flags_fits_stale(client) -> None:  # type: ignore[no-untyped-def]
    content, acc = phone_csv(3000, seed=5)
    rec = upload(client, content, "phone.csv").json()
    rid = rec["id"]
    assert "unknown_unit" in rec["quality"]["flags"]
    fit = client.post(
        f"/api/recordings/{rid}/fits", json={"channel": "AccZ", "start_s": 0, "end_s": 10, "k": 10}
    )
    assert fit.status_code == 201, fit.text
    assert fit.json()["stale"] is None
    before = client.get(f"/api/recordings/{rid}/channels/AccZ/samples", params={"max_points": 100000}).json()

    r = client.patch(f"/api/recordings/{rid}/channels/AccZ", json={"unit": "g"})
    assert r.status_code == 200, r.text
    assert r.json()["unit"] == "m/s^2" and r.json()["original_unit"] == "g"
    after = client.get(f"/api/recordings/{rid}/channels/AccZ/samples", params={"max_points": 100000}).json()
    np.testing.assert_allclose(np.array(after["value"]), np.array(before["value"]) * G, rtol=1e-6)
    assert after["unit"] == "m/s^2"

    rec = client.get(f"/api/recordings/{rid}").json()
    change = rec["file_metadata"]["unit_changes"][-1]
    assert change["channel"] == "AccZ" and change["from_unit"] == "" and change["to_unit"] == "g"
    assert change["factor_applied"] == pytest.approx(G)
    q = next(c for c in rec["quality"]["channels"] if c["name"] == "AccZ")
    assert q["unit_known"] and "unknown_unit" not in q["flags"]
    stale = client.get(f"/api/fits/{fit.json()['id']}").json()["stale"]
    assert stale and "fit again" in stale["reason"]
    listed = client.get(f"/api/recordings/{rid}/fits").json()["items"]
    assert listed[0]["stale"]["to_unit"] == "g"

    # g -> mg: values divided by 1000 (relative to g), nothing else lost
    client.patch(f"/api/recordings/{rid}/channels/AccZ", json={"unit": "mg"})
    again = client.get(f"/api/recordings/{rid}/channels/AccZ/samples", params={"max_points": 100000}).json()
    np.testing.assert_allclose(np.array(again["value"]), np.array(before["value"]) * G * 1e-3, rtol=1e-6)

    bad = client.patch(f"/api/recordings/{rid}/channels/AccZ", json={"unit": "parsec/h"})
    assert bad.status_code == 422 and "unknown unit" in bad.json()["detail"]
    missing = client.patch(f"/api/recordings/{rid}/channels/Nope", json={"unit": "g"})
    assert missing.status_code == 404


def test_rail_hits_found_by_the_histogram(client) -> None:  # type: ignore[no-untyped-def]
    content, acc = phone_csv(4000, rail_g=8.0, seed=11)
    hits_hi, hits_lo = int(np.sum(acc == 8.0)), int(np.sum(acc == -8.0))
    assert hits_hi > 10 and hits_lo > 10
    rec = upload(client, content, "phone.csv", units=json.dumps({"*": "g"})).json()
    q = next(c for c in rec["quality"]["channels"] if c["name"] == "AccZ")
    assert "clipping" in q["flags"]
    rails = {r["side"]: r for r in q["rails"]}
    assert rails["high"]["count"] == hits_hi and rails["low"]["count"] == hits_lo
    assert rails["high"]["value"] == pytest.approx(8.0 * G, rel=1e-6)
    assert q["clipped_samples"] == hits_hi + hits_lo


def test_no_rail_on_unclipped_noise_or_quantised_signal() -> None:
    # imported here, after the readers package (test_api imports it): importing
    # server.recordings.quality before server.recordings.readers is an import cycle
    from server.recordings.quality import find_rails

    rng = np.random.default_rng(0)
    assert find_rails(rng.standard_normal(10000)) == []
    # an 8-bit quantised sine has many samples per level, its extreme levels are not an excess
    x = np.round(127 * np.sin(np.linspace(0, 200 * np.pi, 20000)))
    assert find_rails(x) == []
    clipped = np.clip(x, -100, 100)  # a real rail on the same signal
    sides = {r.side for r in find_rails(clipped)}
    assert sides == {"high", "low"}
