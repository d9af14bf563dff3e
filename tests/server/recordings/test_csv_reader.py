"""CSV/TSV reader: delimiters, units, time columns, chunked parsing, and specific errors for bad input."""

from __future__ import annotations

import io

import numpy as np
import pytest

from server.errors import BadInput, UnsupportedMedia
from server.recordings.readers import csv_reader, read_recording

G = 9.80665


def read(text: str | bytes, name: str = "r.csv", **kw):  # type: ignore[no-untyped-def]
    data = text.encode() if isinstance(text, str) else text
    return read_recording(io.BytesIO(data), name, **kw)


@pytest.mark.parametrize("delim", [",", ";", "\t", "|"])
def test_delimiters_and_units(delim: str) -> None:
    rows = ["t [s]", "az [g]", "ax (m/s^2)", "disp_mm"]
    lines = [delim.join(rows)] + [
        delim.join(f"{v:.4f}" for v in (i / 100, i * 0.5, -i, 2 * i)) for i in range(50)
    ]
    rec = read("\n".join(lines) + "\n")
    assert [c.name for c in rec.channels] == ["az", "ax", "disp_mm"]
    az, ax, disp = rec.channels
    assert (az.unit, az.original_unit) == ("m/s^2", "g")
    np.testing.assert_allclose(az.samples, np.arange(50) * 0.5 * G, rtol=1e-15)
    np.testing.assert_allclose(ax.samples, -np.arange(50.0))
    assert disp.unit == "m"
    np.testing.assert_allclose(disp.samples, 2e-3 * np.arange(50))
    assert az.sample_rate_hz == pytest.approx(100.0) and az.time_s is None
    assert rec.metadata["delimiter"] == delim


def test_bom_quotes_crlf_comments_and_decimal_comma() -> None:
    text = '\ufeff# exported by logger\r\n"time [ms]";"az [g]"\r\n0;"0,5"\r\n10;1,5\r\n20;-2,25\r\n'
    rec = read(text.encode("utf-8"))
    (az,) = rec.channels
    np.testing.assert_allclose(az.samples, np.array([0.5, 1.5, -2.25]) * G)
    assert az.sample_rate_hz == pytest.approx(100.0)
    assert rec.metadata["decimal_comma"] is True


def test_sample_rate_when_no_time_column() -> None:
    rec = read("az,ay\n1,2\n3,4\n5,6\n", sample_rate_hz=256.0)
    assert all(c.sample_rate_hz == 256.0 and c.time_s is None for c in rec.channels)
    with pytest.raises(BadInput, match="no time column"):
        read("az,ay\n1,2\n3,4\n")


def test_given_rate_must_agree_with_time_column() -> None:
    with pytest.raises(BadInput, match="says 100 Hz"):
        read("t,az\n0,1\n0.01,2\n0.02,3\n", sample_rate_hz=256.0)


def test_unix_ms_time_column_and_irregular_phone_timestamps() -> None:
    rng = np.random.default_rng(3)
    t_ms = 1_700_000_000_000 + np.cumsum(rng.uniform(8, 12, size=500)).round()
    lines = ["timestamp_ms,az_g"] + [f"{int(t)},{np.sin(i / 10):.6f}" for i, t in enumerate(t_ms)]
    rec = read("\n".join(lines))
    (az,) = rec.channels
    assert az.time_s is not None, "irregular timestamps must be kept"
    np.testing.assert_allclose(az.time_s, (t_ms - t_ms[0]) / 1000, atol=1e-9)
    assert rec.metadata["start_unix_s"] == pytest.approx(
        1_700_000_000.0 + (t_ms[0] - 1_700_000_000_000) / 1000
    )
    assert "irregular_time" in rec.quality.flags
    assert az.sample_rate_hz == pytest.approx(100.0, rel=0.05)


def test_rounded_uniform_timestamps_count_as_uniform() -> None:
    # 256 Hz printed with 3 decimals: up to 0.5 ms rounding, still a uniform grid
    lines = ["time,az"] + [f"{i / 256:.3f},{i}" for i in range(1000)]
    (az,) = read("\n".join(lines)).channels
    assert az.time_s is None
    assert az.sample_rate_hz == pytest.approx(256.0, rel=1e-4)


def test_time_column_by_name() -> None:
    rec = read("when,az\n0,1\n1,2\n2,3\n", time_column="when")
    assert rec.channels[0].sample_rate_hz == 1.0
    with pytest.raises(BadInput, match="not found"):
        read("when,az\n0,1\n1,2\n", time_column="t")


def test_headerless_file_gets_column_names() -> None:
    rec = read("1,2\n3,4\n5,6\n", sample_rate_hz=10.0)
    assert [c.name for c in rec.channels] == ["column_1", "column_2"]


