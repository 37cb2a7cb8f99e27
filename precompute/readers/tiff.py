"""TIFF-based AFM files: Park Systems ``.tiff``, JPK ``.jpk``, and plain TIFF.

One reader for every ``II*\\0``/``MM\\0*`` file, dispatching on private tags
(read with :mod:`tifffile`).

Park Systems (PSIA) — reference: Gwyddion ``modules/file/psia.c``.  Tag 50432
holds the magic 0x0E031301, 50434 the data (int16, or float32 in version
0x01000002 files: chosen by the tag's byte count), 50435 a little-endian
header: image type, source name (UTF-16, 32 chars), mode, ..., xres, yres,
..., X/Y scan size and offset in µm, ..., data gain, Z scale, Z offset, Z unit
(UTF-16, 8 chars).  Heights are ``10**unit * gain * (raw * z_scale + z_offset)``
as Gwyddion computes them (the gain's sign included).  Park stores the bottom
line first; the array is flipped so row 0 is the image top, as in Gwyddion.

JPK NanoWizard ``.jpk`` — reference: Gwyddion ``modules/file/jpktiff.c``.
Page 0 carries the grid: 32834/32835 scan lengths U/V in metres, 32838/32839
pixel counts.  Each further page is a channel: 32848 name, 32849 retrace flag,
32850 display name, 32896 number of calibration slots, 32897 default slot;
slot *i* lives at tag ``32912 + 48 i`` (name) with its encoder at
``32912 + 48 i + 16`` (+2 unit, +3 scaling type, +4 multiplier, +5 offset).
Linear scalings map the raw integers directly (``raw*m + o``; their offsets are
``-m * 2**31`` in the files seen, i.e. each slot is raw-based, not chained).
The "calibrated" slot (else "nominal", else the default) is used for heights.
Rows are kept in file order (row 0 = first stored line); the file's own scan
direction is in the metadata.

Plain TIFF: the first page as metres; needs ``pixel_size_m``.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import UserError
from ..heightfield import HeightField, make_heightfield
from . import Reader, register
from ._common import fail, length_unit_m, need_grid, pick_channel

__all__ = ["read_tiff", "tiff_channels"]

FMT = "tiff"
PARK_MAGIC = 0x0E031301


def _check_ifd_chain(path: Path) -> None:
    """Walk the classic-TIFF IFD chain: tifffile silently drops pages past a cut."""
    buf = path.read_bytes()
    if len(buf) < 8 or buf[2:4] not in (b"*\0", b"\0*"):
        return  # BigTIFF or not TIFF: leave it to tifffile
    e = "<" if buf[:2] == b"II" else ">"
    (off,) = struct.unpack_from(e + "I", buf, 4)
    seen = 0
    while off:
        if off + 2 > len(buf) or seen > 10000:
            raise fail(path, FMT, f"file is truncated: image directory at byte {off}, the file has {len(buf)}")
        (n,) = struct.unpack_from(e + "H", buf, off)
        end = off + 2 + 12 * n + 4
        if end > len(buf):
            raise fail(path, FMT, f"file is truncated inside the image directory at byte {off}")
        (off,) = struct.unpack_from(e + "I", buf, end - 4)
        seen += 1


def _open(path: Path) -> Any:
    import tifffile

    _check_ifd_chain(path)

    try:
        tif = tifffile.TiffFile(str(path))
        _ = tif.pages[0]
    except Exception as exc:  # tifffile raises TiffFileError, struct.error, ... on damage
        raise fail(path, FMT, f"cannot read the TIFF structure ({type(exc).__name__}: {str(exc)[:80]}); "
                   "the file is truncated or corrupted") from None
    size = path.stat().st_size
    for page in tif.pages:
        end = max((o + c for o, c in zip(page.dataoffsets, page.databytecounts)), default=0)
        if end > size:
            tif.close()
            raise fail(path, FMT, f"file is truncated: image data run to byte {end}, the file has {size}")
    return tif


def _check_page(path: Path, fmt: str, page: Any) -> None:
    """The page's declared size is bounded before tifffile allocates it (width 2³¹ → 2 TiB)."""
    need_grid(path, fmt, page.imagewidth, page.imagelength)
    samples = max(1, math.prod(int(n) for n in page.shape) // max(1, page.imagewidth * page.imagelength))
    if samples > 4:
        raise fail(path, fmt, f"image page declares {samples} samples per pixel (the file is damaged)")


def _tag(page: Any, code: int, default: Any = None) -> Any:
    t = page.tags.get(code)
    return default if t is None else t.value


def _kind(tif: Any) -> str:
    p0 = tif.pages[0]
    if _tag(p0, 50432) == PARK_MAGIC:
        return "park"
    if _tag(p0, 32834) is not None and _tag(p0, 32838) is not None:
        return "jpk"
    return "plain"


# ---------------------------------------------------------------- Park Systems
def _wstr(buf: bytes, off: int, n: int) -> str:
    return buf[off:off + 2 * n].decode("utf-16-le", "replace").split("\0", 1)[0]


def _park(path: Path, tif: Any, channel: str | None) -> HeightField:
    page = tif.pages[0]
    head = _tag(page, 50435)
    data = _tag(page, 50434)
    if not isinstance(head, bytes) or len(head) < 284 or not isinstance(data, bytes):
        raise fail(path, "park", "the Park header or data tag (50435/50434) is missing or short")
    name = _wstr(head, 4, 32) or "Topography"
    if channel is not None and channel.lower() not in (name.lower(), "height", "topography"):
        raise fail(path, "park", f"no channel '{channel}' (channels: {name})")
    image_type = struct.unpack_from("<i", head, 0)[0]
    if image_type != 0:
        raise fail(path, "park", f"image type {image_type} is not a 2-D image (line profile or spectroscopy)")
    xres, yres = struct.unpack_from("<ii", head, 100)
    xreal, yreal = struct.unpack_from("<dd", head, 140)  # µm
    gain, z_scale, z_offset = struct.unpack_from("<ddd", head, 220)
    z_unit = _wstr(head, 244, 8)
    xres, yres = need_grid(path, "park", xres, yres)
    n = xres * yres
    if n <= 0 or not xreal > 0 or not yreal > 0:
        raise fail(path, "park", f"bad size {xres}x{yres} / {xreal}x{yreal} µm in the header")
    if len(data) == 4 * n:
        raw = np.frombuffer(data, dtype="<f4", count=n)
    elif len(data) == 2 * n:
        raw = np.frombuffer(data, dtype="<i2", count=n)
    else:
        raise fail(path, "park", f"data tag has {len(data)} bytes, expected {2 * n} or {4 * n} "
                   f"for {xres}x{yres}; the file is truncated or corrupted")
    k = length_unit_m(z_unit)
    meta = {"z_unit": z_unit, "data_gain": repr(gain), "version": hex(_tag(page, 50433, 0)),
            "mode": _wstr(head, 68, 8)}
    if k is None:
        k = 1.0
        meta["note"] = f"Z unit '{z_unit}' is not a length"
    z = k * gain * (raw.astype(np.float64).reshape(yres, xres) * (z_scale or 1.0) + z_offset)
    return make_heightfield(np.flipud(z), (yreal * 1e-6 / yres, xreal * 1e-6 / xres),
                            format="park", channel=name, source=str(path), metadata=meta)


# ------------------------------------------------------------------------ JPK
def _jpk_pages(tif: Any) -> list[tuple[str, Any]]:
    out = []
    for page in tif.pages[1:]:
        name = _tag(page, 32850) or _tag(page, 32848)
        if name is None:
            continue
        retrace = _tag(page, 32849)
        label = f"{name} ({'retrace' if retrace else 'trace'})" if retrace is not None else str(name)
        out.append((label, page))
    # Names must be unique for selection; plain names work when they are.
    return out


def _jpk_slot(page: Any) -> tuple[str, float, float, str]:
    # Slot tags run from 32912 in steps of 48 up to the last tag code 65535: at most
    # 680 slots, whatever a damaged count says.
    nslots = max(0, min(int(_tag(page, 32896, 0) or 0), (65535 - 32912) // 48 + 1))
    slots: dict[str, tuple[float, float, str]] = {}
    for i in range(nslots):
        base = 32912 + 48 * i
        sname = _tag(page, base)
        if sname is None:
            continue
        mult = _tag(page, base + 16 + 4)
        off = _tag(page, base + 16 + 5)
        unit = _tag(page, base + 16 + 2) or ""
        if mult is None:  # NullScaling: raw data
            mult, off = 1.0, 0.0
        slots[str(sname)] = (float(mult), float(off or 0.0), str(unit))
    for want in ("calibrated", "nominal", str(_tag(page, 32897, ""))):
        if want in slots:
            m, o, u = slots[want]
            return want, m, o, u
    return "raw", 1.0, 0.0, ""


def _jpk(path: Path, tif: Any, channel: str | None) -> HeightField:
    p0 = tif.pages[0]
    ulen, vlen = float(_tag(p0, 32834)), float(_tag(p0, 32835))
    ni, nj = int(_tag(p0, 32838)), int(_tag(p0, 32839))
    pages = _jpk_pages(tif)
    labels = [lab for lab, _ in pages]
    plain = [str(_tag(p, 32850) or _tag(p, 32848)) for _, p in pages]
    if channel is not None and channel.lower() in [s.lower() for s in plain] and channel.lower() not in [s.lower() for s in labels]:
        i = [s.lower() for s in plain].index(channel.lower())
    else:
        i = pick_channel(path, "jpk", labels, channel)
    label, page = pages[i]
    end = max((o + c for o, c in zip(page.dataoffsets, page.databytecounts)), default=0)
    if end > path.stat().st_size:
        raise fail(path, "jpk", f"file is truncated: channel '{label}' needs {end} bytes")
    _check_page(path, "jpk", page)
    try:
        raw = page.asarray()
    except Exception as exc:
        raise fail(path, "jpk", f"cannot read channel '{label}' ({type(exc).__name__}: {exc}); "
                   "the file is truncated or corrupted") from None
    slot, mult, off, unit = _jpk_slot(page)
    if raw.shape != (nj, ni):
        ni, nj = raw.shape[1], raw.shape[0]
    k = length_unit_m(unit)
    meta = {"slot": slot, "z_unit": unit, "scan_direction": str(_tag(p0, 32843, ""))}
    if k is None:
        k = 1.0
        meta["note"] = f"channel unit '{unit}' is not a length"
    z = (raw.astype(np.float64) * mult + off) * k
    return make_heightfield(z, (vlen / nj, ulen / ni), format="jpk", channel=label,
                            source=str(path), metadata=meta)


# ---------------------------------------------------------------------- entry
def tiff_channels(path: Path) -> list[str]:
    """Channel names: JPK pages, Park's source name, or one plain image."""
    with _open(path) as tif:
        kind = _kind(tif)
        if kind == "jpk":
            return [lab for lab, _ in _jpk_pages(tif)]
        if kind == "park":
            head = _tag(tif.pages[0], 50435)
            return [_wstr(head, 4, 32) or "Topography"] if isinstance(head, bytes) else ["Topography"]
        return ["Height"]


def read_tiff(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read a Park, JPK or plain TIFF scan."""
    with _open(path) as tif:
        kind = _kind(tif)
        try:
            if kind == "park":
                return _park(path, tif, channel)
            if kind == "jpk":
                return _jpk(path, tif, channel)
            if pixel_size_m is None:
                raise fail(path, FMT, "a plain TIFF has no calibration; give --pixel-size "
                           "(heights are taken as metres)")
            _check_page(path, FMT, tif.pages[0])
            arr = tif.pages[0].asarray()
        except UserError:
            raise
        except (struct.error, ValueError, OSError, EOFError) as exc:
            raise fail(path, FMT, f"corrupted or truncated TIFF ({type(exc).__name__}: {exc})") from None
    if arr.ndim != 2:
        raise fail(path, FMT, f"the image has shape {arr.shape}; a height map must be one grey channel")
    return make_heightfield(arr, pixel_size_m, format="tiff", channel=channel or "Height",
                            source=str(path))


register(
    Reader(
        name=FMT,
        suffixes=(".tiff", ".tif", ".jpk"),
        read=read_tiff,
        sniff=lambda head: head[:4] in (b"II*\0", b"MM\0*"),
        channels=tiff_channels,
        description="TIFF: Park Systems, JPK NanoWizard, or plain (needs --pixel-size)",
    )
)
