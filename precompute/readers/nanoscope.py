"""Bruker / Veeco / Digital Instruments NanoScope files (``.spm``, ``.000``-``.999``, ``.di``).

References: Bruker NanoScope User Guide 8.10, "File format" (CIAO parameter
objects: ``\\@2:Z scale: V [soft-scale tag] (hard scale V/LSB) hard value V``)
and Gwyddion ``modules/file/nanoscope.c`` (``get_physical_scale``).

The file starts with a text header ``\\*File list`` ... ``\\*File list end``,
in sections ``\\*Scanner list``, ``\\*Ciao scan list``, one ``\\*Ciao image
list`` per channel (``Data offset``, ``Data length``, ``Bytes/pixel``,
``Samps/line``, ``Number of lines``, ``Scan Size: 1 1 ~m``, ``@2:Image Data``,
``@2:Z scale``).  Data are little-endian signed integers of 2 or 4 bytes;
NanoScope 9.x writes int32 for every channel (the storage width is
``Data length / (Samps/line x Number of lines)``) while ``Bytes/pixel``
(2 for e.g. Height, Amplitude Error) still sets the scaling.

Z scaling, as Bruker's guide and Gwyddion do it::

    z = raw / 2**(8*bytes_per_pixel) * hard_value[V] * sens[nm/V]

where ``hard_value`` is the last number of ``@2:Z scale`` and ``sens`` the
value of the parameter named in its brackets (``Sens. Zscan``, ``Sens. Zsens``,
``Sens. ZsensSens``), looked up in the scanner or scan list.  (For 32-bit files
``hard_value/2**32`` equals the printed V/LSB hard scale; for old 16-bit ones
the V/LSB figure is the DAC's, not the data's, so it is not used.)

Orientation: NanoScope stores the bottom line first; the array is flipped so
row 0 is the image top, as Gwyddion shows it.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..heightfield import HeightField, make_heightfield
from . import Reader, register
from ._common import fail, length_unit_m, need_bytes, need_grid, pick_channel

__all__ = ["read_nanoscope", "nanoscope_channels"]

FMT = "nanoscope"
_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"

Section = dict[str, str]


def _sections(path: Path, buf: bytes) -> list[tuple[str, Section]]:
    end = buf.find(b"\\*File list end")
    if end < 0:
        raise fail(path, FMT, "file is truncated: no '\\*File list end' in the header")
    text = buf[:end].decode("latin-1")
    out: list[tuple[str, Section]] = []
    for line in text.replace("\r\n", "\n").replace("\r", "\n").split("\n"):
        line = line.strip()
        if line.startswith("\\*"):
            out.append((line[2:].strip().lower(), {}))
        elif line.startswith("\\") and out:
            body = line[1:]
            m = re.match(r"(@\d+:)?([^:]*):\s?(.*)$", body)
            if m:
                key = ((m.group(1) or "") + m.group(2)).strip().lower()
                out[-1][1].setdefault(key, m.group(3).strip())
    return out


def _images(path: Path, buf: bytes) -> tuple[list[Section], Section]:
    """Image sections and the merged scanner/scan lists (for soft-scale lookup)."""
    secs = _sections(path, buf)
    params: Section = {}
    images: list[Section] = []
    for name, sec in secs:
        if name in ("ciao image list", "afm image list", "ncafm image list"):
            images.append(sec)
        else:
            for k, v in sec.items():
                params.setdefault(k, v)
    return images, params


def _name(sec: Section) -> str:
    v = sec.get("@2:image data") or sec.get("image data") or ""
    m = re.search(r'"([^"]*)"', v)
    if m and m.group(1):
        return m.group(1)
    m = re.search(r"\[([^\]]*)\]", v)
    return m.group(1) if m and m.group(1) else "Height"


def _names(images: list[Section]) -> list[str]:
    names = [_name(s) for s in images]
    out = []
    for s, n in zip(images, names):
        if names.count(n) > 1 and s.get("line direction"):
            n = f"{n} ({s['line direction']})"  # Trace/Retrace pairs share a name
        out.append(n)
    return out


def nanoscope_channels(path: Path) -> list[str]:
    """Channel names (the quoted ``@2:Image Data`` designations)."""
    buf = path.read_bytes()
    return _names(_images(path, buf)[0])


def _num(path: Path, sec: Section, key: str, default: float | None = None) -> float:
    v = sec.get(key)
    m = re.match(_NUM, v.strip()) if v else None
    if not m:
        if default is not None:
            return default
        raise fail(path, FMT, f"header lacks a number for '{key}'")
    return float(m.group(0))


def _z_scale(path: Path, sec: Section, params: Section) -> tuple[float, str]:
    """Factor from raw/2**(8 bpp) to the physical value, and its unit ('m' for heights)."""
    zs = sec.get("@2:z scale")
    if zs is None:
        zs = sec.get("z scale")
        if zs is None:
            raise fail(path, FMT, "image has no 'Z scale' entry")
        # Old style "Z scale: 0.5 V (hard scale)": Gwyddion scales hard value * 65536/hard scale.
        m = re.match(rf"({_NUM})\s*([^\s(]*)\s*(?:\(({_NUM})\))?", zs)
        if not m:
            raise fail(path, FMT, f"cannot parse 'Z scale: {zs}'")
        value, unit = float(m.group(1)), m.group(2)
        if m.group(3):
            value *= 65536.0 / float(m.group(3))
        k = length_unit_m(unit)
        return (value * k, "m") if k else (value, unit)
    m = re.match(rf"V\s*(?:\[([^\]]*)\])?\s*(?:\(([^)]*)\))?\s*({_NUM})\s*(\S*)", zs)
    if not m:
        raise fail(path, FMT, f"cannot parse '@2:Z scale: {zs}'")
    tag, hard_value = m.group(1), float(m.group(3))
    if not tag:
        return hard_value, m.group(4) or "V"
    sens = params.get("@" + tag.lower()) or sec.get("@" + tag.lower())
    if sens is None:
        return hard_value, "V"  # Gwyddion does the same: no soft scale known, volts
    ms = re.match(rf"V\s*(?:\[[^\]]*\])?\s*(?:\([^)]*\))?\s*({_NUM})\s*(\S*)", sens)
    if not ms:
        raise fail(path, FMT, f"cannot parse '@{tag}: {sens}'")
    unit = ms.group(2).split("/")[0]  # "nm/V" -> nm
    k = length_unit_m(unit)
    if k is None:
        return hard_value * float(ms.group(1)), unit or "V"
    return hard_value * float(ms.group(1)) * k, "m"


def read_nanoscope(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read one channel of a NanoScope file."""
    buf = path.read_bytes()
    images, params = _images(path, buf)
    names = _names(images)
    quoted = [_name(s) for s in images]
    if channel is not None and channel.lower() in [q.lower() for q in quoted]:
        i = [q.lower() for q in quoted].index(channel.lower())
    else:
        i = pick_channel(path, FMT, names, channel)
    sec, name = images[i], names[i]
    # Every image must fit in the file, not only the one asked for: a cut file is damaged.
    for other, oname in zip(images, names):
        if "data offset" in other:
            o = int(_num(path, other, "data offset"))
            n = int(_num(path, other, "data length", 0))
            need_bytes(path, FMT, buf, o + n, f"channel '{oname}'")
    nx, ny = need_grid(path, FMT, _num(path, sec, "samps/line"), _num(path, sec, "number of lines"))
    bpp = int(_num(path, sec, "bytes/pixel", 2))
    if bpp not in (2, 4):
        raise fail(path, FMT, f"unsupported {bpp} bytes per pixel")
    if "data offset" not in sec:
        raise fail(path, FMT, "ASCII NanoScope export is not supported (no 'Data offset')")
    offset = int(_num(path, sec, "data offset"))
    length = int(_num(path, sec, "data length", bpp * nx * ny))
    # NanoScope 9.x stores every channel as int32 whatever its Bytes/pixel:
    # the storage width is Data length / (Samps/line x Number of lines), while
    # Bytes/pixel still sets the scaling below (raw / 2**(8*Bytes/pixel)).
    if nx <= 0 or ny <= 0 or length % (nx * ny) or length // (nx * ny) not in (2, 4):
        raise fail(path, FMT, f"channel '{name}': Data length {length} is not 2 or 4 bytes x {nx}x{ny}")
    width = length // (nx * ny)
    need_bytes(path, FMT, buf, offset + length, f"channel '{name}'")
    raw = np.frombuffer(buf, dtype="<i2" if width == 2 else "<i4", count=nx * ny, offset=offset)
    # Scan size "1 1 ~m" (x y unit) or old "1769.08 nm" (square).
    ss = sec.get("scan size") or params.get("scan size")
    if ss is None:
        raise fail(path, FMT, "header has no 'Scan Size'")
    m = re.match(rf"({_NUM})\s+(?:({_NUM})\s+)?(\S+)", ss)
    k = length_unit_m(m.group(3)) if m else None
    if m is None or k is None:
        raise fail(path, FMT, f"cannot parse 'Scan Size: {ss}'")
    xreal = float(m.group(1)) * k
    yreal = float(m.group(2)) * k if m.group(2) else xreal
    scale, unit = _z_scale(path, sec, params)
    z = raw.reshape(ny, nx).astype(np.float64) * (scale / 2.0 ** (8 * bpp))
    z = np.flipud(z)
    meta = {"z_unit": unit, "bytes_per_pixel": str(bpp), "storage_bytes": str(width), "version": params.get("version", "")}
    if unit != "m":
        meta["note"] = f"channel unit is '{unit}', not a length"
    return make_heightfield(z, (yreal / ny, xreal / nx), format=FMT, channel=name,
                            source=str(path), metadata=meta)


def _sniff(head: bytes) -> bool:
    return head.startswith((b"\\*File list", b"\\*Force file list", b"?*File list"))


register(
    Reader(
        name=FMT,
        suffixes=(".spm", ".di", ".000", ".001", ".002", ".003", ".004", ".005"),
        read=read_nanoscope,
        sniff=_sniff,
        channels=nanoscope_channels,
        description="Bruker/Veeco NanoScope",
    )
)
