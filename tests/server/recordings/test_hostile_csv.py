"""Hostile CSV uploads through the API: whatever the bytes, the answer is 201/409 or a 4xx, never a 5xx."""

from __future__ import annotations

import codecs

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

VALID = b"time [s],az [g],ay\n0,0.1,1\n0.01,0.2,2\n0.02,0.3,3\n0.03,0.4,4\n"
ALPHABET = st.sampled_from(
    list(',;\t|"\n\r #.-+eE0123456789')
    + ["nan", "inf", "1e999", "9e307", "-3.5e38", "\ufeff", "\x00", "\u00e9", "t", "[g]"]
)
SETTINGS = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@st.composite
def mutated_csv(draw: st.DrawFn) -> bytes:
    data = bytearray(VALID)
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["insert", "delete", "replace", "truncate", "duplicate", "bom", "quote"]))
        pos = draw(st.integers(0, len(data)))
        if op == "insert":
            data[pos:pos] = draw(ALPHABET).encode()
        elif op == "delete" and data:
            del data[pos : pos + draw(st.integers(1, 8))]
        elif op == "replace" and pos < len(data):
            data[pos : pos + 1] = draw(ALPHABET).encode()
        elif op == "truncate":
            del data[pos:]
        elif op == "duplicate":
            data += data[pos:]
        elif op == "bom":
            data[0:0] = codecs.BOM_UTF8
        elif op == "quote":
            data[pos:pos] = b'"'
    return bytes(data)


def _post(client, content: bytes, filename: str = "hostile.csv"):  # type: ignore[no-untyped-def]
    return client.post("/api/recordings", files={"file": (filename, content)})


def _assert_clean(r) -> None:  # type: ignore[no-untyped-def]
    assert r.status_code < 500, r.text
    assert r.status_code in (201, 409) or 400 <= r.status_code < 500
    if r.status_code >= 400:
        detail = r.json()["detail"]
        assert detail and (isinstance(detail, str) or "message" in detail)


@SETTINGS
@given(content=mutated_csv())
def test_mutated_csv_never_5xx(client, content: bytes) -> None:  # type: ignore[no-untyped-def]
    _assert_clean(_post(client, content))


@SETTINGS
@given(text=st.lists(ALPHABET, min_size=0, max_size=200).map("".join))
def test_random_text_never_5xx(client, text: str) -> None:  # type: ignore[no-untyped-def]
    _assert_clean(_post(client, text.encode("utf-8", "surrogatepass")))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    blob=st.binary(min_size=0, max_size=2000),
    name=st.sampled_from(["x.csv", "x.rsp", "x.mf4", "x.mat", "x.tsv"]),
)
def test_random_bytes_in_any_format_never_5xx(client, blob: bytes, name: str) -> None:  # type: ignore[no-untyped-def]
    _assert_clean(_post(client, blob, name))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    kind=st.sampled_from(["unterminated", "nul", "huge_field", "utf16", "only_header", "ragged"]),
    pos=st.integers(0, 3),
)
def test_known_hostile_shapes_are_4xx(client, kind: str, pos: int) -> None:  # type: ignore[no-untyped-def]
    lines = VALID.decode().splitlines()
    row = 1 + pos
    if kind == "unterminated":
        lines[row] = lines[row].replace(",", ',"', 1)
    elif kind == "nul":
        lines[row] = lines[row] + "\x00"
    elif kind == "huge_field":
        lines[row] = lines[row] + "9" * (1024 * 1024 + 5)
    elif kind == "only_header":
        lines = lines[:1]
    elif kind == "ragged":
        lines[row] = lines[row] + ",5"
    content = ("\n".join(lines) + "\n").encode("utf-16" if kind == "utf16" else "utf-8")
    r = _post(client, content)
    assert 400 <= r.status_code < 500, (kind, r.status_code, r.text[:200])
