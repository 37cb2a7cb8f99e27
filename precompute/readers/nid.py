"""Nanosurf easyScan / Mobile S ``.nid`` files.

Reference: Gwyddion ``modules/file/nanosurf-nid.c``.  An INI-like text header
(``[DataSet]`` lists groups ``Gr<g>-Ch<c>=DataSet-<g>:<c>``; each
``[DataSet-g:c]`` gives ``Points``, ``Lines``, ``Dim0Range``/``Dim1Range``
(X/Y extent, ``Dim0Unit``), ``Dim2Name``, ``Dim2Min``, ``Dim2Range``,
``Dim2Unit``, ``SaveBits``, ``SaveSign``), then ``#!`` and the binary images
in that group/channel order, little-endian.

Values: a signed ``b``-bit integer maps linearly onto
``[Dim2Min, Dim2Min + Dim2Range]``: ``z = Dim2Min + (raw + 2**(b-1)) / 2**b *
Dim2Range``.  Channel names are ``"<Dim2Name> (<Frame>)"``, e.g.
``Z-Axis (Scan forward)``.  Rows are kept in file order.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..heightfield import HeightField, make_heightfield
from . import Reader, register
from ._common import fail, length_unit_m, need_bytes, need_grid, pick_channel

__all__ = ["read_nid", "nid_channels"]

FMT = "nid"


def _parse(path: Path) -> tuple[bytes, int, list[tuple[str, dict[str, str]]]]:
    buf = path.read_bytes()
    end = buf.find(b"#!")
    if end < 0:
        raise fail(path, FMT, "file is truncated: no '#!' end of header")
    sections: dict[str, dict[str, str]] = {}
    cur: dict[str, str] | None = None
    for line in buf[:end].decode("latin-1").splitlines():
        line = line.strip()
        if line.startswith("[") and line.endswith("]"):
            cur = sections.setdefault(line[1:-1], {})
        elif "=" in line and cur is not None:
            k, v = line.split("=", 1)
            cur[k.strip()] = v.strip()
    ds = sections.get("DataSet")
    if ds is None:
        raise fail(path, FMT, "no [DataSet] section")
    images: list[tuple[str, dict[str, str]]] = []
    # Walk the Gr<g>-Ch<c> entries the header has, not range(GroupCount): a
    # damaged count (4e9) must not drive a loop.
    groups = _count(path, ds, "GroupCount")
    refs = sorted((int(m.group(1)), int(m.group(2)), v) for k, v in ds.items()
                  if (m := re.fullmatch(r"Gr(\d+)-Ch(\d+)", k)))
    for g, c, ref in refs:
        if g < groups and c < _count(path, ds, f"Gr{g}-Count") and ref in sections:
            s = sections[ref]
            images.append((f"{s.get('Dim2Name', ref)} ({s.get('Frame', ds.get(f'Gr{g}-Name', g))})", s))
    return buf, end + 2, images


def _count(path: Path, ds: dict[str, str], key: str) -> int:
    try:
        return int(ds.get(key, 0))
    except ValueError:
        raise fail(path, FMT, f"'{key}={ds.get(key)}' is not a whole number") from None


def nid_channels(path: Path) -> list[str]:
    """Channel names in file order."""
    return [n for n, _ in _parse(path)[2]]


def _f(path: Path, s: dict[str, str], key: str) -> float:
    try:
        return float(re.match(r"\s*[-+]?[\d.]+(?:[eE][-+]?\d+)?", s[key]).group(0))  # type: ignore[union-attr]
    except (KeyError, AttributeError, ValueError):
        raise fail(path, FMT, f"data set lacks '{key}'") from None


def read_nid(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read one channel of a ``.nid`` file."""
    buf, pos, images = _parse(path)
    names = [n for n, _ in images]
    idx = pick_channel(path, FMT, names, channel)
    # Check the whole data block, not just this channel: a cut file is damaged.
    for _, s in images:
        need_grid(path, FMT, _f(path, s, "Points"), _f(path, s, "Lines"))
    total = sum(int(_f(path, s, "Points")) * int(_f(path, s, "Lines"))
                * (int(_f(path, s, "SaveBits")) if "SaveBits" in s else 32) // 8 for _, s in images)
    need_bytes(path, FMT, buf, pos + total, f"{len(images)} images")
    for i, (name, s) in enumerate(images):
        nx, ny = int(_f(path, s, "Points")), int(_f(path, s, "Lines"))
        bits = int(_f(path, s, "SaveBits")) if "SaveBits" in s else 32
        if bits not in (16, 32):
            raise fail(path, FMT, f"unsupported SaveBits={bits}")
        nbytes = nx * ny * bits // 8
        if i == idx:
            need_bytes(path, FMT, buf, pos + nbytes, f"channel '{name}'")
            signed = s.get("SaveSign", "Signed").lower() == "signed"
            dt = ("<i" if signed else "<u") + str(bits // 8)
            raw = np.frombuffer(buf, dtype=dt, count=nx * ny, offset=pos).astype(np.float64)
            zmin, zrange = _f(path, s, "Dim2Min"), _f(path, s, "Dim2Range")
            shift = 2.0 ** (bits - 1) if signed else 0.0
            z = zmin + (raw + shift) / 2.0 ** bits * zrange
            unit = s.get("Dim2Unit", "")
            k = length_unit_m(unit)
            meta = {"z_unit": unit}
            if k is None:
                k = 1.0
                meta["note"] = f"channel unit '{unit}' is not a length"
            kx = length_unit_m(s.get("Dim0Unit", "m")) or 1.0
            ky = length_unit_m(s.get("Dim1Unit", "m")) or 1.0
            dx = _f(path, s, "Dim0Range") * kx / nx
            dy = _f(path, s, "Dim1Range") * ky / ny
            return make_heightfield((z * k).reshape(ny, nx), (dy, dx), format=FMT,
                                    channel=name, source=str(path), metadata=meta)
        pos += nbytes
    raise fail(path, FMT, "no image data")  # pragma: no cover


register(
    Reader(
        name=FMT,
        suffixes=(".nid",),
        read=read_nid,
        sniff=lambda head: head.startswith(b"[DataSet]"),
        channels=nid_channels,
        description="Nanosurf .nid",
    )
)
