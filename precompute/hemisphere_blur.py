"""The incoherent-scattering blur on the hemisphere: one kernel, per wavelength, energy-preserving.

The paper softens the first-order spectrum by the light cone of the
micro-facets, ``G * D`` evaluated at ``(u/λ, v/λ)``: a blur of fixed width in
*direction*, whose width in frequency is ``σ_f = n1 α / λ``.  Here it is defined
once, in the projected disk of directions (``x = ω_xy``, ``|x| < 1``), where
``cos θ dω = d²x``:

* every first-order component (frequency f, wavelength λ) of the incidence ωi
  leaves in the direction ``c = −ωi_xy − (λ/n1) f`` (the grating equation);
* its energy -- the first-order efficiency η of that component -- is spread
  over the outgoing directions by the isotropic Gaussian ``G_α(x − c)`` of
  σ = α (:func:`gaussian_2d`), divided by ``Z(c)``, the part of that Gaussian
  which falls inside the unit disk (:func:`propagating_mass`): the blur moves
  an order's energy but never loses it at the horizon;
* components with ``|c| ≥ 1`` (evanescent) carry nothing, as in RCWA.

``x − c = s − s_f`` with ``s = (ωi + ωo)_xy`` and ``s_f = −(λ/n1) f``: the
kernel is a fixed-width blur in s for every λ at once, so the direct-light
table L(s) (λ already summed) is blurred after its spectral collapse
(:func:`blur_levels_table`), and a period scale c, which maps f to f/c, leaves
α unchanged: ``c² L(c s)`` blurred by α is ``c² (G_{cα} * L)(c s)``, served by a
few levels of blur (:func:`level_scales`, :func:`level_blend`).

The Rayleigh–Rice model evaluates its λ-free factor g(ωi, ĉ) at the exact
exit ĉ of each component (the η above).  The direct path has one table lookup
per light and no per-component exit, so it takes the kernel average of
``g(ωi, ĉ)/Z`` about ωo instead (:func:`blurred_geometry`), which is what the
order-by-order sum gives for a spectrum smooth on the scale α, with a
first-order term in the table's slope where it is not.  The paper's own model (Kirchhoff/Stam) keeps
its plain blur ``g(ωi, ωo) · (G * L)(s)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .filters import gaussian_blur

__all__ = [
    "gaussian_2d",
    "propagating_mass",
    "blurred_geometry",
    "OBLIQUITY_NODES",
    "HORIZON_BAND_ALPHAS",
    "level_scales",
    "level_blend",
    "blur_levels_table",
    "LEVEL_STEP",
]

#: Ratio of consecutive blur levels of the direct table (a period scale between two levels blends them).
LEVEL_STEP = math.sqrt(2.0)
#: Views closer to the horizon than this many α (1 − |ωo_xy| < 3.5 α) take the kernel average of the
#: angular factor (:func:`blurred_geometry`), blended in over one more α; farther in the average is
#: g(ωi, ωo) within 1 % (cos θo alone: 0.9 %, against a 20001-point quadrature at α = 0.063).
HORIZON_BAND_ALPHAS = 3.5
#: Gauss–Legendre nodes and weights on [-1, 1] of :func:`blurred_geometry` (the OSL twin repeats them).
OBLIQUITY_NODES = np.polynomial.legendre.leggauss(8)


def gaussian_2d(d2: ArrayLike, alpha: float) -> NDArray[np.float64]:
    """The kernel ``G_α`` at squared distance ``d2`` in the projected disk: ``exp(−d²/2α²) / (2π α²)``."""
    a2 = float(alpha) ** 2
    return np.exp(-0.5 * np.asarray(d2, dtype=np.float64) / a2) / (2.0 * math.pi * a2)


def _phi(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Standard normal CDF, vectorised (erf by Abramowitz & Stegun 7.1.26: |error| < 1.5·10⁻⁷)."""
    z = np.abs(x) / math.sqrt(2.0)
    t = 1.0 / (1.0 + 0.3275911 * z)
    poly = t * (0.254829592 + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))))
    erf = 1.0 - poly * np.exp(-z * z)
    return 0.5 * (1.0 + np.sign(x) * erf)


