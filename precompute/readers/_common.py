"""Helpers shared by the instrument-file readers.

Channel choice, unit conversion and the one-line errors every reader raises.
Orientation convention of every reader: the array is ``(rows, cols)`` with rows
along Y, and row 0 is the image's top line as Gwyddion displays the file (the
first line Gwyddion stores); for a format that stores the bottom line first
(NanoScope, WSxM, Igor) the reader flips it so all formats agree.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..errors import UserError
from ..limits import check_grid
from ..units import LENGTH_UNITS_M

__all__ = [
    "HEIGHT_NAMES",
    "pick_channel",
    "length_unit_m",
    "need_bytes",
    "need_grid",
    "fail",
]

#: Channel names that mean topography, most specific first (compared lower-case).
HEIGHT_NAMES: tuple[str, ...] = (
    "heightretrace",
    "height",
    "height sensor",
    "heighttrace",
    "zsensorretrace",
    "zsensor",
    "z sensor",
    "topography",
    "topo",
    "z",
)


def fail(path: Path, fmt: str, message: str) -> UserError:
    """A :class:`UserError` ``"<file>: <fmt>: <message>"``, to be raised."""
    return UserError(f"{path.name}: {fmt}: {message}")


def _norm(name: str) -> str:
    return " ".join(name.lower().replace("_", " ").split())


def pick_channel(
    path: Path,
    fmt: str,
    names: Sequence[str],
    channel: str | None,
    height_like: Sequence[bool] | None = None,
) -> int:
    """Index of the requested channel, or of the height channel by default.

    Parameters
    ----------
    names
        Channel names in file order.
    channel
        Requested name (case-insensitive); ``None`` picks the topography channel.
    height_like
        Optional per-channel flag (e.g. "its unit is a length"), used when no
        name is recognised; otherwise the first channel is taken.

    Raises
    ------
    UserError
        The file has no channel, or none of that name.
    """
    if not names:
        raise fail(path, fmt, "the file holds no image channel")
    normed = [_norm(n) for n in names]
    if channel is not None:
        want = _norm(channel)
        if want in normed:
            return normed.index(want)
        raise UserError(
            f"{path.name}: {fmt}: no channel '{channel}' "
            f"(channels: {', '.join(names)})"
        )
    for candidate in HEIGHT_NAMES:
        for i, n in enumerate(normed):
            if n == candidate:
                return i
    # "Height (nm) forward", "Topography - Forward", "Z-Axis": prefix match.
    for candidate in HEIGHT_NAMES:
        for i, n in enumerate(normed):
            if n.startswith(candidate) and (len(candidate) > 1 or not n[1:2].isalpha()):
                return i
    if height_like is not None:
        for i, flag in enumerate(height_like):
            if flag:
                return i
    return 0


def length_unit_m(unit: str | None) -> float | None:
    """Metres per unit for a length unit string (``"nm"``, ``"µm"``, ``"m"``), else None."""
    if unit is None:
        return None
    u = unit.strip().replace("\u00b5", "u").replace("\u03bc", "u").lower()
    u = {"um": "um", "micron": "um", "microns": "um", "~m": "um", "angstrom": "a"}.get(u, u)
    return LENGTH_UNITS_M.get(u)


def need_grid(path: Path, fmt: str, nx: object, ny: object) -> tuple[int, int]:
    """The header's grid ``(nx, ny)`` as ints in 1 … 6000² pixels, checked before any allocation."""
    return check_grid(f"{path.name}: {fmt}", nx, ny)


def need_bytes(path: Path, fmt: str, buf: bytes | memoryview, end: int, what: str = "data") -> None:
    """Raise the truncated-file error when ``buf`` is shorter than ``end``."""
    if end > len(buf):
        raise fail(
            path, fmt, f"file is truncated: {what} needs {end} bytes, the file has {len(buf)}"
        )
