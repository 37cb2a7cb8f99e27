"""Plain arrays without calibration: ``.npy``, whitespace text, uncalibrated TIFF.

These carry no pixel size, so ``pixel_size_m`` is required (except for an
``x y z`` point list on a regular grid, whose coordinates give it); heights are taken
as metres unless ``height_unit`` is given through the ``.npy`` side-car-free API
(:func:`read_array`).
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..heightfield import HeightField, make_heightfield
from ..limits import check_grid
from . import Reader, register

__all__ = ["read_npy", "read_text_array"]


def _need_pixel(path: Path, pixel_size_m: object) -> tuple[float, float] | float:
    if pixel_size_m is None:
        raise UserError(
            f"{path.name}: a plain array has no pixel size; give it with --pixel-size (e.g. 5nm)"
        )
    return pixel_size_m  # type: ignore[return-value]


def _npy_layout(path: Path) -> tuple[np.dtype, tuple[int, ...], bool, int]:
    """dtype, shape, Fortran order and data offset of a ``.npy``, checked against the file size."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        try:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(f, max_header_size=10000)
            elif version in ((2, 0), (3, 0)):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(f, max_header_size=10000)
            else:
                raise ValueError(f"unsupported .npy version {version}")
        except (ValueError, SyntaxError, EOFError, OSError, TypeError, struct.error) as exc:
            text = " ".join(str(exc).split())[:100]
            raise UserError(f"{path.name}: not a valid .npy array (header: {text})") from None
        offset = f.tell()
    if dtype.hasobject or dtype.fields is not None or dtype.subdtype is not None:
        raise UserError(f"{path.name}: .npy holds Python objects or records ({dtype}), not heights; "
                        "refused (no pickle is ever loaded)")
    if any(int(n) < 0 for n in shape):
        raise UserError(f"{path.name}: .npy header declares the negative shape {shape} (the file is damaged)")
    count = math.prod(int(n) for n in shape)
    if count * dtype.itemsize > size - offset:
        raise UserError(
            f"{path.name}: file is truncated: shape {shape} of {dtype} needs {count * dtype.itemsize} bytes "
            f"after the header, the file has {size - offset}"
        )
    return dtype, tuple(int(n) for n in shape), bool(fortran), offset


def read_npy(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read a 2-D ``.npy`` array of heights in metres.

    The header is checked against the file size before anything is mapped;
    object (pickle) arrays are refused, never loaded.
    """
    pixel = _need_pixel(path, pixel_size_m)
    try:
        with open(path, "rb") as f:
            magic = f.read(6)
    except OSError as exc:
        raise UserError(f"{path.name}: cannot read ({exc.strerror or exc})") from exc
    if magic != b"\x93NUMPY":  # numpy would take it for a pickle and talk of allow_pickle
        raise UserError(f"{path.name}: not a .npy array (no NumPy header); save heights with numpy.save")
    dtype, shape, fortran, offset = _npy_layout(path)
    if len(shape) != 2:
        raise UserError(f"{path.name}: height data must be 2-D, got shape {shape}")
    check_grid(f"{path.name}: npy", shape[1], shape[0])
    if not np.issubdtype(dtype, np.number) or np.issubdtype(dtype, np.complexfloating):
        raise UserError(f"{path.name}: height data must be real numbers, got {dtype}")
    arr = np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=shape, order="F" if fortran else "C")
    return make_heightfield(arr, pixel, format="npy", channel=channel or "Height", source=str(path))


def read_text_array(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read a whitespace- or comma-separated matrix of heights in metres.

    Three columns of more than three rows are an ``x y z`` point list (metres):
    gridded when the points fill a regular grid (any order; NaN heights become
    invalid pixels), else refused.  One or two columns, or one row, are a line
    profile and are refused: this tool needs a 2-D scan.
    """
    try:
        arr = np.loadtxt(path, comments="#", delimiter=None, ndmin=2)
    except ValueError:
        try:
            arr = np.loadtxt(path, comments="#", delimiter=",", ndmin=2)
        except ValueError as exc:
            raise UserError(f"{path.name}: not a numeric matrix ({exc})") from exc
    rows, cols = arr.shape
    if cols <= 2 or rows == 1:
        raise UserError(f"{path.name}: a line profile, not a 2-D scan ({rows} rows x {cols} columns)")
    if cols == 3 and rows > 3:
        z, pixel = _grid_xyz(path, arr)
        return make_heightfield(z, pixel, format="xyz", channel=channel or "Height", source=str(path))
    pixel = _need_pixel(path, pixel_size_m)
    return make_heightfield(arr, pixel, format="text", channel=channel or "Height", source=str(path))


def _grid_xyz(path: Path, arr: np.ndarray) -> tuple[np.ndarray, tuple[float, float]]:
    """Grid an ``x y z`` list that fills a regular grid; (z[rows=y, cols=x], (dy, dx))."""
    x, y, z = arr[:, 0], arr[:, 1], arr[:, 2]
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise UserError(f"{path.name}: an x y z point list with non-finite coordinates")
    xs, ix = np.unique(x, return_inverse=True)
    ys, iy = np.unique(y, return_inverse=True)

    def step(u: np.ndarray, what: str) -> float:
        if len(u) < 2:
            raise UserError(f"{path.name}: an x y z point list with a single {what}: a line profile, not a 2-D scan")
        d = np.diff(u)
        if not np.allclose(d, d[0], rtol=1e-6, atol=0):
            raise UserError(f"{path.name}: an x y z point list whose {what} values are not evenly spaced; "
                            "resample it onto a regular grid first")
        return float(d[0])

    dx, dy = step(xs, "x"), step(ys, "y")
    if len(xs) * len(ys) != len(z) or len(np.unique(iy * len(xs) + ix)) != len(z):
        raise UserError(f"{path.name}: an x y z point list that does not fill a regular "
                        f"{len(xs)}x{len(ys)} grid ({len(z)} points); resample it first")
    grid = np.full((len(ys), len(xs)), np.nan)
    grid[iy, ix] = z
    return grid, (dy, dx)


register(
    Reader(
        name="npy",
        suffixes=(".npy",),
        read=read_npy,
        sniff=lambda head: head.startswith(b"\x93NUMPY"),
        description="NumPy array (heights in metres; needs --pixel-size)",
    )
)
register(
    Reader(
        name="text",
        suffixes=(".txt", ".csv", ".asc", ".dat", ".xyz"),
        read=read_text_array,
        description="Text matrix (heights in metres; needs --pixel-size)",
    )
)
