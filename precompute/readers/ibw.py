"""Igor Pro binary wave ``.ibw`` as written by Asylum Research (MFP-3D, Cypher).

Reference: WaveMetrics Technical Note PTN003 "Igor Binary Wave format" and
Gwyddion's ``modules/file/igorfile.c``.  Parsed with :mod:`igor2`.

An Asylum image is one 3-D wave ``(x, y, channel)``: dimension 0 is the fast
scan axis X, dimension 1 the slow axis Y, dimension 2 the channels, named by
the wave's dimension labels (``HeightRetrace``, ``AmplitudeRetrace``, ...).
``sfA[0]``/``sfA[1]`` are the X/Y pixel sizes in ``dimUnits`` (metres); the
data unit is the wave's (metres for height, the same tag for every layer).

igor2 joins a label with the stale bytes after its NUL, so the 32-byte label
slots are re-read from the raw file here.  Orientation: Igor's Y axis points up
(row 0 of the transposed array is the bottom line); the array is flipped so
row 0 is the image top, as Gwyddion shows it.
"""

from __future__ import annotations

import logging
import struct
from pathlib import Path
from typing import Any

import numpy as np

from ..heightfield import HeightField, make_heightfield
from . import Reader, register
from ._common import fail, length_unit_m, need_bytes, pick_channel

__all__ = ["read_ibw", "ibw_channels"]

FMT = "ibw"


#: Byte offsets of the int32 size fields in the binary header of each Igor
#: version (PTN003): v5 wfm, formula, note, data units, 4 dim units, 4 dim
#: labels, sIndices, options 1 and 2.
_SIZE_FIELDS = {
    1: (2,),
    2: (2, 6, 10),
    3: (2, 6, 10, 14),
    5: (4, 8, 12, 16, 20, 24, 28, 32, 36, 40, 44, 48, 52, 56, 60),
}


def _check_sizes(path: Path, buf: bytes) -> None:
    """Every size the binary header declares fits in the file (before igor2 allocates it)."""
    endian = "<" if buf[0] != 0 else ">"  # Igor writes the version in the file's byte order
    (version,) = struct.unpack_from(endian + "h", buf, 0)
    if version not in _SIZE_FIELDS:
        raise fail(path, FMT, f"unknown Igor binary wave version {version} (the file is damaged)")
    sizes = [struct.unpack_from(endian + "i", buf, off)[0] for off in _SIZE_FIELDS[version]]
    if any(n < 0 for n in sizes) or sum(sizes) > len(buf):
        raise fail(path, FMT, f"the header declares {sum(sizes)} bytes of wave, note and labels "
                   f"({', '.join(map(str, sizes))}); the file has {len(buf)} (damaged or truncated)")


def _load(path: Path) -> tuple[dict[str, Any], list[str], bytes]:
    from igor2 import binarywave

    buf = path.read_bytes()
    need_bytes(path, FMT, buf, 64 + 320, "the Igor headers")
    _check_sizes(path, buf)
    log = logging.getLogger("igor2")
    level = log.level
    log.setLevel(logging.CRITICAL)  # igor2 logs kilobytes of raw bytes on a damaged wave
    try:
        wave = binarywave.load(str(path))["wave"]
    except Exception as exc:  # igor2 raises struct.error, ValueError, ... on damage
        # igor2's messages can quote kilobytes of raw data: keep the line short.
        raise fail(path, FMT, f"cannot read the Igor wave ({type(exc).__name__}: {str(exc)[:80]}); "
                   "the file is truncated or corrupted") from None
    finally:
        log.setLevel(level)
    head = wave["bin_header"]
    total = 64 + sum(int(head[k]) for k in ("wfmSize", "formulaSize", "noteSize", "dataEUnitsSize",
                                             "sIndicesSize", "optionsSize1", "optionsSize2"))
    total += int(sum(head["dimEUnitsSize"])) + int(sum(head["dimLabelsSize"]))
    need_bytes(path, FMT, buf, total, "the wave and its note")
    wh = wave["wave_header"]
    ndim = [int(n) for n in wh["nDim"]]
    names: list[str] = []
    if ndim[2] > 0:
        # Raw label slots of dimension 2: after data, formula, note, units, labels of dims 0-1.
        off = 64 + int(head["wfmSize"]) + int(head["formulaSize"]) + int(head["noteSize"])
        off += int(head["dataEUnitsSize"]) + int(sum(head["dimEUnitsSize"]))
        off += int(head["dimLabelsSize"][0]) + int(head["dimLabelsSize"][1])
        size = int(head["dimLabelsSize"][2])
        need_bytes(path, FMT, buf, off + size, "the channel labels")
        slots = [buf[off + 32 * i: off + 32 * (i + 1)] for i in range(size // 32)]
        labels = [s.split(b"\0", 1)[0].decode("latin-1") for s in slots[1:]]  # slot 0 names the dim
        names = [labels[i] if i < len(labels) and labels[i] else f"Channel {i}" for i in range(ndim[2])]
    return wave, names, buf


def _unit(wave: dict[str, Any], which: str, dim: int | None = None) -> str:
    wh = wave["wave_header"]
    if which == "data":
        ext = wave.get("data_units") or b""
        raw = ext if ext else b"".join(wh["dataUnits"])
    else:
        ext = wave.get("dimension_units") or b""
        raw = b"".join(wh["dimUnits"][dim])
        if not raw and ext:
            raw = ext if isinstance(ext, bytes) else b""
    return raw.split(b"\0", 1)[0].decode("latin-1").strip()


def ibw_channels(path: Path) -> list[str]:
    """Layer names of the image wave (its own name for a 2-D wave)."""
    wave, names, _ = _load(path)
    return names or [wave["wave_header"]["bname"].decode("latin-1") or "Height"]


def read_ibw(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read one channel of an Asylum ``.ibw`` image."""
    wave, names, _ = _load(path)
    wh = wave["wave_header"]
    data = np.asarray(wave["wData"])
    if data.ndim == 2:
        name = wh["bname"].decode("latin-1") or "Height"
        if channel is not None and channel.lower() not in (name.lower(), "height"):
            raise fail(path, FMT, f"no channel '{channel}' (channels: {name})")
        layer = data
    elif data.ndim == 3:
        i = pick_channel(path, FMT, names, channel)
        name, layer = names[i], data[:, :, i]
    else:
        raise fail(path, FMT, f"wave has shape {data.shape}, not an image")
    img = np.flipud(np.asarray(layer, dtype=np.float64).T)  # (x, y) -> rows along Y, top first
    dx, dy = float(wh["sfA"][0]), float(wh["sfA"][1])
    kx, ky = length_unit_m(_unit(wave, "dim", 0)), length_unit_m(_unit(wave, "dim", 1))
    zunit = _unit(wave, "data")
    meta = {"z_unit": zunit, "wave": wh["bname"].decode("latin-1")}
    if kx is not None and ky is not None and dx > 0 and dy > 0:
        pixel = (dy * ky, dx * kx)
    elif pixel_size_m is not None:
        pixel = pixel_size_m
    else:
        raise fail(path, FMT, "the wave has no lateral length unit; give --pixel-size")
    zk = length_unit_m(zunit)
    if zk is None:
        zk = 1.0
        meta["note"] = f"data unit '{zunit}' is not a length"
    return make_heightfield(img, pixel, format=FMT, channel=name, source=str(path),
                            metadata=meta, height_scale_m=zk)


register(
    Reader(
        name=FMT,
        suffixes=(".ibw",),
        read=read_ibw,
        channels=ibw_channels,
        description="Igor binary wave (Asylum Research)",
    )
)
