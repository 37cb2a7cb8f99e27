"""Spectral RGB weights: CIE 1931 2° CMFs × D65 → linear Rec.709, non-negative.

``rgb_weights(λ)`` is the colour one nanometre of a D65 light contributes to
scene-linear Rec.709 when reflected with reflectance 1.  Summed over the
visible range (1 nm steps) it gives exactly (1, 1, 1): a flat spectrum renders
white, which is what a white Blender light means.  Negative lobes of the
exact transform (saturated greens and violets lie outside Rec.709) are
clipped so that closures never receive negative weights; each channel is then
renormalised so white stays white.  :func:`clipping_hue_error` measures what
the clipping costs.

References
----------
CIE 015:2018 Colorimetry; colour-science ``colour.MSDS_CMFS``,
``colour.SDS_ILLUMINANTS``, ``colour.models.RGB_COLOURSPACE_BT709``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .params import VISIBLE_NM

__all__ = ["wavelengths_nm", "rgb_weights", "rgb_weights_exact", "integrate_rgb", "clipping_hue_error"]


def wavelengths_nm(step_nm: float = 1.0) -> NDArray[np.float64]:
    """Visible wavelengths 380–780 nm inclusive at ``step_nm``."""
    n = int(round((VISIBLE_NM[1] - VISIBLE_NM[0]) / step_nm)) + 1
    return np.linspace(VISIBLE_NM[0], VISIBLE_NM[1], n)


@lru_cache(maxsize=1)
def _exact_1nm() -> NDArray[np.float64]:
    import colour  # colour-science; imported lazily (slow import)

    lam = wavelengths_nm(1.0)
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    d65 = colour.SDS_ILLUMINANTS["D65"]
    xyz_bar = np.stack([np.interp(lam, cmfs.wavelengths, cmfs.values[:, i]) for i in range(3)], axis=1)
    s = np.interp(lam, d65.wavelengths, d65.values)
    xyz = xyz_bar * s[:, None]
    xyz /= xyz[:, 1].sum()  # Y of the white = 1
    m = np.asarray(colour.models.RGB_COLOURSPACE_BT709.matrix_XYZ_to_RGB)
    rgb = xyz @ m.T
    # The chromatic-adaptation-free matrix maps D65 to (1,1,1) up to rounding; make it exact.
    return rgb / rgb.sum(axis=0, keepdims=True)


def rgb_weights_exact() -> NDArray[np.float64]:
    """``(401, 3)`` exact weights at 1 nm (with negative lobes), white = (1,1,1)."""
    return _exact_1nm().copy()


@lru_cache(maxsize=1)
def _clipped_1nm() -> NDArray[np.float64]:
    rgb = np.maximum(_exact_1nm(), 0.0)
    return rgb / rgb.sum(axis=0, keepdims=True)


def rgb_weights(lam_nm: ArrayLike | None = None) -> NDArray[np.float64]:
    """Non-negative spectral weights per nanometre, white-preserving.

    Parameters
    ----------
    lam_nm
        Wavelengths (nm); default the 1 nm grid 380–780.  Outside the visible
        range the weight is 0.

    Returns
    -------
    ndarray
        ``(..., 3)`` weights per nm such that ``Σ w(λ) · 1 nm = (1, 1, 1)``
        over the 1 nm grid.

    Examples
    --------
    >>> np.allclose(rgb_weights().sum(axis=0), 1.0)
    True
    """
    table = _clipped_1nm()
    if lam_nm is None:
        return table.copy()
    lam = np.asarray(lam_nm, dtype=np.float64)
    grid = wavelengths_nm(1.0)
    return np.stack([np.interp(lam, grid, table[:, i], left=0.0, right=0.0) for i in range(3)], axis=-1)


def integrate_rgb(values: ArrayLike, lam_nm: ArrayLike) -> NDArray[np.float64]:
    """∫ values(λ) w(λ) dλ by the trapezoid-free rectangle rule used everywhere.

    ``values`` has λ on its last axis, sampled uniformly at ``lam_nm``; each
    sample stands for ``Δλ`` nanometres (the same rule the shader uses).
    """
    lam = np.asarray(lam_nm, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    step = float(lam[1] - lam[0]) if lam.size > 1 else 1.0
    return np.einsum("...l,lc->...c", v, rgb_weights(lam)) * step


def clipping_hue_error() -> dict[str, float]:
    """CIEDE2000 between exact and clipped weights for monochromatic-ish spectra.

    Returns the mean and max ΔE over 20 nm wide box spectra across the
    visible range (each rendered as a surface colour relative to white).
    """
    import colour

    lam = wavelengths_nm(1.0)
    exact, clipped = _exact_1nm(), _clipped_1nm()
    errs = []
    for centre in range(400, 761, 10):
        box = (np.abs(lam - centre) <= 10).astype(float)
        rgb_a = np.clip(box @ exact, 0, None) + 1e-9
        rgb_b = box @ clipped + 1e-9
        scale = max(rgb_a.max(), rgb_b.max())
        lab = [
            colour.XYZ_to_Lab(colour.RGB_to_XYZ(c / scale, colour.models.RGB_COLOURSPACE_BT709))
            for c in (rgb_a, rgb_b)
        ]
        errs.append(float(colour.delta_E(lab[0], lab[1], method="CIE 2000")))
    return {"mean_delta_e2000": float(np.mean(errs)), "max_delta_e2000": float(np.max(errs))}
