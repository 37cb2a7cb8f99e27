# SPDX-License-Identifier: GPL-3.0-or-later
"""Panel previews: the height map, the filtered spectrum and a BRDF slice.

The images live in a ``bpy.utils.previews`` collection (no datablocks in the
user's file).  The array → RGB conversions (:func:`height_rgb`,
:func:`spectrum_rgb`, :func:`tonemap_rgb`) are display only and pure NumPy.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "PREVIEW_PX",
    "height_rgb",
    "spectrum_rgb",
    "tonemap_rgb",
    "icon_id",
    "set_image",
    "update_from_scan",
    "update_from_tables",
    "refresh_from_cache",
    "suspend_updates",
    "updates_suspended",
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


def tonemap_rgb(rgb: NDArray, percentile: float = 99.0) -> NDArray[np.float32]:
    """Linear RGB → display: scale the ``percentile`` of the max channel to 1, clip, sRGB gamma."""
    a = np.nan_to_num(np.maximum(np.asarray(rgb, dtype=np.float64), 0.0))
    m = a.max(axis=2)
    ref = float(np.percentile(m[m > 0], percentile)) if np.any(m > 0) else 1.0
    a = np.clip(a / (ref if ref > 0 else 1.0), 0.0, 1.0)
    srgb = np.where(a <= 0.0031308, 12.92 * a, 1.055 * a ** (1 / 2.4) - 0.055)
    return srgb.astype(np.float32)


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


def update_from_scan(hf) -> None:
    """Height preview of a :class:`~..precompute.heightfield.HeightField`."""
    set_image("height", height_rgb(hf.heights_m))


def update_from_tables(settings, folder) -> None:
    """Spectrum and BRDF-slice previews (and the panel's band facts) from a table folder."""
    from ..precompute.tables import load_tables, reach_summary

    tables = load_tables(folder)
    set_image("spectrum", spectrum_rgb(tables.spectrum))
    m = tables.manifest
    settings.diffraction_visible = bool(m.get("diffraction_visible", True))
    medium = m.get("medium")
    settings.reach_text = (reach_summary(medium, float(m["shading"]["n1"])) or "") if medium else ""
    band = m.get("band", {})
    if band:
        settings.band_text = (
            f"μ {band['period_mean_m'] * 1e9:.0f} nm, σ {band['period_std_m'] * 1e9:.0f} nm, "
            f"band {band['band_m'][0] * 1e9:.0f}–{band['band_m'][1] * 1e9:.0f} nm"
        )
    try:
        from ..precompute.slices import slice_image
    except ImportError:
        clear("slice")
        return
    img = slice_image(tables, float(settings.slice_theta_deg), 0.0, size=PREVIEW_PX)
    set_image("slice", tonemap_rgb(img))


_suspended = 0


def suspend_updates(on: bool) -> None:
    """Nestable: while suspended, property update callbacks do nothing (batch edits)."""
    global _suspended
    _suspended = max(0, _suspended + (1 if on else -1))


def updates_suspended() -> bool:
    """True inside :func:`suspend_updates` (True) … (False)."""
    return _suspended > 0


def refresh_from_cache(settings) -> None:
    """After a parameter change: show cached tables that match, else mark the previews stale.

    Called from property update callbacks, so it never raises.
    """
    if _suspended:
        return
    try:
        from ..precompute.tables import tables_up_to_date
        from . import jobs
        from .properties import build_params, scan_spec

        if settings.source == "FILE" and not settings.scan_loaded:
            return
        hf = jobs.load_scan(scan_spec(settings))
        folder, key = jobs.table_location(hf, build_params(settings), float(settings.glossy_exponent))
        if tables_up_to_date(folder, key):
            update_from_tables(settings, folder)
            settings.tables_ready = True
            settings.table_dir = str(folder)
            settings.table_key = key
        else:
            settings.tables_ready = False
    except Exception as exc:  # an update callback must not raise into Blender
        settings.tables_ready = False
        settings.status = str(exc)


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
