"""Nanonis ``.sxm`` scan files (SPECS Nanonis controllers).

Reference: the Nanonis "SXM file format" description and Gwyddion
``modules/file/nanonis.c``.  A text header of ``:KEY:`` lines, each followed
by its value lines, up to ``:SCANIT_END:``; then the bytes ``\\x1a\\x04`` and
the data: for each channel of ``:DATA_INFO:`` (a tab table ``Channel Name
Unit Direction Calibration Offset``), its forward image and, when its
Direction is ``both``, its backward image, each ``SCAN_PIXELS`` (x y)
big-endian float32 values (``:SCANIT_TYPE: FLOAT MSBFIRST``; ``LSBFIRST``
is little-endian), lines along X.  ``:SCAN_RANGE:`` is the size in metres
(x y); values are in the channel's unit (``m`` for Z).

Orientation: with ``:SCAN_DIR: up`` the first line stored is the bottom one,
so the array is flipped (row 0 = image top, as Gwyddion shows it); backward
images are stored as scanned (right to left) and are mirrored.  NaN marks
lines not scanned (an aborted scan).  Channels are named
``"<Name> (forward)"`` / ``"<Name> (backward)"``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..heightfield import HeightField, make_heightfield
from . import Reader, register
from ._common import fail, length_unit_m, pick_channel

__all__ = ["read_sxm", "sxm_channels"]

FMT = "sxm"
END = b":SCANIT_END:"


def _header(path: Path, buf: bytes) -> tuple[dict[str, str], int]:
    end = buf.find(END)
    if end < 0:
        raise fail(path, FMT, "file is truncated: no ':SCANIT_END:' ends the header")
    text = buf[:end].decode("latin-1")
    head: dict[str, str] = {}
    key = None
    for line in text.replace("\r\n", "\n").split("\n"):
        if line.startswith(":") and line.endswith(":") and len(line) > 2:
            key = line[1:-1].strip()
            head[key] = ""
        elif key is not None:
            head[key] = (head[key] + "\n" + line) if head[key] else line
    start = buf.find(b"\x1a\x04", end)
    if start < 0:
        raise fail(path, FMT, "no data marker (1a 04) after the header")
    return head, start + 2


def _channels(path: Path, head: dict[str, str]) -> list[tuple[str, str, bool]]:
    """(name, unit, backward) per stored image, in file order."""
    rows = [r.split("\t") for r in head.get("DATA_INFO", "").strip().split("\n")]
    rows = [[c.strip() for c in r if c.strip()] for r in rows]
    if not rows or not rows[0] or rows[0][0].lower() != "channel":
        raise fail(path, FMT, "header has no ':DATA_INFO:' channel table")
    cols = [c.lower() for c in rows[0]]
    try:
        i_name, i_unit, i_dir = cols.index("name"), cols.index("unit"), cols.index("direction")
    except ValueError:
        raise fail(path, FMT, "':DATA_INFO:' lacks a Name, Unit or Direction column") from None
    out = []
    for r in rows[1:]:
        if len(r) <= max(i_name, i_unit, i_dir):
            continue
        name, unit, direction = r[i_name].replace("_", " "), r[i_unit], r[i_dir].lower()
        out.append((f"{name} (forward)", unit, False))
        if direction == "both":
            out.append((f"{name} (backward)", unit, True))
    return out


def _pair(path: Path, head: dict[str, str], key: str) -> tuple[float, float]:
    try:
        a, b = head[key].split()[:2]
        return float(a), float(b)
    except (KeyError, ValueError):
        raise fail(path, FMT, f"header lacks two numbers for ':{key}:'") from None


def _metres(unit: str) -> float | None:
    """Metres per unit; Nanonis writes SI symbols, so "A" is ampere, not ångström."""
    return None if unit.strip() == "A" else length_unit_m(unit)


def sxm_channels(path: Path) -> list[str]:
    """Image names in file order."""
    buf = path.read_bytes()
    return [c[0] for c in _channels(path, _header(path, buf)[0])]


def read_sxm(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read one image of a Nanonis ``.sxm`` file (Z forward by default)."""
    buf = path.read_bytes()
    head, start = _header(path, buf)
    chans = _channels(path, head)
    nx, ny = (int(v) for v in _pair(path, head, "SCAN_PIXELS"))
    xr, yr = _pair(path, head, "SCAN_RANGE")
    if nx < 1 or ny < 1 or not (xr > 0 and yr > 0):
        raise fail(path, FMT, f"bad grid {nx}x{ny} or scan range {xr} x {yr} m")
    i = pick_channel(path, FMT, [c[0] for c in chans], channel, [_metres(c[1]) is not None for c in chans])
    name, unit, backward = chans[i]
    order = head.get("SCANIT_TYPE", "FLOAT MSBFIRST").upper()
    dtype = np.dtype("<f4" if "LSBFIRST" in order else ">f4")
    size = nx * ny * dtype.itemsize
    need = start + size * len(chans)
    if len(buf) < need:
        raise fail(path, FMT, f"file is truncated: {len(chans)} images of {nx}x{ny} need {need} bytes, "
                   f"the file has {len(buf)}")
    z = np.frombuffer(buf, dtype=dtype, count=nx * ny, offset=start + i * size).astype(np.float64).reshape(ny, nx)
    if backward:
        z = z[:, ::-1]
    if head.get("SCAN_DIR", "").strip().lower() == "up":
        z = z[::-1]
    k = _metres(unit)
    meta = {"z_unit": unit, "scan_dir": head.get("SCAN_DIR", "").strip()}
    if k is None:
        k = 1.0
        meta["note"] = f"channel unit is '{unit}', not a length"
    return make_heightfield(z, (yr / ny, xr / nx), format=FMT, channel=name, source=str(path),
                            metadata=meta, height_scale_m=k)


register(
    Reader(
        name=FMT,
        suffixes=(".sxm",),
        read=read_sxm,
        sniff=lambda head: head.lstrip().startswith(b":NANONIS_VERSION:"),
        channels=sxm_channels,
        description="Nanonis scan (.sxm)",
    )
)
