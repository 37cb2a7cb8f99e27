"""Text exports with a calibration header: Gwyddion ASCII matrix, Park XEI text.

Gwyddion "ASCII data matrix" export (reference: Gwyddion ``modules/file/
asciiexport.c``): optional ``# Channel: X``, ``# Width: 10.00 µm``,
``# Height: 10.00 µm``, ``# Value units: m`` lines, then one image row per
line, row 0 the image top (Gwyddion's order, kept).

Park Systems XEI "Export to text": ``Name : Topography_... (128x128)``,
``Image Width : 128``, ``Image Height : 128``, ``Real Width : 10.00 µm``,
``Real Height : ...``, ``Z Unit : nm``, then the matrix.  Rows are kept in
file order (row 0 = first line written).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..heightfield import HeightField, make_heightfield
from . import Reader, register
from ._common import fail, length_unit_m

__all__ = ["read_gwyddion_matrix", "read_xei_text"]


def _length(path: Path, fmt: str, text: str | None, what: str) -> float:
    m = re.match(r"\s*([-+]?[\d.]+(?:[eE][-+]?\d+)?)\s*(\S+)", text or "")
    k = length_unit_m(m.group(2)) if m else None
    if m is None or k is None:
        raise fail(path, fmt, f"cannot read {what} from '{(text or '').strip()}'")
    return float(m.group(1)) * k


def _matrix(path: Path, fmt: str, lines: list[str]) -> np.ndarray:
    rows = [ln.split() for ln in lines if ln.strip()]
    if not rows:
        raise fail(path, fmt, "no data rows after the header")
    n = len(rows[0])
    if any(len(r) != n for r in rows):
        bad = next(i for i, r in enumerate(rows) if len(r) != n)
        raise fail(path, fmt, f"data row {bad + 1} has {len(rows[bad])} values, the first has {n} "
                   "(file truncated or damaged)")
    try:
        return np.array(rows, dtype=np.float64)
    except ValueError:
        raise fail(path, fmt, "the matrix contains a non-number") from None


#: Gwyddion's export header keys (asciiexport.c writes them through gettext,
#: so they follow the UI language): English and German (as in
#: SurfaceTopography's gwyddion-export-german.txt: Kanal, Breite, Höhe).  A
#: header in any other language falls back to the order Gwyddion writes:
#: channel, width, height, value units.
_GWY_KEYS = {
    "channel": ("channel", "kanal"),
    "width": ("width", "breite"),
    "height": ("height", "höhe"),
    "value units": ("value units",),
}
_LENGTH_VALUE = re.compile(r"^\s*[-+]?[\d.]+(?:[eE][-+]?\d+)?\s*\S+\s*$")


def _gwy_header(lines: list[str]) -> tuple[dict[str, str], list[str]]:
    """Header entries under their English keys, and the data lines."""
    raw: list[tuple[str, str]] = []
    body: list[str] = []
    for ln in lines:
        if ln.startswith("#"):
            if ":" in ln:
                k, v = ln[1:].split(":", 1)
                raw.append((k.strip().lower(), v.strip()))
        else:
            body.append(ln)
    head: dict[str, str] = {}
    for k, v in raw:
        for eng, names in _GWY_KEYS.items():
            if k in names:
                head.setdefault(eng, v)
    if "width" not in head or "height" not in head:
        # Unknown language: the first two "<number> <length unit>" entries are width, height.
        lengths = [v for _, v in raw if _LENGTH_VALUE.match(v) and length_unit_m(v.split()[-1]) is not None
                   and len(v.split()) == 2]
        if len(lengths) >= 2:
            head.setdefault("width", lengths[0])
            head.setdefault("height", lengths[1])
        if raw and "channel" not in head and not _LENGTH_VALUE.match(raw[0][1]):
            head["channel"] = raw[0][1]
    return head, body


def read_gwyddion_matrix(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read a Gwyddion ASCII matrix export with its ``#`` header (any UI language)."""
    fmt = "gwyddion-txt"
    text = path.read_text(encoding="utf-8", errors="replace").splitlines()
    head, body = _gwy_header(text)
    name = head.get("channel", "Height") or "Height"
    if channel is not None and channel.lower() not in (name.lower(), "height"):
        raise fail(path, fmt, f"no channel '{channel}' (channels: {name})")
    z = _matrix(path, fmt, body)
    unit = head.get("value units", "m")
    k = length_unit_m(unit)
    meta = {"z_unit": unit}
    if k is None:
        k = 1.0
        meta["note"] = f"value unit '{unit}' is not a length"
    if "width" in head and "height" in head:
        w = _length(path, fmt, head["width"], "Width")
        h = _length(path, fmt, head["height"], "Height")
        pixel = (h / z.shape[0], w / z.shape[1])
    elif pixel_size_m is not None:
        pixel = pixel_size_m
    else:
        raise fail(path, fmt, "no '# Width:'/'# Height:' header; give --pixel-size")
    return make_heightfield(z, pixel, format=fmt, channel=name, source=str(path),
                            metadata=meta, height_scale_m=k)


