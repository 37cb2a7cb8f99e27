# SPDX-License-Identifier: GPL-3.0-or-later
"""Panel previews: the height map, the filtered spectrum and a BRDF slice.

Draw only: :func:`draw_scan` and :func:`draw_tables` turn what they are given
into images; what to show and when is :mod:`.state`'s business.  The images
live in a ``bpy.utils.previews`` collection (no datablocks in the user's
file).  The array → RGB conversions (:func:`height_rgb`, :func:`spectrum_rgb`)
are display only and pure NumPy; the BRDF slice is
:func:`~..precompute.slices.slice_image`, tone map included.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "PREVIEW_PX",
    "height_rgb",
    "spectrum_rgb",
    "icon_id",
    "set_image",
    "draw_scan",
    "draw_tables",
    "clear",
    "register",
    "unregister",
]

#: Side of every preview image, pixels.
PREVIEW_PX = 128

_collection = None  # bpy.utils.previews.ImagePreviewCollection while registered
#: Last preview arrays by name (also what tests inspect without a UI).
IMAGES: dict[str, NDArray[np.float32]] = {}


def _block_reduce(a: NDArray, size: int, how: str = "mean") -> NDArray[np.float64]:
    """Shrink a 2-D array to at most ``size`` per side by block mean or max."""
    a = np.asarray(a, dtype=np.float64)
    step = max(1, int(np.ceil(max(a.shape) / size)))
    ny, nx = (a.shape[0] // step) * step, (a.shape[1] // step) * step
    if step == 1:
        return a
    b = a[:ny, :nx].reshape(ny // step, step, nx // step, step)
    return b.max(axis=(1, 3)) if how == "max" else b.mean(axis=(1, 3))


def height_rgb(heights_m: NDArray, size: int = PREVIEW_PX) -> NDArray[np.float32]:
    """Grey height map, 1–99 % range stretched, NaN shown as dark red; row 0 at the top."""
    h = _block_reduce(np.nan_to_num(heights_m, nan=np.nan), size)
    finite = np.isfinite(h)
    if finite.any():
        lo, hi = np.percentile(h[finite], [1.0, 99.0])
        g = np.clip((h - lo) / (hi - lo if hi > lo else 1.0), 0.0, 1.0)
    else:
        g = np.zeros_like(h)
    rgb = np.repeat(np.where(finite, g, 0.0)[..., None], 3, axis=2)
    rgb[~finite] = (0.4, 0.0, 0.0)
    return rgb.astype(np.float32)


def spectrum_rgb(spectrum: NDArray, size: int = PREVIEW_PX, decades: float = 4.0) -> NDArray[np.float32]:
    """Log-scaled spectrum T(f) over ``decades`` below its maximum, a warm colour ramp.

    Row ``i`` runs along f_y upwards (Blender image rows are bottom-to-top).
    """
    s = _block_reduce(np.maximum(np.asarray(spectrum, dtype=np.float64), 0.0), size, how="max")
    peak = float(s.max()) if s.size else 0.0
    if peak <= 0:
        return np.zeros(s.shape + (3,), dtype=np.float32)
    v = np.clip(1.0 + np.log10(np.maximum(s, peak * 10.0**-decades) / peak) / decades, 0.0, 1.0)
    v[s <= 0] = 0.0
    rgb = np.stack([np.clip(v * 1.6, 0, 1), np.clip(v * 1.6 - 0.5, 0, 1), np.clip(v * 2.0 - 1.2, 0, 1)], axis=2)
    return rgb[::-1].astype(np.float32)  # flipped back by set_image: f_y up on screen


def set_image(name: str, rgb: NDArray) -> int:
    """Store an ``(H, W, 3)`` image (row 0 at the top) as preview ``name``; return its icon id."""
    rgb = np.asarray(rgb, dtype=np.float32)
    IMAGES[name] = rgb
    if _collection is None:
        return 0
    h, w = rgb.shape[:2]
    rgba = np.concatenate([rgb[::-1], np.ones((h, w, 1), np.float32)], axis=2)
    prev = _collection.get(name) or _collection.new(name)
    prev.image_size = (w, h)
    prev.image_pixels_float.foreach_set(rgba.ravel())
    return int(prev.icon_id)


def icon_id(name: str) -> int:
    """Icon id of preview ``name`` (0 when there is none)."""
    if _collection is None or name not in _collection:
        return 0
    return int(_collection[name].icon_id)


def clear(*names: str) -> None:
    """Forget previews (all when no name is given)."""
    for name in names or tuple(IMAGES):
        IMAGES.pop(name, None)
        if _collection is not None and name in _collection:
            del _collection[name]


def draw_scan(hf) -> None:
    """Height preview of a :class:`~..precompute.heightfield.HeightField`."""
    set_image("height", height_rgb(hf.heights_m))


def draw_tables(tables, slice_theta_deg: float) -> None:
    """Spectrum and BRDF-slice previews of loaded :class:`~..precompute.tables.Tables` (light at θᵢ, φ 0)."""
    from ..precompute.slices import slice_image

    set_image("spectrum", spectrum_rgb(tables.spectrum))
    img = slice_image(tables, float(slice_theta_deg), 0.0, size=PREVIEW_PX)  # 8-bit sRGB, tone-mapped there
    set_image("slice", img.astype(np.float32) / 255.0)


def register() -> None:
    """Create the preview collection."""
    global _collection
    import bpy.utils.previews

    _collection = bpy.utils.previews.new()


def unregister() -> None:
    """Free the preview collection."""
    global _collection
    import bpy.utils.previews

    if _collection is not None:
        bpy.utils.previews.remove(_collection)
    _collection = None
    IMAGES.clear()
