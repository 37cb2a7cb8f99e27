"""Colour-error metrics for comparing renders and tables (colour-science CIEDE2000)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["delta_e2000", "relative_rmse"]


def delta_e2000(reference_rgb: ArrayLike, test_rgb: ArrayLike, white: float | None = None) -> NDArray[np.float64]:
    """Per-pixel CIEDE2000 between two scene-linear Rec.709 images.

    Both are divided by the same ``white`` (default: the 99th percentile of
    the reference's brightest channel) so that the comparison is made at the
    exposure a viewer would pick, then converted to CIE Lab (D65).
    """
    import colour

    ref = np.asarray(reference_rgb, dtype=np.float64)
    tst = np.asarray(test_rgb, dtype=np.float64)
    if white is None:
        peak = ref.max(axis=-1)
        white = float(np.percentile(peak[peak > 0], 99)) if np.any(peak > 0) else 1.0
    cs = colour.models.RGB_COLOURSPACE_BT709

    def lab(x: NDArray) -> NDArray:
        return colour.XYZ_to_Lab(colour.RGB_to_XYZ(np.clip(x / white, 0.0, None), cs))

    return np.asarray(colour.delta_E(lab(ref), lab(tst), method="CIE 2000"), dtype=np.float64)


def relative_rmse(reference: ArrayLike, test: ArrayLike) -> float:
    """RMS of the difference over RMS of the reference (scene-linear)."""
    ref = np.asarray(reference, dtype=np.float64)
    tst = np.asarray(test, dtype=np.float64)
    denom = float(np.sqrt(np.mean(ref * ref)))
    return float(np.sqrt(np.mean((tst - ref) ** 2)) / denom) if denom > 0 else float("inf")
