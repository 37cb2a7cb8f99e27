"""NT-MDT ``.mdt`` files (Nova / NOVA Px): scanned and MDA image frames.

Reference: Gwyddion ``modules/file/nt-mdt.c``.  Little-endian throughout.
File header: magic ``01 b0 93 ff``, file size - 33 (uint32 at 4), the last
frame's number (uint16 at 12); frames start at byte 33.  Each frame: size
(uint32, header included), type (uint16), version (2 bytes), date and time
(6 x uint16), ``var_size`` (uint16) -- 22 bytes.  Two frame types hold
images:

* **scanned** (type 0): three axis scales (offset float32, step float32,
  unit int16 code: -5 m, -4 cm, -3 mm, -2 µm, -1 nm, 0 Å) for X, Y, Z, the
  scan variables, then after ``var_size`` a frame-mode block (mode, xres,
  yres, ndots as uint16), the dots, and ``xres*yres`` int16 heights:
  ``z = offset + step * raw``.
* **MDA** (type 106): an extended header (``headSize`` at 0, name, comment,
  spec, view and source sizes at 40..60), the name and an XML comment, then
  an array record: ``StructLen`` and ``ArraySize``, ``cellSize``, the number of
  dimensions and of measurands, followed by one calibration per axis (name,
  unit string, ``bias``, ``scale``, ``minIndex``/``maxIndex``, ``dataType``:
  -2 int16, -4 int32, 2/4 unsigned, ``-(4+23*256)`` float32,
  ``-(8+52*256)`` float64).  An image has two dimensions (X, Y) and its
  height is the first measurand: ``z = bias + scale * raw``.

Pixel size is the axis step (``step`` or ``scale``: the distance between
samples; Gwyddion's MDA import spreads ``(n-1)`` steps over the field instead).
NT-MDT stores the bottom line first, as Gwyddion's import flips it: the array
is flipped so row 0 is the image top.  Channels are the image frames, named by
their title (MDA) or ``"Frame <i>"``.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..heightfield import HeightField, make_heightfield
from . import Reader, register
from ._common import fail, length_unit_m, pick_channel

__all__ = ["read_mdt", "mdt_channels"]

FMT = "mdt"
MAGIC = b"\x01\xb0\x93\xff"
FILE_HEADER = 33
FRAME_HEADER = 22
#: Axis unit codes of scanned frames (Gwyddion's mdt_units), metres per unit.
UNIT_CODES = {-5: 1.0, -4: 1e-2, -3: 1e-3, -2: 1e-6, -1: 1e-9, 0: 1e-10}
MDA_TYPES = {
    -1: "<i1", 1: "<u1", -2: "<i2", 2: "<u2", -4: "<i4", 4: "<u4", -8: "<i8", 8: "<u8",
    -(4 + 23 * 256): "<f4", -(8 + 52 * 256): "<f8",
}
#: SI unit code of an MDA calibration when its unit string is empty: metre.
SI_METRE = 0x0000000000000101


@dataclass(frozen=True)
class _Image:
    name: str
    nx: int
    ny: int
    dx_m: float
    dy_m: float
    z_scale: float  # metres (or the unit below) per raw step
    z_offset: float
    z_unit: str
    dtype: str
    offset: int  # of the matrix in the file


def _u32(buf: bytes, at: int) -> int:
    return struct.unpack_from("<I", buf, at)[0]


def _calibration(path: Path, buf: bytes, at: int, end: int) -> tuple[int, dict]:
    """One MDA calibration record at ``at``: (its total length, fields)."""
    if at + 8 > end:
        raise fail(path, FMT, "MDA frame is truncated in a calibration record")
    tot, struct_len = struct.unpack_from("<II", buf, at)
    p = at + 8
    if p + 76 > end or tot < 8 or at + tot > end:
        raise fail(path, FMT, "MDA frame has a damaged calibration record")
    name_len, comment_len, unit_len = struct.unpack_from("<III", buf, p)
    si_unit, _acc = struct.unpack_from("<Qd", buf, p + 12)
    bias, scale = struct.unpack_from("<dd", buf, p + 36)
    min_i, max_i = struct.unpack_from("<QQ", buf, p + 52)
    dtype, author_len = struct.unpack_from("<iI", buf, p + 68)
    s = p + struct_len
    name = buf[s : s + name_len].decode("cp1251", errors="replace")
    s += name_len + comment_len
    unit = buf[s : s + unit_len].decode("latin-1", errors="replace").strip()
    return tot, {"name": name, "unit": unit, "si": si_unit, "bias": bias, "scale": scale,
                 "n": int(max_i) - int(min_i) + 1, "dtype": dtype}


def _axis_metres(cal: dict) -> float | None:
    if cal["unit"]:
        return length_unit_m(cal["unit"])
    return 1.0 if cal["si"] == SI_METRE else None


def _images(path: Path, buf: bytes) -> list[_Image]:
    if len(buf) < FILE_HEADER or not buf.startswith(MAGIC):
        raise fail(path, FMT, "not an NT-MDT file (no 01 b0 93 ff signature)")
    last = struct.unpack_from("<H", buf, 12)[0]
    out: list[_Image] = []
    pos = FILE_HEADER
    for i in range(last + 1):
        if pos + FRAME_HEADER > len(buf):
            raise fail(path, FMT, f"file is truncated in the header of frame {i} (the file lists {last + 1})")
        size, ftype = struct.unpack_from("<IH", buf, pos)
        var_size = struct.unpack_from("<H", buf, pos + 20)[0]
        end = pos + size
        if size < FRAME_HEADER or end > len(buf):
            raise fail(path, FMT, f"file is truncated: frame {i} needs {size} bytes from {pos}, the file has {len(buf)}")
        p = pos + FRAME_HEADER
        if ftype == 0:
            out.append(_scanned(path, buf, i, p, var_size, end))
        elif ftype == 106:
            img = _mda(path, buf, i, p, end)
            if img is not None:
                out.append(img)
        pos = end
    return out


def _scanned(path: Path, buf: bytes, i: int, p: int, var_size: int, end: int) -> _Image:
    if var_size < 30 or p + var_size + 8 > end:
        raise fail(path, FMT, f"frame {i}: scanned-data header is too short")
    (xo, xs, xu), (yo, ys, yu), (zo, zs, zu) = (struct.unpack_from("<ffh", buf, p + 10 * k) for k in range(3))
    q = p + var_size
    _mode, nx, ny, ndots = struct.unpack_from("<HHHH", buf, q)
    q += 8
    if ndots:
        q += 14 + 16 * ndots
    if xu not in UNIT_CODES or yu not in UNIT_CODES:
        raise fail(path, FMT, f"frame {i}: lateral unit codes {xu}/{yu} are not lengths")
    z_unit = "m" if zu in UNIT_CODES else f"code {zu}"
    kz = UNIT_CODES.get(zu, 1.0)
    return _Image(f"Frame {i}", nx, ny, abs(xs) * UNIT_CODES[xu], abs(ys) * UNIT_CODES[yu],
                  zs * kz, zo * kz, z_unit, "<i2", q)


def _mda(path: Path, buf: bytes, i: int, p: int, end: int) -> _Image | None:
    if p + 64 > end:
        raise fail(path, FMT, f"frame {i}: MDA header is truncated")
    head_size = _u32(buf, p)
    name_size, comm_size, view_size, spec_size, source_size = struct.unpack_from("<5I", buf, p + 44)
    q = p + head_size
    name = buf[q : q + name_size].decode("cp1251", errors="replace").strip() or f"Frame {i}"
    q += name_size + comm_size + spec_size + view_size + source_size
    if q + 32 > end:
        raise fail(path, FMT, f"frame {i}: MDA array record is truncated")
    struct_len = _u32(buf, q + 4)
    sp = q + 8
    _array_size, _cell, ndim, nmes = struct.unpack_from("<QIII", buf, sp)
    q = sp + struct_len
    cals = []
    for _ in range(ndim + nmes):
        tot, cal = _calibration(path, buf, q, end)
        cals.append(cal)
        q += tot
    if ndim != 2 or nmes < 1:
        return None  # spectra and volumes are not height maps
    cx, cy, cz = cals[0], cals[1], cals[2]
    kx, ky = _axis_metres(cx), _axis_metres(cy)
    if kx is None or ky is None:
        raise fail(path, FMT, f"frame {i} '{name}': axis units '{cx['unit']}'/'{cy['unit']}' are not lengths")
    if cz["dtype"] not in MDA_TYPES:
        raise fail(path, FMT, f"frame {i} '{name}': unsupported data type {cz['dtype']}")
    kz = _axis_metres(cz)
    z_unit = "m" if kz is not None else (cz["unit"] or "?")
    kz = kz if kz is not None else 1.0
    return _Image(name, cx["n"], cy["n"], abs(cx["scale"]) * kx, abs(cy["scale"]) * ky,
                  cz["scale"] * kz, cz["bias"] * kz, z_unit, MDA_TYPES[cz["dtype"]], q)


def mdt_channels(path: Path) -> list[str]:
    """Image frames in file order."""
    return [im.name for im in _images(path, path.read_bytes())]


def read_mdt(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read one image frame of an NT-MDT file (the topography one by default)."""
    buf = path.read_bytes()
    images = _images(path, buf)
    if not images:
        raise fail(path, FMT, "the file holds no image frame (only spectra, curves or text)")
    im = images[pick_channel(path, FMT, [x.name for x in images], channel, [x.z_unit == "m" for x in images])]
    if im.nx < 1 or im.ny < 1:
        raise fail(path, FMT, f"frame '{im.name}' has a {im.nx}x{im.ny} grid")
    dtype = np.dtype(im.dtype)
    need = im.offset + im.nx * im.ny * dtype.itemsize
    if need > len(buf):
        raise fail(path, FMT, f"file is truncated: frame '{im.name}' needs {need} bytes, the file has {len(buf)}")
    raw = np.frombuffer(buf, dtype=dtype, count=im.nx * im.ny, offset=im.offset).reshape(im.ny, im.nx)
    z = np.flipud(raw.astype(np.float64) * im.z_scale + im.z_offset)
    meta = {"z_unit": im.z_unit}
    if im.z_unit != "m":
        meta["note"] = f"frame unit is '{im.z_unit}', not a length"
    return make_heightfield(z, (im.dy_m, im.dx_m), format=FMT, channel=im.name, source=str(path), metadata=meta)


register(
    Reader(
        name=FMT,
        suffixes=(".mdt",),
        read=read_mdt,
        sniff=lambda head: head.startswith(MAGIC),
        channels=mdt_channels,
        description="NT-MDT Nova (.mdt)",
    )
)
