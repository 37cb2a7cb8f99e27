"""Gwyddion native files ``.gwy``: GWYP (Gwyddion 2) and the older GWYO (1.x).

Reference: Gwyddion user guide, "Gwyddion Native File Format"
(http://gwyddion.net/documentation/user-guide-en/gwyfile-format.html) and
Gwyddion's ``libgwyddion/gwyserializable.c`` / ``gwycontainer.c``.

GWYP files are read with :mod:`gwyfile`.  GWYO (Gwyddion 1.x) differs only in
the top-level ``GwyContainer``: each item is ``uint32 GType, name\\0, value``
(GType 20 boolean, 24 int, 40 int64, 60 double, 64 string, 80 object) instead
of typed components; the objects inside (``GwyDataField``, ``GwySIUnit``) use
the same component serialisation as GWYP.  That is parsed here.

Channels are the ``/N/data`` data fields, named by ``/N/data/title``.
Gwyddion stores values in base SI units (the SI-unit string's prefix is only a
display hint, as Gwyddion itself ignores it on load), and row 0 is the image
top: no flip.  A field whose lateral unit is not a length (e.g. empty) needs
``pixel_size_m``; its values are then taken as metres.
"""

from __future__ import annotations

import re
import struct
from pathlib import Path
from typing import Any

import numpy as np

from ..heightfield import HeightField, make_heightfield
from . import Reader, register
from ._common import fail, length_unit_m, need_grid, pick_channel

__all__ = ["read_gwy", "gwy_channels"]

FMT = "gwy"

_SCALAR = {"b": ("<?", 1), "c": ("<c", 1), "i": ("<i", 4), "q": ("<q", 8), "d": ("<d", 8)}
_ARRAY = {"C": ("u1", 1), "I": ("<i4", 4), "Q": ("<i8", 8), "D": ("<f8", 8)}
# GType fundamentals used by the GWYO container (G_TYPE_x << 2).
_GTYPE = {20: ("<?", 1), 12: ("<b", 1), 16: ("<B", 1), 24: ("<i", 4), 28: ("<I", 4),
          40: ("<q", 8), 44: ("<Q", 8), 56: ("<f", 4), 60: ("<d", 8)}


class _Truncated(Exception):
    pass


class _Parser:
    """Minimal GWY serialisation parser; objects become dicts with ``__type__``."""

    def __init__(self, buf: bytes, old: bool) -> None:
        self.buf = buf
        self.old = old

    def _need(self, pos: int, n: int) -> None:
        if pos + n > len(self.buf):
            raise _Truncated(pos + n)

    def cstr(self, pos: int) -> tuple[str, int]:
        end = self.buf.find(b"\0", pos)
        if end < 0:
            raise _Truncated(len(self.buf) + 1)
        raw = self.buf[pos:end]
        try:
            return raw.decode("utf-8"), end + 1
        except UnicodeDecodeError:  # GWYO (Gwyddion 1.x) wrote Latin-1, e.g. b"\xb5m"
            return raw.decode("latin-1"), end + 1

    def obj(self, pos: int) -> tuple[dict[str, Any], int]:
        name, pos = self.cstr(pos)
        self._need(pos, 4)
        (size,) = struct.unpack_from("<I", self.buf, pos)
        pos += 4
        end = pos + size
        self._need(pos, size)
        out: dict[str, Any] = {"__type__": name}
        if self.old and name == "GwyContainer":
            while pos < end:
                self._need(pos, 4)
                (gtype,) = struct.unpack_from("<I", self.buf, pos)
                key, pos = self.cstr(pos + 4)
                if gtype == 64:
                    out[key], pos = self.cstr(pos)
                elif gtype == 80:
                    out[key], pos = self.obj(pos)
                elif gtype in _GTYPE:
                    f, n = _GTYPE[gtype]
                    self._need(pos, n)
                    out[key] = struct.unpack_from(f, self.buf, pos)[0]
                    pos += n
                else:
                    raise ValueError(f"unknown GWYO item type {gtype} for '{key}'")
            return out, end
        while pos < end:
            key, pos = self.cstr(pos)
            self._need(pos, 1)
            t = chr(self.buf[pos])
            pos += 1
            if t in _SCALAR:
                f, n = _SCALAR[t]
                self._need(pos, n)
                out[key] = struct.unpack_from(f, self.buf, pos)[0]
                pos += n
            elif t == "s":
                out[key], pos = self.cstr(pos)
            elif t == "o":
                out[key], pos = self.obj(pos)
            elif t in _ARRAY or t in "SO":
                self._need(pos, 4)
                (count,) = struct.unpack_from("<I", self.buf, pos)
                pos += 4
                if count > len(self.buf) - pos:  # every item takes at least a byte
                    raise _Truncated(pos + count)
                if t in _ARRAY:
                    dt, n = _ARRAY[t]
                    self._need(pos, count * n)
                    out[key] = np.frombuffer(self.buf, dtype=dt, count=count, offset=pos)
                    pos += count * n
                else:
                    items = []
                    for _ in range(count):
                        item, pos = self.cstr(pos) if t == "S" else self.obj(pos)
                        items.append(item)
                    out[key] = items
            else:
                raise ValueError(f"unknown component type '{t}' for '{key}'")
        return out, end


