"""Dominant period and orientation of a scan, from its 2-D spectrum peak.

The low-frequency background (tilt residue, bumps, 1/f roughness) dominates
raw AFM spectra, so the power is whitened by its radial median before the
peak is taken, and frequencies below a few scan fundamentals are ignored.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .filters import blackman_harris
from .heightfield import HeightField, filled, level_plane

__all__ = ["Periodicity", "detect_period"]

#: Frequencies below this many fundamentals (1/scan size) are background.
MIN_FUNDAMENTALS = 4


@dataclass(frozen=True)
class Periodicity:
    """Result of :func:`detect_period`.

    Attributes
    ----------
    period_m
        Dominant period (metres); ``nan`` when the scan has no peak.
    orientation_deg
        Direction of the dominant wave vector (across the ridges) from +X,
        counter-clockwise towards +Y, in [-90, 90).
    prominence
        Peak power over the radial median at that radius (≫ 1 for gratings).
    """

    period_m: float
    orientation_deg: float
    prominence: float


def detect_period(hf: HeightField, max_pixels: int = 1024) -> Periodicity:
    """Find the dominant spatial period of a height-field.

    Parameters
    ----------
    hf
        The scan (levelled here; the original is not changed).
    max_pixels
        Scans larger than this per side are decimated by block averaging
        first only when it keeps the peak below Nyquist; detection needs no
        more resolution than the peak itself.
    """
    # Detection needs the peak, not every frequency: a central crop of at most
    # max_pixels per side keeps the period resolved and the cost bounded.
    ny0, nx0 = hf.shape
    cy, cx = min(ny0, max_pixels), min(nx0, max_pixels)
    oy, ox = (ny0 - cy) // 2, (nx0 - cx) // 2
    crop = hf.replace(heights_m=hf.heights_m[oy : oy + cy, ox : ox + cx], valid=hf.valid[oy : oy + cy, ox : ox + cx])
    if not crop.valid.any():
        return Periodicity(float("nan"), float("nan"), 0.0)
    h = filled(level_plane(crop))
    ny, nx = h.shape
    if ny < 8 or nx < 8:
        return Periodicity(float("nan"), float("nan"), 0.0)
    h = (h - h.mean()) * blackman_harris(ny)[:, None] * blackman_harris(nx)[None, :]
    power = np.abs(np.fft.rfft2(h)) ** 2
    fy = np.fft.fftfreq(ny, hf.pixel_size_m[0])
    fx = np.fft.rfftfreq(nx, hf.pixel_size_m[1])
    fyy, fxx = np.meshgrid(fy, fx, indexing="ij")
    fr = np.hypot(fxx, fyy)
    f_min = MIN_FUNDAMENTALS / min(crop.size_m)
    # Whiten by the radial geometric mean so a weak grating beats the 1/f background.
    step = max(1.0 / crop.size_m[0], 1.0 / crop.size_m[1])
    ring = (fr / step).astype(np.int64).ravel()
    # Floor: rings of numerical zeros must not turn a leakage speck into a peak.
    floor = 1e-6 * float(np.max(np.where(fr >= f_min, power, 0.0))) + 1e-300
    logp = np.log(np.maximum(power, floor)).ravel()
    counts = np.bincount(ring)
    ring_mean = np.bincount(ring, weights=logp) / np.maximum(counts, 1)
    background = np.exp(ring_mean[ring]).reshape(power.shape)
    score = np.where(fr >= f_min, power / background, 0.0)
    idx = np.unravel_index(int(np.argmax(score)), score.shape)
    if score[idx] <= 0:
        return Periodicity(float("nan"), float("nan"), 0.0)
    f_peak = fr[idx]
    ang = np.degrees(np.arctan2(fyy[idx], fxx[idx]))
    ang = (ang + 90.0) % 180.0 - 90.0
    return Periodicity(float(1.0 / f_peak), float(ang), float(score[idx]))
