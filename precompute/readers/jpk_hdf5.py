"""JPK high-speed HDF5 (``.h5-jpk``): NanoWizard / NanoRacer fast-imaging files.

Layout (JPK's "pyNSID-like" export, as AFMReader reads it): one group
``Measurement_000`` with the grid in its attributes
(``position-pattern.grid.{ilength,jlength,ulength,vlength}``: pixels and metres
along the fast X and slow Y axes) and one group per channel
(``Channel_NNN``: ``channel.fancy-name``, ``retrace``) holding an int32 dataset
of shape ``(ilength · jlength, frames)``; pixel ``k = y · ilength + x``
(``Position_Indices``).  Raw counts become metres through the channel's
``net-encoder`` scaling (the product of the encoder → volts → nominal →
calibrated chain, which the tests check against the chain itself).

Channels are named by their fancy name, with ``" (retrace)"`` for retrace
channels; append ``" #N"`` to pick frame N (1-based; default frame 1).  Rows are
kept in file order (row 0 = the first stored line, the smallest Y), as in the
JPK TIFF reader.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..heightfield import HeightField, make_heightfield
from . import Reader, register
from ._common import fail, need_grid, pick_channel

__all__ = ["read_h5jpk", "h5jpk_channels"]

_FRAME = re.compile(r"^(?P<name>.*?)\s*#(?P<frame>\d+)\s*$")


def _text(v: object) -> str:
    return v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)


def _open(path: Path):
    try:
        import h5py
    except ImportError as exc:
        raise fail(path, "h5-jpk", "reading .h5-jpk needs the h5py package, which is not installed") from exc

    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise fail(path, "h5-jpk", f"not a readable HDF5 file ({exc})") from exc


def _channels(path: Path, f) -> tuple[object, list[str], list[str]]:
    if "Measurement_000" not in f:
        raise fail(path, "h5-jpk", "no Measurement_000 group (not a JPK high-speed file)")
    m = f["Measurement_000"]
    groups = sorted(k for k in m.keys() if k.startswith("Channel_"))
    names: list[str] = []
    for g in groups:
        a = m[g].attrs
        name = _text(a.get("channel.fancy-name", g))
        if _text(a.get("retrace", "false")).lower() == "true":
            name += " (retrace)"
        names.append(name)
    return m, groups, names


def h5jpk_channels(path: Path) -> list[str]:
    """Channel names (fancy names, retrace marked)."""
    with _open(path) as f:
        return _channels(path, f)[2]


def read_h5jpk(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read one frame of one channel, heights in metres."""
    frame = 1
    if channel is not None:
        match = _FRAME.match(channel)
        if match:
            channel, frame = match.group("name"), int(match.group("frame"))
    with _open(path) as f:
        m, groups, names = _channels(path, f)
        i = pick_channel(path, "h5-jpk", names, channel)
        g = m[groups[i]]
        a = g.attrs
        unit = _text(a.get("net-encoder.scaling.unit.unit", ""))
        if unit != "m":
            raise fail(path, "h5-jpk", f"channel '{names[i]}' is in '{unit}', not a height in metres")
        datasets = [k for k in g.keys() if k != "thumbnail"]
        if not datasets:
            raise fail(path, "h5-jpk", f"channel '{names[i]}' holds no data")
        ma = m.attrs
        try:
            ni, nj = int(ma["position-pattern.grid.ilength"]), int(ma["position-pattern.grid.jlength"])
            ulen, vlen = float(ma["position-pattern.grid.ulength"]), float(ma["position-pattern.grid.vlength"])
        except KeyError as exc:
            raise fail(path, "h5-jpk", f"no scan grid in the header ({exc})") from exc
        ni, nj = need_grid(path, "h5-jpk", ni, nj)
        data = g[datasets[0]]
        if data.ndim != 2 or data.shape[0] != ni * nj:
            raise fail(path, "h5-jpk", f"data of shape {data.shape} does not fit the {ni}x{nj} grid")
        if not 1 <= frame <= data.shape[1]:
            raise fail(path, "h5-jpk", f"frame #{frame} does not exist (the file has {data.shape[1]} frames)")
        raw = np.asarray(data[:, frame - 1], dtype=np.float64)
        mult = float(a["net-encoder.scaling.multiplier"])
        off = float(a["net-encoder.scaling.offset"])
    z = (raw * mult + off).reshape(nj, ni)
    return make_heightfield(
        z,
        (vlen / nj, ulen / ni),
        format="h5-jpk",
        channel=names[i] if frame == 1 else f"{names[i]} #{frame}",
        source=str(path),
        metadata={"frames": str(data.shape[1])},
    )


register(
    Reader(
        name="h5-jpk",
        suffixes=(".h5-jpk",),
        read=read_h5jpk,
        sniff=lambda head: head.startswith(b"\x89HDF\r\n\x1a\n"),
        channels=h5jpk_channels,
        description="JPK high-speed HDF5 (.h5-jpk)",
    )
)
