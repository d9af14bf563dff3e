"""Unit parsing and conversion to SI for recording channels (g -> m/s^2 exactly, mm -> m, ...)."""

from __future__ import annotations

import re
from dataclasses import dataclass

STANDARD_GRAVITY_M_S2 = 9.80665  # exact by definition (CGPM 1901)


@dataclass(frozen=True)
class UnitConversion:
    """How one channel's values become SI: ``si_value = factor * original_value``.

    ``known`` is False for a unit we do not recognise; then ``si_unit`` is the original
    text unchanged and ``factor`` is 1 (the values are kept as they are and the unit is
    reported as unknown in the quality summary).
    """

    original_unit: str
    si_unit: str
    factor: float
    known: bool


# canonical spelling -> (SI unit, factor). Keys are matched after _canonical().
_UNITS: dict[str, tuple[str, float]] = {
    # acceleration
    "m/s^2": ("m/s^2", 1.0),
    "mm/s^2": ("m/s^2", 1e-3),
    "cm/s^2": ("m/s^2", 1e-2),
    "g": ("m/s^2", STANDARD_GRAVITY_M_S2),
    "mg": ("m/s^2", STANDARD_GRAVITY_M_S2 * 1e-3),  # milli-g (acceleration context), not milligram
    # velocity
    "m/s": ("m/s", 1.0),
    "mm/s": ("m/s", 1e-3),
    "cm/s": ("m/s", 1e-2),
    "km/h": ("m/s", 1.0 / 3.6),
    # length / displacement
    "m": ("m", 1.0),
    "cm": ("m", 1e-2),
    "mm": ("m", 1e-3),
    "um": ("m", 1e-6),
    "km": ("m", 1e3),
    # force, moment
    "n": ("N", 1.0),
    "kn": ("N", 1e3),
    "nm": ("N*m", 1.0),
    "n*m": ("N*m", 1.0),
    "knm": ("N*m", 1e3),
    # pressure
    "pa": ("Pa", 1.0),
    "kpa": ("Pa", 1e3),
    "mpa": ("Pa", 1e6),
    "bar": ("Pa", 1e5),
    "mbar": ("Pa", 1e2),
    "psi": ("Pa", 6894.757293168361),
    # angle, angular rate
    "rad": ("rad", 1.0),
    "deg": ("rad", 0.017453292519943295),
    "rad/s": ("rad/s", 1.0),
    "deg/s": ("rad/s", 0.017453292519943295),
    # time
    "s": ("s", 1.0),
    "ms": ("s", 1e-3),
    "us": ("s", 1e-6),
    "ns": ("s", 1e-9),
    # electrical, strain
    "v": ("V", 1.0),
    "mv": ("V", 1e-3),
    "a": ("A", 1.0),
    "ma": ("A", 1e-3),
    "hz": ("Hz", 1.0),
    "strain": ("1", 1.0),
    "ustrain": ("1", 1e-6),
    "1": ("1", 1.0),
    "-": ("1", 1.0),
    "%": ("1", 1e-2),
}

_ALIASES = {
    "m/s/s": "m/s^2",
    "m/s2": "m/s^2",
    "ms^-2": "m/s^2",
    "m*s^-2": "m/s^2",
    "ms-2": "m/s^2",
    "mps2": "m/s^2",
    "ms2": "m/s^2",
    "mm/s2": "mm/s^2",
    "gn": "g",
    "g0": "g",
    "g's": "g",
    "gs": "g",
    "milli-g": "mg",
    "kph": "km/h",
    "kmh": "km/h",
    "km/hr": "km/h",
    "mps": "m/s",
    "meter": "m",
    "metre": "m",
    "micron": "um",
    "newton": "n",
    "degree": "deg",
    "degrees": "deg",
    "sec": "s",
    "msec": "ms",
    "usec": "us",
    "microstrain": "ustrain",
    "ue": "ustrain",
    "n.m": "n*m",
    "n-m": "n*m",
}


def _canonical(unit: str) -> str:
    u = unit.strip().lower()
    u = u.replace("²", "^2").replace("µ", "u").replace("μ", "u").replace("·", "*").replace(" ", "")
    u = u.replace("**", "^")
    return _ALIASES.get(u, u)


def conversion_for(unit: str | None) -> UnitConversion:
    """Map a unit string as found in a file to its SI unit and factor.

    An empty or missing unit is treated as unknown (``known=False``, ``si_unit=""``):
    the values are kept and the quality summary says the unit is missing.
    """
    original = (unit or "").strip()
    if not original:
        return UnitConversion(original_unit="", si_unit="", factor=1.0, known=False)
    hit = _UNITS.get(_canonical(original))
    if hit is None:
        return UnitConversion(original_unit=original, si_unit=original, factor=1.0, known=False)
    return UnitConversion(original_unit=original, si_unit=hit[0], factor=hit[1], known=True)


_BRACKET = re.compile(r"^(?P<name>.*?)\s*(?:\[(?P<b>[^\[\]]*)\]|\((?P<p>[^()]*)\)|\{(?P<c>[^{}]*)\})\s*$")
# Name suffixes that unambiguously give a unit: az_g, az_ms2, pos_mm.
_SUFFIX = re.compile(r"^(?P<name>.+?)_(?P<unit>g|mg|ms2|mps2|m_s2|mm|m|n|kn)$", re.IGNORECASE)
_SUFFIX_TIME = re.compile(r"^(?P<name>.+?)_(?P<unit>s|ms|us|ns)$", re.IGNORECASE)


@dataclass(frozen=True)
class NameUnit:
    """A column header split into channel name and unit text (``unit`` is None if none found)."""

    name: str
    unit: str | None


def split_header(header: str, *, time_column: bool = False) -> NameUnit:
    """Split ``"az [m/s^2]"``, ``"az (g)"``, ``"az {g}"`` into name and unit.

    A name suffix such as ``az_g`` or ``disp_mm`` also gives the unit, but the suffix stays
    part of the channel name (it is what users will type to select the column). For time
    columns ``_s``/``_ms``/``_us`` suffixes are recognised too (``time_ms``).
    """
    text = header.strip()
    m = _BRACKET.match(text)
    if m and m.group("name"):
        unit = (
            m.group("b")
            if m.group("b") is not None
            else m.group("p")
            if m.group("p") is not None
            else m.group("c")
        )
        return NameUnit(name=m.group("name").strip(), unit=(unit or "").strip() or None)
    m = (_SUFFIX_TIME if time_column else _SUFFIX).match(text)
    if m:
        return NameUnit(name=text, unit=m.group("unit").replace("m_s2", "m/s^2"))
    return NameUnit(name=text, unit=None)


def known_units() -> list[str]:
    """The unit spellings we convert (canonical keys), for error messages."""
    return sorted(_UNITS)


def given_conversion(unit: str, what: str) -> UnitConversion:
    """The conversion of a unit a user gave (upload form, PATCH); ValueError for an unknown one.

    A unit given by hand must be one we can convert to SI: an unknown spelling there is a
    typo, not something to keep silently as it was."""
    conv = conversion_for(unit)
    if not conv.known:
        raise ValueError(
            f"{what}: unknown unit {unit.strip()!r}; known: {', '.join(sorted({k for k in _UNITS}))}"
        )
    return conv


def reinterpret_factor(current_original_unit: str, new: UnitConversion) -> float:
    """Factor turning values stored for ``current_original_unit`` into SI values for ``new``.

    Stored values are ``factor(original) * raw``; the new SI values are ``factor(new) * raw``."""
    old = conversion_for(current_original_unit)
    return new.factor / old.factor
