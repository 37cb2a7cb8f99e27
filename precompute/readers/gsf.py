"""Gwyddion Simple Field ``.gsf``.

Reference: Gwyddion user guide, "Gwyddion Simple Field"
(http://gwyddion.net/documentation/user-guide-en/gsf.html): the line
``Gwyddion Simple Field 1.0``, then ``Key = Value`` lines (XRes, YRes
mandatory; XReal, YReal, XYUnits, ZUnits, Title optional), then 1-4 NUL bytes
padding the header to a multiple of 4, then XRes*YRes little-endian float32
values, row by row, row 0 the image top (no flip).  Values are in base units
(``ZUnits``, metres for heights).  Without a length ``XYUnits`` the pixel size
must be given.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..heightfield import HeightField, make_heightfield
from . import Reader, register
from ._common import fail, length_unit_m, need_bytes

__all__ = ["read_gsf"]

FMT = "gsf"
MAGIC = b"Gwyddion Simple Field 1.0\n"


def _header(path: Path, buf: bytes) -> tuple[dict[str, str], int]:
    if not buf.startswith(MAGIC):
        raise fail(path, FMT, "missing the 'Gwyddion Simple Field 1.0' line")
    nul = buf.find(b"\0")
    if nul < 0:
        raise fail(path, FMT, "file is truncated: no end of header (NUL padding)")
    text = buf[len(MAGIC):nul].decode("utf-8", "replace")
    head: dict[str, str] = {}
    for line in text.splitlines():
        if "=" in line:
            k, v = line.split("=", 1)
            head[k.strip()] = v.strip()
    start = (nul // 4 + 1) * 4  # padding brings the header to a multiple of 4
    return head, start


def read_gsf(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read a ``.gsf`` file (one channel)."""
    buf = path.read_bytes()
    head, start = _header(path, buf)
    title = head.get("Title", "Topography") or "Topography"
    if channel is not None and channel.lower() not in (title.lower(), "topography", "height"):
        raise fail(path, FMT, f"no channel '{channel}' (channels: {title})")
    try:
        nx, ny = int(head["XRes"]), int(head["YRes"])
        xreal = float(head.get("XReal", nx))
        yreal = float(head.get("YReal", ny))
    except (KeyError, ValueError) as exc:
        raise fail(path, FMT, f"bad or missing header field {exc}") from None
    if nx <= 0 or ny <= 0:
        raise fail(path, FMT, f"bad size {nx}x{ny}")
    need_bytes(path, FMT, buf, start + 4 * nx * ny, f"{nx}x{ny} float32 values")
    data = np.frombuffer(buf, dtype="<f4", count=nx * ny, offset=start).reshape(ny, nx)
    xy = head.get("XYUnits", "")
    z = head.get("ZUnits", "")
    if length_unit_m(xy) is not None:
        k = length_unit_m(xy)
        pixel = (yreal * k / ny, xreal * k / nx)
    elif pixel_size_m is not None:
        pixel = pixel_size_m
    else:
        raise fail(path, FMT, f"no lateral length unit (XYUnits = '{xy}'); give --pixel-size")
    zscale = length_unit_m(z) if z else 1.0
    return make_heightfield(
        data, pixel, format=FMT, channel=title, source=str(path),
        metadata={"xy_unit": xy, "z_unit": z}, height_scale_m=zscale or 1.0,
    )


register(
    Reader(
        name=FMT,
        suffixes=(".gsf",),
        read=read_gsf,
        sniff=lambda head: head.startswith(b"Gwyddion Simple Field"),
        channels=lambda p: [read_gsf(p).channel],
        description="Gwyddion Simple Field",
    )
)
