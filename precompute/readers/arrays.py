"""Plain arrays without calibration: ``.npy``, whitespace text, uncalibrated TIFF.

These carry no pixel size, so ``pixel_size_m`` is required; heights are taken
as metres unless ``height_unit`` is given through the ``.npy`` side-car-free API
(:func:`read_array`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import UserError
from ..heightfield import HeightField, make_heightfield
from . import Reader, register

__all__ = ["read_npy", "read_text_array"]


def _need_pixel(path: Path, pixel_size_m: object) -> tuple[float, float] | float:
    if pixel_size_m is None:
        raise UserError(
            f"{path.name}: a plain array has no pixel size; give it with --pixel-size (e.g. 5nm)"
        )
    return pixel_size_m  # type: ignore[return-value]


def read_npy(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read a 2-D ``.npy`` array of heights in metres."""
    pixel = _need_pixel(path, pixel_size_m)
    try:
        with open(path, "rb") as f:
            magic = f.read(6)
    except OSError as exc:
        raise UserError(f"{path.name}: cannot read ({exc.strerror or exc})") from exc
    if magic != b"\x93NUMPY":  # numpy would take it for a pickle and talk of allow_pickle
        raise UserError(f"{path.name}: not a .npy array (no NumPy header); save heights with numpy.save")
    try:
        arr = np.load(path, allow_pickle=False, mmap_mode="r")  # size checked before reading it all
    except (ValueError, OSError, EOFError) as exc:
        why = "it holds Python objects, not numbers" if "object" in str(exc).lower() else str(exc)
        raise UserError(f"{path.name}: not a valid .npy array ({why})") from exc
    return make_heightfield(arr, pixel, format="npy", channel=channel or "Height", source=str(path))


def read_text_array(path: Path, channel: str | None = None, pixel_size_m=None) -> HeightField:
    """Read a whitespace- or comma-separated matrix of heights in metres."""
    pixel = _need_pixel(path, pixel_size_m)
    try:
        arr = np.loadtxt(path, comments="#", delimiter=None, ndmin=2)
    except ValueError:
        try:
            arr = np.loadtxt(path, comments="#", delimiter=",", ndmin=2)
        except ValueError as exc:
            raise UserError(f"{path.name}: not a numeric matrix ({exc})") from exc
    return make_heightfield(arr, pixel, format="text", channel=channel or "Height", source=str(path))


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
        suffixes=(".txt", ".csv", ".asc", ".dat"),
        read=read_text_array,
        description="Text matrix (heights in metres; needs --pixel-size)",
    )
)
