"""Agilent / Molecular Imaging PicoView ``.mi`` images.

Reference: Gwyddion ``modules/file/mifile.c``.  The header is lines of a
14-character key followed by its value (``xPixels``, ``yPixels``, ``xLength``
and ``yLength`` in metres, ...), then one block per buffer (``bufferLabel``,
``direction``, ``bufferRange``, ``bufferUnit``), then ``data BINARY``
(int16), ``data BINARY_32`` (int32) or ``data ASCII``, followed by the
buffers one after another, little-endian.  Values are
``raw / 2**(bits-1) * bufferRange`` in ``bufferUnit`` (ASCII values are taken
as already scaled to the same full range of 2**15; no ASCII sample was at
hand).  Channel names are ``"<bufferLabel> (<direction>)"``.  Rows are kept in
file order.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..heightfield import HeightField, make_heightfield
from . import Reader, register
from ._common import fail, length_unit_m, need_bytes, need_grid, pick_channel

__all__ = ["read_mi", "mi_channels"]

FMT = "mi"


def _parse(path: Path) -> tuple[bytes, dict[str, str], list[dict[str, str]], str, int]:
    buf = path.read_bytes()
    head: dict[str, str] = {}
    buffers: list[dict[str, str]] = []
    pos = 0
    while True:
        nl = buf.find(b"\n", pos)
        if nl < 0:
            raise fail(path, FMT, "file is truncated: no 'data' line ends the header")
        line = buf[pos:nl].decode("latin-1").rstrip("\r")
        pos = nl + 1
        key, value = line[:14].strip(), line[14:].strip()
        if key == "data":
            return buf, head, buffers, value.upper(), pos
        if key == "bufferLabel":
            buffers.append({"bufferLabel": value})
        elif buffers and key in ("direction", "bufferRange", "bufferUnit", "trace", "filter"):
            buffers[-1][key] = value
        else:
            head.setdefault(key, value)


def _names(buffers: list[dict[str, str]]) -> list[str]:
    return [f"{b['bufferLabel']} ({b.get('direction', 'Trace')})" for b in buffers]


def mi_channels(path: Path) -> list[str]:
    """Buffer names in file order."""
    return _names(_parse(path)[2])


def read_mi(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read one buffer of a PicoView image."""
    buf, head, buffers, kind, pos = _parse(path)
    if head.get("fileType", "Image").lower() != "image":
        raise fail(path, FMT, f"fileType '{head.get('fileType')}' is not an image (spectroscopy?)")
    names = _names(buffers)
    i = pick_channel(path, FMT, names, channel)
    try:
        nx, ny = int(head["xPixels"]), int(head["yPixels"])
        xlen, ylen = float(head["xLength"]), float(head["yLength"])
        rng = float(buffers[i]["bufferRange"])
    except (KeyError, ValueError) as exc:
        raise fail(path, FMT, f"header lacks a valid {exc}") from None
    nx, ny = need_grid(path, FMT, nx, ny)
    n = nx * ny
    if kind in ("BINARY", "BINARY_32"):
        bits = 32 if kind == "BINARY_32" else 16
        # Check the whole data block, not just this buffer: a cut file is damaged.
        need_bytes(path, FMT, buf, pos + len(buffers) * n * bits // 8, f"{len(buffers)} buffers")
        start = pos + i * n * bits // 8
        need_bytes(path, FMT, buf, start + n * bits // 8, f"buffer '{names[i]}'")
        raw = np.frombuffer(buf, dtype=f"<i{bits // 8}", count=n, offset=start).astype(np.float64)
    elif kind == "ASCII":
        bits = 16
        try:
            values = np.array(buf[pos:].split(), dtype=np.float64)
        except ValueError:
            raise fail(path, FMT, "ASCII data contain a non-number") from None
        if values.size < (i + 1) * n:
            raise fail(path, FMT, f"file is truncated: {values.size} ASCII values, need {(i + 1) * n}")
        raw = values[i * n:(i + 1) * n]
    else:
        raise fail(path, FMT, f"unknown data encoding '{kind}'")
    unit = buffers[i].get("bufferUnit", "")
    k = length_unit_m(unit)
    meta = {"z_unit": unit, "encoding": kind}
    if k is None:
        k = 1.0
        meta["note"] = f"buffer unit '{unit}' is not a length"
    z = raw.reshape(ny, nx) * (rng / 2.0 ** (bits - 1) * k)
    return make_heightfield(z, (ylen / ny, xlen / nx), format=FMT, channel=names[i],
                            source=str(path), metadata=meta)


register(
    Reader(
        name=FMT,
        suffixes=(".mi",),
        read=read_mi,
        sniff=lambda head: head.startswith(b"fileType      Image"),
        channels=mi_channels,
        description="PicoView .mi image",
    )
)
