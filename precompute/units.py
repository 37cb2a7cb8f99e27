"""Parsing of lengths and spatial frequencies given with units (``230nm``, ``0.23um``).

All lengths inside the project are metres; all frequencies cycles per metre.
"""

from __future__ import annotations

import math
import re

from .errors import UserError

__all__ = ["LENGTH_UNITS_M", "parse_length_m", "parse_frequency_per_m", "format_length", "scaled"]

#: Metres per unit, for every spelling that instrument files and users write.
LENGTH_UNITS_M: dict[str, float] = {
    "m": 1.0,
    "dm": 1e-1,
    "cm": 1e-2,
    "mm": 1e-3,
    "um": 1e-6,
    "µm": 1e-6,
    "μm": 1e-6,
    "micron": 1e-6,
    "microns": 1e-6,
    "nm": 1e-9,
    "a": 1e-10,
    "å": 1e-10,
    "angstrom": 1e-10,
    "pm": 1e-12,
}

_NUMBER_UNIT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([^\d\s]*)\s*$")


def scaled(value: str | float, factor: float, divide: bool = False) -> float:
    """``value × factor`` (``÷`` with ``divide``) rounded once, from the decimal numbers as written.

    So ``230 nm`` is the float ``230e-9``: binary arithmetic rounds twice
    (``230 * 1e-9`` is ``2.3000000000000002e-07``), and the same length typed on
    the command line, set in the panel or written as a constant would give
    different cache keys.

    >>> scaled("230", 1e-9), scaled(0.23, 1e-6), scaled(2.3e-07, 1e-9, divide=True)
    (2.3e-07, 2.3e-07, 230.0)
    """
    from decimal import Decimal, InvalidOperation

    try:
        v, f = Decimal(str(value).strip()), Decimal(repr(float(factor)))
        return float(v / f if divide else v * f)
    except InvalidOperation:
        return float(value) / factor if divide else float(value) * factor  # inf, nan: the callers' checks name them


def parse_length_m(text: str | float, name: str = "length", positive: bool = True) -> float:
    """Parse a length such as ``"230nm"``, ``"0.23um"`` or ``"2.3e-7"`` (metres).

    Parameters
    ----------
    text
        The value; a bare number is metres.
    name
        Option or parameter name used in the error message.
    positive
        Require a finite value > 0.

    Returns
    -------
    float
        The length in metres.

    Raises
    ------
    UserError
        When the text is not a number with a known length unit.

    Examples
    --------
    >>> parse_length_m("230nm")
    2.3e-07
    >>> parse_length_m("0.23um")
    2.3e-07
    """
    if isinstance(text, (int, float)):
        value = float(text)
    else:
        match = _NUMBER_UNIT.match(str(text))
        if not match:
            raise UserError(f"{name}: '{text}' is not a length (write e.g. 230nm, 0.23um or 2.3e-7)")
        unit = match.group(2).lower()
        if unit not in LENGTH_UNITS_M and unit != "":
            raise UserError(
                f"{name}: unknown unit '{match.group(2)}' in '{text}' (use m, mm, um, nm or pm)"
            )
        value = scaled(match.group(1), LENGTH_UNITS_M.get(unit, 1.0))
    if not math.isfinite(value) or (positive and value <= 0):
        raise UserError(f"{name}: '{text}' must be a finite length greater than zero")
    return value


def parse_frequency_per_m(text: str | float, name: str = "frequency") -> float:
    """Parse a spatial frequency in cycles per µm (bare number) or ``"0.41/um"``.

    Returns cycles per metre.
    """
    if isinstance(text, (int, float)):
        value = float(text) * 1e6
    else:
        s = str(text).strip().lower().replace("cycles", "").replace(" ", "")
        unit = 1e6
        for suffix, per_m in (("/um", 1e6), ("/µm", 1e6), ("/nm", 1e9), ("/mm", 1e3), ("/m", 1.0)):
            if s.endswith(suffix):
                s, unit = s[: -len(suffix)], per_m
                break
        try:
            value = float(s) * unit
        except ValueError:
            raise UserError(f"{name}: '{text}' is not a frequency (cycles/µm, e.g. 0.41)") from None
    if not math.isfinite(value) or value < 0:
        raise UserError(f"{name}: '{text}' must be a finite frequency >= 0")
    return value


def format_length(value_m: float) -> str:
    """Human-readable length (``230 nm``, ``72 µm``)."""
    a = abs(value_m)
    for unit, scale in (("m", 1.0), ("mm", 1e-3), ("µm", 1e-6), ("nm", 1e-9), ("pm", 1e-12)):
        if a >= scale or unit == "pm":
            return f"{value_m / scale:.4g} {unit}"
    return f"{value_m:g} m"
