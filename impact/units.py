"""Units: case values with units (strings) to the internal cm-g-µs system (design §1).

Internal units: length cm, mass g, time µs. Derived: velocity cm/µs (100 m/s = 0.01),
pressure Mbar (= 1e12 dyn/cm² = 100 GPa), energy 1e5 J, viscosity g/(cm·µs)
(1.18 mPa·s = 1.18e-8). A bare number is already in internal units.
"""
from __future__ import annotations

import functools
import re

import pint

# The internal unit of each physical kind a case value can have.
INTERNAL_UNITS = {
    "length": "cm",
    "time": "us",
    "velocity": "cm/us",
    "density": "g/cm^3",
    "pressure": "Mbar",
    "viscosity": "g/(cm*us)",
    "energy": "g*cm^2/us^2",
    "dimensionless": "",
}

# Recorded in every run record so a reader never has to guess.
RECORD_UNITS = {
    "length": "cm",
    "time": "us",
    "velocity": "cm/us",
    "density": "g/cm^3",
    "pressure": "Mbar",
    "energy": "1e5 J (g*cm^2/us^2)",
    "force": "Mbar*cm^2 (1e7 N)",
    "mass": "g",
}


@functools.lru_cache(maxsize=1)
def registry() -> pint.UnitRegistry:
    """pint's registry, its parsed definitions cached on disk (pint's folder in the user's cache directory):
    building it from the text costs about 0.5 s in every process, the cached copy 0.07 s.
    The cache is keyed by the definitions' content; where it cannot be written, none is kept."""
    try:
        ureg = pint.UnitRegistry(cache_folder=":auto:")   # pint's own folder in the user's cache
    except OSError:
        ureg = pint.UnitRegistry()
    ureg.define("Mbar = 1e11 * Pa")
    return ureg


class UnitError(ValueError):
    """A value whose unit is missing, unparseable or of the wrong kind."""


# Bounds on the text pint evaluates: its powers are exact (integer) arithmetic, so a chain
# such as "10**10**10 cm" would run until memory is gone. No physical value needs more.
MAX_QUANTITY_CHARS = 200
MAX_EXPONENT = 100
MAX_POWERS = 2
_POWER = re.compile(r"\*\*|\^")
_LITERAL = re.compile(r"[+-]?\s*(\d+(\.\d*)?|\.\d+)")


def _check_bounded(text: str):
    """UnitError unless every power in `text` is a plain number of at most MAX_EXPONENT, not
    itself raised to a power, with at most MAX_POWERS of them, in at most MAX_QUANTITY_CHARS."""
    if len(text) > MAX_QUANTITY_CHARS:
        raise UnitError(f"a quantity of {len(text)} characters; at most {MAX_QUANTITY_CHARS} are read")
    powers = list(_POWER.finditer(text))
    if len(powers) > MAX_POWERS:
        raise UnitError(f"{text!r} has {len(powers)} powers; at most {MAX_POWERS} are read")
    for m in powers:
        rest = text[m.end():].lstrip()
        lit = _LITERAL.match(rest)
        if lit is None:
            raise UnitError(f"{text!r}: the exponent after {m.group()!r} must be a plain number")
        if abs(float(lit.group().replace(" ", ""))) > MAX_EXPONENT:
            raise UnitError(f"{text!r}: exponent {lit.group()} is beyond {MAX_EXPONENT}")
        if _POWER.match(rest[lit.end():].lstrip()):
            raise UnitError(f"{text!r}: a power of a power ({m.group()} {lit.group()} {m.group()} ...) is not read")


def to_internal(value, kind: str) -> float:
    """Convert a case value to internal units.

    `value` is a number (already internal) or a string such as "100 m/s";
    `kind` is a key of INTERNAL_UNITS. Raises UnitError naming what is allowed.
    """
    if kind not in INTERNAL_UNITS:
        raise KeyError(f"unknown physical kind {kind!r}")
    if isinstance(value, bool):
        raise UnitError(f"expected a number or a string with units of {kind}, got a boolean")
    if isinstance(value, (int, float)):
        return float(value)
    if not isinstance(value, str):
        raise UnitError(f"expected a number or a string with units of {kind}, got {type(value).__name__}")
    _check_bounded(value)
    ureg = registry()
    try:
        q = ureg.Quantity(value.strip())
    except Exception as exc:  # pint raises several types for bad text
        raise UnitError(f"cannot parse {value!r} as a quantity ({exc.__class__.__name__})") from None
    target = INTERNAL_UNITS[kind]
    if kind == "dimensionless":
        if not q.dimensionless:
            raise UnitError(f"{value!r} has units {q.units:~}, expected a pure number")
        return float(q.to("").magnitude)
    if q.dimensionless and not q.unitless:
        raise UnitError(f"{value!r} has no units of {kind} (e.g. {target})")
    try:
        return float(q.to(target).magnitude)
    except pint.DimensionalityError:
        raise UnitError(f"{value!r} is not a {kind} (convertible to {target})") from None