def propagating_mass(r: ArrayLike, alpha: float) -> NDArray[np.float64]:
    """``Z``: the part of ``G_α`` centred at radius ``r`` of the projected disk that lies inside it.

    ``Φ((1 − r)/α − α/2)``: the one-dimensional mass across the horizon with the
    disk's curvature as a shift of α/2 (within 4·10⁻⁴ of the 2-D integral for
    α = 0.063, r ≤ 1).  0 at and beyond the horizon (r ≥ 1): such a component
    is evanescent and is not blurred.
    """
    r = np.asarray(r, dtype=np.float64)
    z = _phi((1.0 - r) / alpha - 0.5 * alpha)
    return np.where(r < 1.0, z, 0.0)


def blurred_geometry(
    wi: ArrayLike, wo: ArrayLike, geometry: Callable[[NDArray, NDArray], NDArray], alpha: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The direct path's angular factor: ``(h̄, v)`` with diffraction ``L_α(s) h̄ + v · ∇L_α(s)``.

    The order-by-order blur at (ωi, ωo) is ``∫ G_α(δ) L(s − δ) h(ωo − δ) d²δ``
    with ``h(c) = g(ωi, ĉ)/Z(c)`` over the orders that propagate.  With h
    linear over the kernel, ``h(ωo − δ) = h̄ − δ · ∇h``, and since
    ``∫ G_α(δ) δ L(s − δ) d²δ = −α² ∇L_α(s)`` exactly, the sum is
    ``L_α(s) h̄ + α² ∇h · ∇L_α(s)``: the direct path's one lookup, plus the
    table's slope where L is not smooth on the kernel's scale (a band edge)
    and g changes over it.  ``v = α² ∇h``.

    Away from the horizon (farther than :data:`HORIZON_BAND_ALPHAS` + 1 α)
    ``h̄ = g(ωi, ωo)`` and ∇h by central differences of g over α/2.  Nearer,
    h is not linear (cos θ has a square-root cusp at the horizon and Z falls
    to ½): the kernel's mean and radial first moment of h along ωo's radial
    line (the horizon is locally straight on the kernel's scale), by eight
    Gauss–Legendre nodes over ``r' ∈ [r − 4α, 1]`` in ``u = √(1 − r')``
    (h̄ within 2.6 % of the 2-D integral for views up to 89°, α = 0.063,
    water over n = 1.56), radially ``v·r̂ = −α ∫ φ(t) t h`` and across the
    radius by the differences; over the band's last α the two blend linearly.  ``geometry`` is g(ωi, ωo) of the model
    (:func:`.brdf.direct_geometry`).
    """
    wi = np.asarray(wi, dtype=np.float64)
    wo = np.asarray(wo, dtype=np.float64)
    g0 = np.asarray(geometry(wi, wo), dtype=np.float64)
    wi_b, wo_b = np.broadcast_arrays(wi, wo)
    g0 = np.broadcast_to(g0, wo_b.shape[:-1]).copy()
    v = np.zeros(wo_b.shape[:-1] + (2,))
    if not alpha > 0:
        return g0, v
    r = np.hypot(wo_b[..., 0], wo_b[..., 1])
    above = wo_b[..., 2] > 0
    eps = 0.5 * alpha

    def g_at(cx: NDArray, cy: NDArray) -> NDArray[np.float64]:
        r2 = cx * cx + cy * cy
        c = np.stack([cx, cy, np.sqrt(np.clip(1.0 - r2, 0.0, 1.0))], axis=-1)
        return np.where(r2 < 1.0, np.asarray(geometry(wi_b, c), dtype=np.float64), 0.0)

    inner = above & (r + eps < 1.0)
    if np.any(inner):
        x, y = wo_b[..., 0], wo_b[..., 1]
        gx = (g_at(x + eps, y) - g_at(x - eps, y)) / (2.0 * eps)
        gy = (g_at(x, y + eps) - g_at(x, y - eps)) / (2.0 * eps)
        v = np.where(inner[..., None], alpha * alpha * np.stack([gx, gy], axis=-1), 0.0)
    w_band = np.clip((HORIZON_BAND_ALPHAS + 1.0) - (1.0 - r) / alpha, 0.0, 1.0)
    near = (w_band > 0) & above
    if not np.any(near):
        return g0, v
    ri, wi_n, wo_n = r[near], wi_b[near], wo_b[near]
    x, w = OBLIQUITY_NODES
    lo = np.maximum(ri - 4.0 * alpha, 0.0)
    u_max = np.sqrt(1.0 - np.minimum(lo, 1.0))
    u = 0.5 * u_max[:, None] * (x + 1.0)  # (P, 8)
    rp = 1.0 - u * u
    dx = wo_n[:, 0] / np.maximum(ri, 1e-30)
    dy = wo_n[:, 1] / np.maximum(ri, 1e-30)
    c_hat = np.stack([rp * dx[:, None], rp * dy[:, None], np.sqrt(np.clip(1.0 - rp * rp, 0.0, 1.0))], axis=-1)
    g = np.asarray(geometry(wi_n[:, None, :], c_hat), dtype=np.float64)
    z = np.maximum(propagating_mass(rp, alpha), 1e-30)
    t = (ri[:, None] - rp) / alpha
    k = np.exp(-0.5 * t * t) / (alpha * math.sqrt(2.0 * math.pi))
    f = 0.5 * u_max[:, None] * w * k * g / z * 2.0 * u
    wb = w_band[near]
    g0[near] = (1.0 - wb) * g0[near] + wb * np.sum(f, axis=-1)
    radial = -alpha * np.sum(f * t, axis=-1)
    rhat = np.stack([dx, dy], axis=-1)
    that = np.stack([-dy, dx], axis=-1)
    v_cd = v[near]
    band = radial[:, None] * rhat + np.sum(v_cd * that, axis=-1, keepdims=True) * that  # tangential: differences
    v[near] = (1.0 - wb)[:, None] * v_cd + wb[:, None] * band
    return g0, v


def level_scales(period_scale_max: float) -> list[float]:
    """Period scales at which the direct table holds a blur level: √2 steps from ½ to ``period_scale_max``."""
    c_max = float(period_scale_max)
    n_up = int(math.ceil(math.log(c_max, LEVEL_STEP) - 1e-9)) if c_max > 1.0 else 0
    return [2.0 ** (0.5 * k) for k in range(-2, n_up + 1)]


def level_blend(c: float, scales: list[float]) -> tuple[int, int, float]:
    """Levels (k0, k1) and the weight of k1 for period scale c: linear in log c, clamped to the ends."""
    t = math.log(c / scales[0], LEVEL_STEP) if c > 0 else -1.0
    k = int(round(t))
    if len(scales) == 1 or t <= 1e-9:
        return 0, 0, 0.0
    if t >= len(scales) - 1 - 1e-9:
        return len(scales) - 1, len(scales) - 1, 0.0
    if abs(t - k) < 1e-9:  # on a level (scale 1 among them): one lookup
        return k, k, 0.0
    k0 = int(math.floor(t))
    return k0, k0 + 1, float(t - k0)


def blur_levels_table(table: NDArray, s_max: float, alpha: float, scales: list[float]) -> NDArray[np.float32]:
    """The direct table L(s) blurred by ``G_{c α}`` for each level c, stacked along rows: ``(K·n, n, 3)``.

    Level k serves the period scale ``scales[k]`` (it is read at ``c s``).
    Outside the table's disk ``|s| ≤ s_max`` every level is 0, as the table.
    """
    n = table.shape[0]
    c = -s_max + (np.arange(n) + 0.5) * 2.0 * s_max / n
    outside = c[:, None] ** 2 + c[None, :] ** 2 > s_max * s_max
    levels = []
    for scale in scales:
        sigma_px = scale * alpha / (2.0 * s_max / n)
        lev = np.empty(table.shape, dtype=np.float64)
        for ch in range(table.shape[2]):
            lev[..., ch] = gaussian_blur(np.asarray(table[..., ch], dtype=np.float64), sigma_px)
        lev[outside] = 0.0
        levels.append(np.where(np.isfinite(lev), np.maximum(lev, 0.0), 0.0))
    return np.concatenate(levels, axis=0).astype(np.float32)