def test_trailing_delimiter_is_ignored() -> None:
    rec = read("t,az,\n0,1,\n1,2,\n2,3,\n")
    assert [c.name for c in rec.channels] == ["az"]


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("", "empty file"),
        ("\n\n   \n", "empty file"),
        ("t,az\n", "0 data row"),
        ("t,az\n0,1\n", "1 data row"),
        ("t,az\n0,1\n1,x\n2,3\n", "unparseable number 'x' at line 3, column 2 \\('az'\\)"),
        ("t,az\n0,1\n1,\n2,3\n", "empty value at line 3, column 2"),
        ("t,az\n0,1\n1,nan\n2,3\n", "NaN at line 3, column 2 \\('az'\\)"),
        ("t,az\n0,1\n1,inf\n2,3\n", "infinite value at line 3, column 2"),
        ("t,az\n0,1\n2,2\n1,3\n", "non-monotonic time at data row 3"),
        ("t,az\n0,1\n1,2,3\n2,3\n", "line 3 has 3 fields, expected 2"),
        ("t,az\n0,1\n1\n2,3\n", "line 3 has 1 fields, expected 2"),
        ('t,az\n0,1\n1,"2\n2,3\n', "unterminated quote"),
        ("t,az\n0,1\n1,1\n", None),  # valid control
    ],
)
def test_bad_csv_gives_specific_reason(text: str, reason: str | None) -> None:
    if reason is None:
        read(text)
        return
    with pytest.raises(BadInput, match=reason):
        read(text)


def test_binary_and_utf16_are_refused() -> None:
    with pytest.raises(BadInput, match="NUL"):
        read(b"t,az\n0,\x001\n")
    with pytest.raises(BadInput, match="UTF-16"):
        read("t,az\n0,1\n1,2\n".encode("utf-16"))


def test_huge_line_is_refused_without_reading_it_whole() -> None:
    with pytest.raises(BadInput, match="longer than"):
        read("t,az\n0,1\n1," + "9" * (csv_reader.MAX_LINE_CHARS + 10) + "\n")


def test_unknown_extension_is_415() -> None:
    with pytest.raises(UnsupportedMedia):
        read("t,az\n0,1\n", name="r.xlsx")


def test_chunked_parse_equals_whole_file_parse(monkeypatch: pytest.MonkeyPatch) -> None:
    """Force many small chunks; the result must equal numpy.loadtxt on the whole text (oracle),
    and an error deep in the file must still name its exact line."""
    monkeypatch.setattr(csv_reader, "CHUNK_CHARS", 257)
    rng = np.random.default_rng(7)
    data = np.column_stack([np.arange(3000) / 500.0, rng.normal(size=(3000, 3))])
    buf = io.StringIO()
    buf.write("t [s],a [g],b [mm],c\n")
    np.savetxt(buf, data, delimiter=",", fmt="%.9g")
    text = buf.getvalue()
    oracle = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1)
    rec = read(text)
    a, b, c = rec.channels
    np.testing.assert_array_equal(a.samples, oracle[:, 1] * G)
    np.testing.assert_array_equal(b.samples, oracle[:, 2] * 1e-3)
    np.testing.assert_array_equal(c.samples, oracle[:, 3])
    assert c.unit_known is False and "unknown_unit" in rec.quality.flags
    lines = text.splitlines()
    lines[2345] = lines[2345].replace(",", ",oops", 1)
    with pytest.raises(BadInput, match="line 2346, column 2"):
        read("\n".join(lines))


def test_comment_only_stretches_between_data(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(csv_reader, "CHUNK_CHARS", 64)
    text = (
        "t,az,ay\n0,1,2\n"
        + "# a long comment line that fills a whole chunk on its own......\n" * 5
        + "1,3,4\n2,5,6\n"
    )
    rec = read(text)
    np.testing.assert_array_equal(rec.channel("ay").samples, [2.0, 4.0, 6.0])


def test_excel_sep_line_and_whitespace_columns() -> None:
    rec = read("sep=;\r\nt;az [g]\r\n0;1,5\r\n1;2\r\n")
    assert rec.metadata["delimiter"] == ";"
    np.testing.assert_allclose(rec.channel("az").samples, np.array([1.5, 2.0]) * G)
    ws = read("t   az  ay\n0   1   2\n0.5 3   4\n")
    assert ws.metadata["delimiter"] == "whitespace" and ws.channel("ay").sample_rate_hz == 2.0
    with pytest.raises(BadInput, match="line 4 has 1 fields"):
        read("sep=;\nt;az\n0;1\n1\n2;3\n")
