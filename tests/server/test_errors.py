"""Validation errors name the bad input briefly: a huge payload is not echoed back in the 422."""

import json

import pytest

from server.errors import MAX_ECHOED_INPUT_CHARS


def test_huge_invalid_input_is_not_echoed(client) -> None:
    r = client.post("/api/rigs", json={"name": "x" * 1_000_000})
    assert r.status_code == 422
    assert len(r.content) < 2 * MAX_ECHOED_INPUT_CHARS + 500
    (error,) = r.json()["detail"]
    assert error["loc"] == ["body", "name"] and "1000002 characters" in error["input"]


def test_short_invalid_input_is_echoed_verbatim(client) -> None:
    r = client.post("/api/rigs", json={"name": "ok", "geometry": {"stroke_m": "abc"}})
    assert r.status_code == 422
    assert r.json()["detail"][0]["input"] == "abc"


def test_non_finite_input_is_echoed_as_null_in_strict_json(client) -> None:
    text = '{"name": "ok", "limits": {"max_velocity_m_s": Infinity}}'  # a sloppy client's JSON
    r = client.post("/api/rigs", content=text, headers={"content-type": "application/json"})
    assert r.status_code == 422
    detail = json.loads(r.text, parse_constant=lambda c: pytest.fail(f"non-JSON token {c}"))["detail"]
    assert detail and all(e["loc"][-1] == "max_velocity_m_s" for e in detail)
    assert all(e.get("input") is None for e in detail)