def _unitstr(u: Any) -> str:
    if isinstance(u, dict):
        return str(u.get("unitstr", ""))
    if u is None:
        return ""
    try:
        return str(u.get("unitstr", ""))
    except AttributeError:
        return ""


def _load(path: Path) -> dict[str, Any]:
    """The top container as a mapping ``key -> value``; data fields as dicts."""
    buf = path.read_bytes()
    magic = buf[:4]
    if magic not in (b"GWYP", b"GWYO"):
        raise fail(path, FMT, f"not a Gwyddion file (magic {magic!r}, expected GWYP or GWYO)")
    try:
        top, _ = _Parser(buf, old=magic == b"GWYO").obj(4)
    except _Truncated as exc:
        raise fail(path, FMT, f"file is truncated (needs at least {exc.args[0]} bytes, has {len(buf)})") from None
    except (ValueError, struct.error, UnicodeDecodeError) as exc:
        raise fail(path, FMT, f"corrupted file ({exc})") from None
    if top.get("__type__") != "GwyContainer":
        raise fail(path, FMT, f"top object is {top.get('__type__')!r}, not a GwyContainer")
    return top


def _fields(path: Path) -> list[tuple[str, dict[str, Any]]]:
    top = _load(path)
    out = []
    keys = [k for k in top if re.fullmatch(r"/\d+/data", k) and isinstance(top[k], dict)
            and top[k].get("__type__") == "GwyDataField"]
    for k in sorted(keys, key=lambda s: int(s.split("/")[1])):
        title = top.get(k + "/title")
        out.append((str(title) if title else f"Channel {k.split('/')[1]}", top[k]))
    return out


def gwy_channels(path: Path) -> list[str]:
    """Titles of the image channels (``/N/data``) in file order."""
    return [name for name, _ in _fields(path)]


def read_gwy(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read one channel of a ``.gwy`` (GWYP or GWYO) file."""
    fields = _fields(path)
    names = [n for n, _ in fields]
    is_len = [length_unit_m(_unitstr(f.get("si_unit_z"))) is not None for _, f in fields]
    name, f = fields[pick_channel(path, FMT, names, channel, is_len)]
    try:
        xres, yres = int(f["xres"]), int(f["yres"])
        xreal, yreal = float(f["xreal"]), float(f["yreal"])
        data = np.asarray(f["data"], dtype=np.float64)
    except KeyError as exc:
        raise fail(path, FMT, f"channel '{name}' lacks {exc.args[0]}") from None
    need_grid(path, FMT, xres, yres)
    if data.size != xres * yres:
        raise fail(path, FMT, f"channel '{name}' has {data.size} values for {xres}x{yres} pixels")
    data = data.reshape(yres, xres)
    xy_unit = _unitstr(f.get("si_unit_xy"))
    z_unit = _unitstr(f.get("si_unit_z"))
    meta = {"xy_unit": xy_unit, "z_unit": z_unit, "container": path.read_bytes()[:4].decode()}
    if length_unit_m(xy_unit) is not None:
        pixel = (yreal / yres, xreal / xres)
    elif pixel_size_m is not None:
        pixel = pixel_size_m
    else:
        raise fail(path, FMT, f"channel '{name}' has no lateral length unit ('{xy_unit}'); "
                   "give the pixel size with --pixel-size")
    if z_unit and length_unit_m(z_unit) is None:
        meta["note"] = f"channel unit is '{z_unit}', not a length"
    return make_heightfield(data, pixel, format=FMT, channel=name, source=str(path), metadata=meta)


register(
    Reader(
        name=FMT,
        suffixes=(".gwy",),
        read=read_gwy,
        sniff=lambda head: head[:4] in (b"GWYP", b"GWYO"),
        channels=gwy_channels,
        description="Gwyddion native file (GWYP and the old GWYO)",
    )
)
