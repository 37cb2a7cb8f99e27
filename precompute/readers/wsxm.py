"""WSxM image files ``.stp`` / ``.top`` (Nanotec Electronica / UAM).

Reference: WSxM file-format notes (http://www.wsxm.eu) and Gwyddion
``modules/file/wsxmfile.c``.  A text header (``WSxM file copyright`` ...,
``Image header size: N``, ``[Section]`` blocks of ``Key: value`` lines, ending
at ``[Header end]``) is followed, at byte N, by ``Number of rows`` lines of
``Number of columns`` little-endian values of ``Image Data Type`` (``short``
when absent, ``integer``, ``float``, ``double``).

Lateral size: ``X Amplitude`` / ``Y Amplitude`` with unit.  Z: floating-point
data are already in the unit of ``Z Amplitude``; integer data span
``Minimum``..``Maximum`` counts for ``Z Amplitude`` (checked on top-1.top:
18.8851 nm / 973 counts equals its Z calibration 21.2 nm/V × gain 3 × 20 V /
65536).  Rows are kept in file order (row 0 = first stored line).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..heightfield import HeightField, make_heightfield
from . import Reader, register
from ._common import fail, length_unit_m, need_bytes, need_grid

__all__ = ["read_wsxm"]

FMT = "wsxm"
_DTYPES = {"short": "<i2", "integer": "<i4", "int": "<i4", "float": "<f4", "double": "<f8"}


def _header(path: Path, buf: bytes) -> tuple[dict[str, str], int]:
    m = re.search(rb"Image header size:\s*(\d+)", buf[:4096])
    if not buf.startswith(b"WSxM file copyright") or not m:
        raise fail(path, FMT, "not a WSxM image (no 'Image header size')")
    size = int(m.group(1))
    need_bytes(path, FMT, buf, size, "the header")
    head: dict[str, str] = {}
    for line in buf[:size].decode("latin-1").splitlines():
        if ":" in line and not line.strip().startswith("["):
            k, v = line.split(":", 1)
            head.setdefault(k.strip().lower(), v.strip())
    return head, size


def _length(path: Path, head: dict[str, str], key: str) -> tuple[float, str]:
    v = head.get(key)
    m = re.match(r"([-+]?[\d.]+(?:[eE][-+]?\d+)?)\s*(\S*)", v or "")
    if not m:
        raise fail(path, FMT, f"header lacks '{key}'")
    return float(m.group(1)), m.group(2)


def read_wsxm(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read a WSxM ``.stp``/``.top`` image."""
    buf = path.read_bytes()
    head, start = _header(path, buf)
    name = head.get("acquisition channel", "Topography") or "Topography"
    if channel is not None and channel.lower() not in (name.lower(), "height", "topography"):
        raise fail(path, FMT, f"no channel '{channel}' (channels: {name})")
    try:
        nx, ny = int(head["number of columns"]), int(head["number of rows"])
    except (KeyError, ValueError):
        raise fail(path, FMT, "header lacks 'Number of columns'/'Number of rows'") from None
    dtype = _DTYPES.get(head.get("image data type", "short").lower())
    if dtype is None:
        raise fail(path, FMT, f"unsupported Image Data Type '{head['image data type']}'")
    nx, ny = need_grid(path, FMT, nx, ny)
    n = nx * ny
    need_bytes(path, FMT, buf, start + n * np.dtype(dtype).itemsize, f"{nx}x{ny} {dtype} values")
    raw = np.frombuffer(buf, dtype=dtype, count=n, offset=start).reshape(ny, nx).astype(np.float64)
    xa, xu = _length(path, head, "x amplitude")
    ya, yu = _length(path, head, "y amplitude")
    kx, ky = length_unit_m(xu), length_unit_m(yu)
    if kx is None or ky is None:
        raise fail(path, FMT, f"unknown lateral unit in 'X Amplitude: {head.get('x amplitude')}'")
    za, zu = _length(path, head, "z amplitude")
    kz = length_unit_m(zu)
    meta = {"z_unit": zu, "data_type": head.get("image data type", "short")}
    if kz is None:
        kz = 1.0
        meta["note"] = f"Z unit '{zu}' is not a length"
    if dtype.startswith("<f"):
        z = raw * kz
    else:
        lo, hi = float(head.get("minimum", 0) or 0), float(head.get("maximum", 0) or 0)
        span = hi - lo if hi > lo else float(2 ** (8 * np.dtype(dtype).itemsize))
        z = raw * (za * kz / span)
    return make_heightfield(z, (ya * ky / ny, xa * kx / nx), format=FMT, channel=name,
                            source=str(path), metadata=meta)


register(
    Reader(
        name=FMT,
        suffixes=(".stp", ".top"),
        read=read_wsxm,
        sniff=lambda head: head.startswith(b"WSxM file copyright"),
        description="WSxM image (.stp, .top)",
    )
)
