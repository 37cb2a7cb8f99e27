"""BRDF-slice images: the paper's disk maps.

For a fixed incident direction, each pixel of a square image is a view
direction on the projected disk: pixel centre ``(x, y)`` in ``[−1, 1]²`` (x
right along the tangent X, y up along Y) is ``wo = (x, y, sqrt(1 − x² − y²))``,
so the radius is ``sin θo``.  Outside the disk the pixel is black.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .brdf import direction, glossy_rgb_per_sr, integrate_rgb_diffraction

if TYPE_CHECKING:
    from .tables import Tables

__all__ = ["slice_rgb_per_sr", "slice_image", "tone_map", "write_png"]


def slice_rgb_per_sr(
    tables: "Tables",
    wi_theta_deg: float,
    wi_phi_deg: float,
    size: int = 256,
    lam_step_nm: float = 5.0,
    include_specular: bool = True,
) -> NDArray[np.float64]:
    """BRDF × cos θo (RGB, 1/sr) over the view disk, ``(size, size, 3)``, row 0 at the top."""
    c = -1.0 + (np.arange(size) + 0.5) * 2.0 / size
    yy, xx = np.meshgrid(-c, c, indexing="ij")  # row 0 = +y (top of the image)
    r2 = xx * xx + yy * yy
    inside = r2 < 1.0
    wo = np.stack([xx, yy, np.sqrt(np.clip(1.0 - r2, 0.0, 1.0))], axis=-1)[inside]
    wi = direction(wi_theta_deg, wi_phi_deg)
    lam = np.arange(380.0 + lam_step_nm / 2, 780.0, lam_step_nm)
    out = np.zeros((size, size, 3))
    rgb = np.zeros((wo.shape[0], 3))
    for start in range(0, wo.shape[0], 8192):
        part = wo[start : start + 8192]
        rgb[start : start + 8192] = integrate_rgb_diffraction(tables, wi, part, lam)
        if include_specular:
            rgb[start : start + 8192] += glossy_rgb_per_sr(tables, wi, part)
    out[inside] = rgb * wo[:, 2:3]
    return np.where(np.isfinite(out), out, 0.0)


def tone_map(rgb: NDArray[np.float64], percentile: float = 99.0) -> NDArray[np.uint8]:
    """Scale so the given percentile of the non-zero maximum channel is 1, clip, sRGB-encode."""
    peak = rgb.max(axis=-1)
    nz = peak[peak > 0]
    scale = float(np.percentile(nz, percentile)) if nz.size else 1.0
    x = np.clip(rgb / max(scale, 1e-300), 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.round(srgb * 255).astype(np.uint8)


def slice_image(tables: "Tables", wi_theta_deg: float, wi_phi_deg: float, size: int = 256) -> NDArray[np.uint8]:
    """Tone-mapped 8-bit sRGB BRDF slice (diffraction only, so the colour is visible)."""
    return tone_map(slice_rgb_per_sr(tables, wi_theta_deg, wi_phi_deg, size, include_specular=False))


def write_png(path: str | os.PathLike, image: NDArray[np.uint8]) -> None:
    """Write an 8-bit RGB image atomically (temporary file, then rename)."""
    from PIL import Image

    from .atomic import atomic_file

    with atomic_file(path, suffix=".png") as tmp:
        Image.fromarray(image, mode="RGB").save(tmp)
