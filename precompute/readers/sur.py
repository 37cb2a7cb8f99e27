"""Digital Surf ``.sur`` surfaces (MountainsMap, many profilometers and AFMs).

Reference: Gwyddion ``modules/file/surffile.c``.  A 512-byte little-endian
header (``format`` 0 = PC; big-endian Macintosh files are refused), then the
comment and private zones, then the matrix of ``pointsize`` 16- or 32-bit
signed integers, X fastest.  The fields used, by offset::

    0   "DIGITAL SURF" (uncompressed; "DSCOMPRESSED" is refused)
    12  format (int16)      14 number of objects      18 studiable type
    86  special points (int16): non-measured points are coded below zmin
    98  pointsize (int16)   100 zmin, 104 zmax (int32)
    108 points per line, 112 number of lines (int32)
    120 dx, 124 dy, 128 dz (float32)  in the units at
    180 dx unit, 196 dy unit, 212 dz unit (16 chars each)
    334 comment size, 336 private size (uint16)

Heights are ``raw * dz`` in the dz unit (SurfaceTopography does the same; the
Z offset at 474 is a display offset, not applied).  Rows are kept in file
order (row 0 = the first line stored), as SurfaceTopography and Gwyddion.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from ..heightfield import HeightField, make_heightfield
from . import Reader, register
from ._common import fail, length_unit_m, need_bytes

__all__ = ["read_sur"]

FMT = "sur"
HEADER = 512


def _str(buf: bytes, offset: int, n: int) -> str:
    return buf[offset : offset + n].split(b"\0")[0].decode("latin-1").strip()


def read_sur(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read the first object of a Digital Surf ``.sur`` file."""
    buf = path.read_bytes()
    need_bytes(path, FMT, buf, HEADER, "the header")
    sig = _str(buf, 0, 12)
    if sig == "DSCOMPRESSED":
        raise fail(path, FMT, "compressed Digital Surf files are not supported; save uncompressed")
    if sig != "DIGITAL SURF":
        raise fail(path, FMT, f"not a Digital Surf file (signature '{sig}')")
    (fmt_code,) = struct.unpack_from("<h", buf, 12)
    if fmt_code != 0:
        raise fail(path, FMT, f"byte order code {fmt_code} (Macintosh/big-endian) is not supported")
    if channel is not None and channel.lower() not in ("height", "z", "topography"):
        raise fail(path, FMT, f"no channel '{channel}' (channels: Height)")
    (special,) = struct.unpack_from("<h", buf, 86)
    (pointsize,) = struct.unpack_from("<h", buf, 98)
    zmin, zmax, nx, ny = struct.unpack_from("<iiii", buf, 100)
    dx, dy, dz = struct.unpack_from("<fff", buf, 120)
    ux, uy, uz = _str(buf, 180, 16), _str(buf, 196, 16), _str(buf, 212, 16)
    comment, private = struct.unpack_from("<HH", buf, 334)
    if pointsize not in (16, 32):
        raise fail(path, FMT, f"unsupported point size {pointsize} bits (expected 16 or 32)")
    if nx < 1 or ny < 1:
        raise fail(path, FMT, f"bad grid {nx}x{ny} in the header")
    kx, ky, kz = length_unit_m(ux), length_unit_m(uy), length_unit_m(uz)
    if kx is None or ky is None:
        raise fail(path, FMT, f"lateral units '{ux}'/'{uy}' are not lengths")
    if not all(np.isfinite(v) and v > 0 for v in (dx, dy)):
        raise fail(path, FMT, f"pixel size {dx} x {dy} {ux} is not positive")
    start = HEADER + comment + private
    nbytes = nx * ny * pointsize // 8
    need_bytes(path, FMT, buf, start + nbytes, f"the {nx}x{ny} matrix")
    raw = np.frombuffer(buf, dtype="<i2" if pointsize == 16 else "<i4", count=nx * ny, offset=start)
    raw = raw.reshape(ny, nx)
    z = raw.astype(np.float64) * float(dz)
    if special:
        z[raw < zmin] = np.nan  # non-measured points are written below zmin
    meta = {"z_unit": uz, "comment": _str(buf, HEADER, comment) if comment else ""}
    if kz is None:
        kz = 1.0
        meta["note"] = f"Z unit '{uz}' is not a length"
    return make_heightfield(z, (dy * ky, dx * kx), format=FMT, channel="Height", source=str(path),
                            metadata=meta, height_scale_m=kz)


def _sniff(head: bytes) -> bool:
    return head.startswith((b"DIGITAL SURF", b"DSCOMPRESSED"))


register(
    Reader(
        name=FMT,
        suffixes=(".sur",),
        read=read_sur,
        sniff=_sniff,
        description="Digital Surf / MountainsMap surface (.sur)",
    )
)
