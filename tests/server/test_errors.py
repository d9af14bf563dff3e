"""Validation errors name the bad input briefly: a huge payload is not echoed back in the 422."""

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
