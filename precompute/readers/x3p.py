"""ISO 25178-72 / ISO 5436-2 XML ``.x3p`` surface files.

Reference: ISO 5436-2 (the openGPS XML schema ``ISO5436_2_XML.xsd``) and
Gwyddion ``modules/file/x3p.c``.  An x3p file is a ZIP archive holding
``main.xml`` (``Record1/Axes/CX|CY|CZ`` with ``AxisType``, ``DataType``
``I``/``L``/``F``/``D`` = int16/int32/float32/float64, ``Increment`` and
``Offset`` in metres; ``Record3/MatrixDimension/SizeX|SizeY|SizeZ`` and
``Record3/DataLink/PointDataLink``, the binary matrix, little-endian, X
fastest).  Heights are ``raw * Increment + Offset`` of CZ in metres; NaN
(float data) marks a missing point.  Some writers (x3ptools) put
``main.xml`` in a folder inside the archive: paths are taken relative to it.

Rows are kept in file order (row 0 = the first Y line stored).
"""

from __future__ import annotations

import posixpath
import xml.etree.ElementTree as ET
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..heightfield import HeightField, make_heightfield
from . import Reader, register
from ._common import fail, need_grid

__all__ = ["read_x3p"]

FMT = "x3p"
_DTYPES = {"I": "<i2", "L": "<i4", "F": "<f4", "D": "<f8"}
#: The archive's matrix may not exceed this many bytes (a 16k x 16k float64 scan).
MAX_DATA_BYTES = 16384 * 16384 * 8
#: main.xml is a few kB; a member that unpacks to more is damaged.
MAX_XML_BYTES = 16 * 1024**2


def _strip(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _find(node: ET.Element, path: str) -> ET.Element | None:
    """Namespace-agnostic ``find`` along a slash path."""
    for part in path.split("/"):
        nxt = None
        for child in node:
            if _strip(child.tag) == part:
                nxt = child
                break
        if nxt is None:
            return None
        node = nxt
    return node


def _text(path: Path, root: ET.Element, where: str, default: str | None = None) -> str:
    el = _find(root, where)
    if el is None or el.text is None or not el.text.strip():
        if default is not None:
            return default
        raise fail(path, FMT, f"main.xml lacks {where}")
    return el.text.strip()


def _float(path: Path, root: ET.Element, where: str, default: float | None = None) -> float:
    s = _text(path, root, where, None if default is None else "")
    if s == "" and default is not None:
        return default
    try:
        return float(s)
    except ValueError:
        raise fail(path, FMT, f"{where} is not a number: '{s}'") from None


def read_x3p(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read the surface of an ``.x3p`` file."""
    try:
        return _read(path, channel)
    except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError) as exc:
        # A damaged archive (bad CRC, cut member, unknown compression): one line.
        raise fail(path, FMT, f"not a valid x3p (ZIP) archive ({exc})") from None


def _read(path: Path, channel: str | None) -> HeightField:
    zf = zipfile.ZipFile(path)
    with zf:
        mains = sorted((n for n in zf.namelist() if posixpath.basename(n) == "main.xml" and "__MACOSX" not in n),
                       key=len)
        if not mains:
            raise fail(path, FMT, "the archive has no main.xml")
        base = posixpath.dirname(mains[0])
        if zf.getinfo(mains[0]).file_size > MAX_XML_BYTES:  # zipfile reads no more than it declares
            raise fail(path, FMT, f"main.xml unpacks to {zf.getinfo(mains[0]).file_size} bytes (damaged or a zip bomb)")
        try:
            root = ET.fromstring(zf.read(mains[0]))
        except ET.ParseError as exc:
            raise fail(path, FMT, f"main.xml is not valid XML ({exc})") from None
        feature = _text(path, root, "Record1/FeatureType", "SUR")
        if feature.upper() != "SUR":
            raise fail(path, FMT, f"feature type '{feature}' is not an areal surface (SUR)")
        if channel is not None and channel.lower() not in ("height", "z", "surface"):
            raise fail(path, FMT, f"no channel '{channel}' (channels: Height)")
        nx = int(_float(path, root, "Record3/MatrixDimension/SizeX"))
        ny = int(_float(path, root, "Record3/MatrixDimension/SizeY"))
        nz = int(_float(path, root, "Record3/MatrixDimension/SizeZ", 1.0))
        if nx < 1 or ny < 1 or nz != 1:
            raise fail(path, FMT, f"matrix {nx}x{ny}x{nz} is not one 2-D layer")
        nx, ny = need_grid(path, FMT, nx, ny)  # before the data member is unpacked
        for ax in ("CX", "CY"):
            kind = _text(path, root, f"Record1/Axes/{ax}/AxisType", "I")
            if kind.upper() != "I":
                raise fail(path, FMT, f"axis {ax} is '{kind}', not incremental: point clouds are not supported")
        dx = _float(path, root, "Record1/Axes/CX/Increment")
        dy = _float(path, root, "Record1/Axes/CY/Increment")
        ztype = _text(path, root, "Record1/Axes/CZ/DataType").upper()
        if ztype not in _DTYPES:
            raise fail(path, FMT, f"unknown CZ data type '{ztype}' (expected I, L, F or D)")
        zinc = _float(path, root, "Record1/Axes/CZ/Increment", 1.0)
        zoff = _float(path, root, "Record1/Axes/CZ/Offset", 0.0)
        link = _text(path, root, "Record3/DataLink/PointDataLink", "")
        if not link:
            raise fail(path, FMT, "main.xml has no PointDataLink (inline XML data is not supported)")
        member = posixpath.normpath(posixpath.join(base, link))
        try:
            info = zf.getinfo(member)
        except KeyError:
            raise fail(path, FMT, f"the archive lacks the data file '{member}'") from None
        dtype = np.dtype(_DTYPES[ztype])
        need = nx * ny * dtype.itemsize
        if info.file_size != need or need > MAX_DATA_BYTES:
            raise fail(path, FMT, f"data file '{member}' has {info.file_size} bytes, "
                       f"{nx}x{ny} {ztype} values need {need} (file truncated or damaged)")
        raw = np.frombuffer(zf.read(member), dtype=dtype).reshape(ny, nx)
    z = raw.astype(np.float64) * zinc + zoff
    meta = {"z_unit": "m", "z_data_type": ztype}
    inst = _find(root, "Record2/Instrument")
    if inst is not None:
        meta["instrument"] = " ".join(
            (_find(inst, k).text or "").strip() for k in ("Manufacturer", "Model") if _find(inst, k) is not None
        )
    return make_heightfield(z, (dy, dx), format=FMT, channel="Height", source=str(path), metadata=meta)


register(
    Reader(
        name=FMT,
        suffixes=(".x3p",),
        read=read_x3p,
        description="ISO 25178 / ISO 5436-2 XML surface (.x3p)",
    )
)
