"""The height-field: heights in metres on a regular grid, with its mask.

Every reader returns a :class:`HeightField`; everything after the reader works on
it.  Conventions: the array is ``(rows, cols)``, rows run along Y and columns
along X; ``pixel_size_m`` is ``(dy, dx)`` in metres, read from the file and not
assumed square; ``valid`` is ``False`` where the instrument recorded nothing
(NaN, Inf, dropout).  Heights under the mask are kept as they came (NaN) and
are only filled for the FFT, by :func:`filled`.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .errors import UserError
from .limits import check

__all__ = [
    "HeightField",
    "make_heightfield",
    "level_plane",
    "remove_line_offsets",
    "filled",
    "check_plausible_heights",
    "check_plausible_scan",
]

#: Largest height range (metres) an AFM can record; beyond it the unit is wrong.
MAX_PLAUSIBLE_RANGE_M = 1e-3
#: Largest ratio of the two pixel sizes: a file's declared scan size over a cut grid (a
#: 1 x 76 grid of a 10 µm scan) gives one absurd axis; real scans stay within 1:16.
MAX_PIXEL_ASPECT = 100.0
#: Scans larger than this many pixels are refused (an 8000² float64 pipeline
#: needs several GiB); users crop or downsample first.
MAX_PIXELS = 6000 * 6000


@dataclass(frozen=True)
class HeightField:
    """A scan: heights in metres, pixel size per axis, validity mask.

    Attributes
    ----------
    heights_m
        Heights, shape ``(rows, cols)``, float64, metres; NaN where invalid.
    pixel_size_m
        ``(dy, dx)``: metres per pixel along Y (rows) and X (columns).
    valid
        Boolean mask, ``True`` where the height was measured.
    format
        Name of the file format (``"gwy"``, ``"nanoscope"``, ...).
    channel
        Name of the channel read (``"Height"``, ``"HeightRetrace"``, ...).
    source
        Path or description of where it came from.
    metadata
        Extra facts from the file header worth showing (free-form strings).
    """

    heights_m: NDArray[np.float64]
    pixel_size_m: tuple[float, float]
    valid: NDArray[np.bool_]
    format: str = "array"
    channel: str = "Height"
    source: str = ""
    metadata: dict[str, str] = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return (int(self.heights_m.shape[0]), int(self.heights_m.shape[1]))

    @property
    def size_m(self) -> tuple[float, float]:
        """Physical extent ``(height_y, width_x)`` in metres."""
        return (self.shape[0] * self.pixel_size_m[0], self.shape[1] * self.pixel_size_m[1])

    @property
    def invalid_count(self) -> int:
        """Number of pixels without a measurement."""
        return int(self.valid.size - np.count_nonzero(self.valid))

    def content_hash(self) -> str:
        """SHA-256 of heights, mask and pixel size: the cache key of the scan (computed once)."""
        return self._content_hash

    @functools.cached_property
    def _content_hash(self) -> str:
        h = hashlib.sha256()
        # Hash the array's own buffer (no copy) unless holes must be zeroed first.
        heights = self.heights_m if self.invalid_count == 0 else np.where(self.valid, self.heights_m, 0.0)
        h.update(np.ascontiguousarray(heights, dtype=np.float64).data)
        h.update(np.packbits(self.valid).tobytes())
        h.update(np.asarray(self.shape + self.pixel_size_m, dtype=np.float64).tobytes())
        return h.hexdigest()

    def replace(self, **changes: object) -> "HeightField":
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)


def make_heightfield(
    heights: NDArray,
    pixel_size_m: tuple[float, float] | float,
    *,
    format: str = "array",
    channel: str = "Height",
    source: str = "",
    metadata: dict[str, str] | None = None,
    height_scale_m: float = 1.0,
) -> HeightField:
    """Validate an array and wrap it as a :class:`HeightField`.

    Parameters
    ----------
    heights
        2-D array of heights in the unit given by ``height_scale_m``.
    pixel_size_m
        ``(dy, dx)`` or one value for square pixels, metres.
    height_scale_m
        Metres per unit of ``heights`` (1e-9 for nanometres).

    Raises
    ------
    UserError
        Not 2-D, empty, too large, no valid pixel, bad pixel size.
    """
    name = source or format
    arr = np.asarray(heights)
    if arr.ndim != 2:
        raise UserError(f"{name}: height data must be 2-D, got shape {arr.shape}")
    if arr.size == 0 or min(arr.shape) < 1:
        raise UserError(f"{name}: the scan is empty (shape {arr.shape})")
    if arr.size > MAX_PIXELS:
        raise UserError(
            f"{name}: scan of {arr.shape[0]}x{arr.shape[1]} pixels is larger than the "
            f"{int(MAX_PIXELS**0.5)}x{int(MAX_PIXELS**0.5)} this tool processes in memory; crop or downsample it first"
        )
    if np.iscomplexobj(arr) or not np.issubdtype(arr.dtype, np.number):
        raise UserError(f"{name}: height data must be real numbers, got {arr.dtype}")
    if np.isscalar(pixel_size_m) or np.ndim(pixel_size_m) == 0:
        pixel = (float(pixel_size_m), float(pixel_size_m))  # type: ignore[arg-type]
    else:
        pixel = tuple(float(p) for p in pixel_size_m)  # type: ignore[union-attr]
    if len(pixel) != 2 or not all(np.isfinite(p) and p > 0 for p in pixel):
        shown = ", ".join(f"{p:.3g} m" for p in pixel) if len(pixel) == 2 else str(pixel_size_m)
        raise UserError(f"{name}: pixel size ({shown}) is not two positive lengths "
                        "(a scan size of zero, negative or NaN: the file is damaged)")
    for p in pixel:  # a damaged header's scan size, or a wrong unit: refused before any FFT
        check("file_pixel_size_m", p, f"{name}: pixel size")
    if not (np.isfinite(height_scale_m) and height_scale_m > 0):
        raise UserError(f"{name}: the height scale {height_scale_m} m per unit is not a positive number")
    # A damaged scale overflows some values to ±inf: they become invalid pixels, silently.
    with np.errstate(over="ignore", invalid="ignore"):
        h = arr.astype(np.float64) * float(height_scale_m)
    valid = np.isfinite(h)
    if not valid.any():
        raise UserError(f"{name}: no valid height in the scan (all NaN or Inf)")
    h = np.where(valid, h, np.nan)
    return HeightField(
        heights_m=h,
        pixel_size_m=(pixel[0], pixel[1]),
        valid=valid,
        format=format,
        channel=channel,
        source=source,
        metadata=dict(metadata or {}),
    )


def check_plausible_heights(hf: HeightField) -> None:
    """Refuse height ranges no AFM records: the unit in the file is wrong.

    An AFM's Z range is at most some tens of µm; a range above 1 mm means the
    values are not metres (nanometres or raw counts stored as metres).
    """
    rng = float(np.nanmax(hf.heights_m) - np.nanmin(hf.heights_m))  # invalid pixels are NaN
    if rng > MAX_PLAUSIBLE_RANGE_M:
        raise UserError(
            f"{hf.source or hf.format}: height range {rng:.3g} m is implausible for an AFM scan "
            "(more than 1 mm): the file's Z unit is probably nanometres or raw counts; "
            "convert it or give the unit"
        )


def check_plausible_scan(hf: HeightField) -> None:
    """What every scan must be before it is shown or built: refused by ``info`` as by ``build``.

    At least 2 rows and 2 columns (one line is a profile, or a cut file); every
    height within :data:`.limits.LIMITS` ``["file_height_m"]`` (wide: unit-less
    lists and non-height channels read as "metres" still show; a build refuses
    more, :func:`check_plausible_heights`); the two pixel sizes within
    :data:`MAX_PIXEL_ASPECT` of each other (a declared scan size divided over a
    grid that the file does not hold).
    """
    from .limits import LIMITS

    name = hf.source or hf.format
    rows, cols = hf.shape
    if rows < 2 or cols < 2:
        raise UserError(f"{name}: the scan is {rows}x{cols} pixels; a height-field needs at least 2 rows and "
                        "2 columns (a line profile, or the file is cut short)")
    top = float(np.nanmax(np.abs(hf.heights_m)))
    limit = LIMITS["file_height_m"].hi
    if not np.isfinite(top) or top > limit:
        raise UserError(f"{name}: heights up to {top:.3g} m are implausible for a scan (more than "
                        f"{limit:g} m): the file's Z scale or unit is damaged")
    dy, dx = hf.pixel_size_m
    if max(dy, dx) > MAX_PIXEL_ASPECT * min(dy, dx):
        raise UserError(f"{name}: pixel size {dy:.3g} m x {dx:.3g} m ({rows}x{cols} pixels) is inconsistent: "
                        f"one axis more than {MAX_PIXEL_ASPECT:g}x the other (the declared scan size does not "
                        "fit the grid; the file is cut or damaged)")


def _coords(shape: tuple[int, int]) -> tuple[NDArray, NDArray]:
    """Centred, unit-range pixel coordinates (y, x) for a well-conditioned fit."""
    ny, nx = shape
    y = (np.arange(ny) - (ny - 1) / 2) / max(ny, 1)
    x = (np.arange(nx) - (nx - 1) / 2) / max(nx, 1)
    return y, x


def level_plane(hf: HeightField) -> HeightField:
    """Subtract the least-squares plane through the valid pixels.

    A residual tilt of 0.05 doubles the first-order energy and a mean offset
    inflates the specular term (see DESIGN.md), so this runs by default.
    The normal equations are built from row and column sums (O(N²) adds, no
    N×3 design matrix), which keeps a 3000² scan well under a second.
    """
    y, x = _coords(hf.shape)
    complete = hf.invalid_count == 0
    # A complete scan (the common case) needs no masked copies: each full-size
    # temporary costs as much as a pass of the FFT on a 3000² scan.
    hm = hf.heights_m if complete else np.where(hf.valid, hf.heights_m, 0.0)
    if complete:
        ny, nx = hf.shape
        col_n, row_n = np.full(nx, float(ny)), np.full(ny, float(nx))
        sxy = float(y.sum() * x.sum())
    else:
        col_n = np.count_nonzero(hf.valid, axis=0).astype(np.float64)
        row_n = np.count_nonzero(hf.valid, axis=1).astype(np.float64)
        sxy = float(y @ (hf.valid @ x))
    col_h, row_h = hm.sum(axis=0), hm.sum(axis=1)
    n = col_n.sum()
    sx, sy = x @ col_n, y @ row_n
    sxx, syy = (x * x) @ col_n, (y * y) @ row_n
    a = np.array([[n, sx, sy], [sx, sxx, sxy], [sy, sxy, syy]])
    b = np.array([col_h.sum(), x @ col_h, y @ row_h])
    coef = np.linalg.lstsq(a, b, rcond=None)[0]
    plane_x, plane_y = coef[0] + coef[1] * x, coef[2] * y
    h = np.empty_like(hf.heights_m, dtype=np.float64)
    step = max(1, (1 << 18) // max(h.shape[1], 1))  # a band of rows at a time: one pass through memory
    for r0 in range(0, h.shape[0], step):
        band = np.subtract(hf.heights_m[r0:r0 + step], plane_x[None, :], out=h[r0:r0 + step])
        band -= plane_y[r0:r0 + step, None]
    if not complete:
        h[~hf.valid] = np.nan
    return hf.replace(heights_m=h)


def remove_line_offsets(hf: HeightField) -> HeightField:
    """Subtract each scan line's median (scan lines are rows, along X).

    Scan-line offsets are the commonest AFM artefact; they put a strong false
    ridge along f_x = 0 in the spectrum.
    """
    h = hf.heights_m.copy()
    for i in range(h.shape[0]):
        row_valid = hf.valid[i]
        if row_valid.any():
            h[i] -= np.median(h[i, row_valid])
    return hf.replace(heights_m=np.where(hf.valid, h, np.nan))


def filled(hf: HeightField) -> NDArray[np.float64]:
    """Heights with invalid pixels set to the mean of the valid ones.

    After levelling the mean is ~0, so the fill adds no spectral power of its
    own beyond the hole's edges.
    """
    if hf.invalid_count == 0:
        return hf.heights_m
    mean = float(np.mean(hf.heights_m[hf.valid]))
    return np.where(hf.valid, hf.heights_m, mean)