def read_xei_text(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read a Park XEI text export."""
    fmt = "xei-txt"
    lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    head: dict[str, str] = {}
    start = None
    for i, ln in enumerate(lines):
        s = ln.strip()
        if not s:
            continue
        if re.match(r"^[-+]?[\d.]", s) and " : " not in s:
            start = i
            break
        if ":" in s:
            k, v = s.split(":", 1)
            head[k.strip().lower()] = v.strip()
    if start is None:
        raise fail(path, fmt, "no data matrix after the header")
    name = re.sub(r"\s*\(\d+x\d+\)\s*$", "", head.get("name", "Topography")) or "Topography"
    if channel is not None and channel.lower() not in (name.lower(), "topography", "height"):
        raise fail(path, fmt, f"no channel '{channel}' (channels: {name})")
    z = _matrix(path, fmt, lines[start:])
    try:
        nx, ny = int(head["image width"]), int(head["image height"])
    except (KeyError, ValueError):
        raise fail(path, fmt, "header lacks 'Image Width'/'Image Height'") from None
    if z.shape != (ny, nx) and z.size == nx * ny:
        z = z.reshape(ny, nx)  # XEI may write the whole image on one line
    if z.shape != (ny, nx):
        raise fail(path, fmt, f"matrix is {z.shape[0]}x{z.shape[1]}, header says {ny}x{nx} "
                   "(file truncated or damaged)")
    w = _length(path, fmt, head.get("real width"), "Real Width")
    h = _length(path, fmt, head.get("real height"), "Real Height")
    unit = head.get("z unit", "")
    k = length_unit_m(unit)
    if k is None:
        raise fail(path, fmt, f"Z Unit '{unit}' is not a length")
    return make_heightfield(z, (h / ny, w / nx), format=fmt, channel=name, source=str(path),
                            metadata={"z_unit": unit}, height_scale_m=k)


def _sniff_gwy_txt(head: bytes) -> bool:
    if head.startswith(b"# Channel:") or (head.startswith(b"#") and b"# Width:" in head[:1024]):
        return True
    if not head.startswith(b"#"):
        return False
    # A localised header: two or more "# Key: <number> <length unit>" lines up front.
    lines = head[:1024].decode("utf-8", errors="replace").splitlines()[:8]
    n = 0
    for ln in lines:
        if ln.startswith("#") and ":" in ln:
            v = ln.split(":", 1)[1].strip()
            if _LENGTH_VALUE.match(v) and len(v.split()) == 2 and length_unit_m(v.split()[-1]) is not None:
                n += 1
    return n >= 2


def _sniff_xei(head: bytes) -> bool:
    return b"Image Width :" in head[:2048] and b"Real Width :" in head[:2048]


register(
    Reader(
        name="gwyddion-txt",
        suffixes=(),
        read=read_gwyddion_matrix,
        sniff=_sniff_gwy_txt,
        description="Gwyddion ASCII matrix export with # Width/# Height header",
    )
)
register(
    Reader(
        name="xei-txt",
        suffixes=(),
        read=read_xei_text,
        sniff=_sniff_xei,
        description="Park Systems XEI text export",
    )
)
