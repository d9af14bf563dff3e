"""Unit conversion to SI and header splitting."""

import pytest

from server.recordings.units import STANDARD_GRAVITY_M_S2, conversion_for, split_header


@pytest.mark.parametrize(
    ("text", "si", "factor"),
    [
        ("g", "m/s^2", 9.80665),
        ("G", "m/s^2", 9.80665),
        ("mg", "m/s^2", 9.80665e-3),
        ("m/s^2", "m/s^2", 1.0),
        ("m/s²", "m/s^2", 1.0),
        ("m/s2", "m/s^2", 1.0),
        ("mm/s^2", "m/s^2", 1e-3),
        ("mm", "m", 1e-3),
        ("µm", "m", 1e-6),
        ("kN", "N", 1e3),
        ("N", "N", 1.0),
        ("bar", "Pa", 1e5),
        ("km/h", "m/s", 1 / 3.6),
        ("ms", "s", 1e-3),
        ("deg", "rad", 0.017453292519943295),
    ],
)
def test_known_units_convert_to_si(text: str, si: str, factor: float) -> None:
    conv = conversion_for(text)
    assert conv.known
    assert conv.si_unit == si
    assert conv.factor == pytest.approx(factor, rel=1e-15)
    assert conv.original_unit == text


def test_g_is_exactly_standard_gravity() -> None:
    assert STANDARD_GRAVITY_M_S2 == 9.80665
    assert conversion_for("g").factor * 2.0 == 19.6133


def test_unknown_unit_is_kept_and_reported() -> None:
    conv = conversion_for("furlong/fortnight")
    assert not conv.known and conv.si_unit == "furlong/fortnight" and conv.factor == 1.0
    empty = conversion_for("")
    assert not empty.known and empty.si_unit == ""


@pytest.mark.parametrize(
    ("header", "name", "unit"),
    [
        ("az [m/s^2]", "az", "m/s^2"),
        ("az (g)", "az", "g"),
        ("az {g}", "az", "g"),
        ("az_g", "az_g", "g"),
        ("front accel [g]", "front accel", "g"),
        ("az", "az", None),
        ("disp_mm", "disp_mm", "mm"),
    ],
)
def test_split_header(header: str, name: str, unit: str | None) -> None:
    got = split_header(header)
    assert (got.name, got.unit) == (name, unit)


def test_time_suffixes_only_for_time_columns() -> None:
    assert split_header("time_ms", time_column=True).unit == "ms"
    assert split_header("speed_ms").unit is None  # could be m/s or ms: not guessed
