"""The NumPy reference BRDF: the single source of truth the shader is tested against.

Local frame: X = tangent (the scan's X axis), Y = bitangent, Z = normal.
``wi`` points to the light and ``wo`` to the viewer, both unit vectors with
``z > 0``; ``(u, v, w) = −(wi + wo)``.  A medium of index n1 shortens λ to
λ/n1, so the spatial frequency probed is ``f = n1 (u, v) / λ``.

Two diffraction models, both written ``ρ_d = K(λ) · g(wi, wo) · PSD(f)``
so that the angular factor ``g`` is λ-free (the direct-light table L(s)
holds everything else, :func:`direct_geometry` gives ``g``, :func:`spectral_prefactor`
the λ-weight K):

``rayleigh-rice`` (default)
    Small-perturbation theory (Rayleigh–Rice, in Church & Takacs' / Stover's
    form)::

        ρ_d = 16π²/λ'⁴ · cos θi cos θo · Q(wi, wo; ε) · PSD(f),   λ' = λ/n1,  ε = (n2/n1)²

    ``g = 4 cos θi cos θo Q``, Q the unpolarised polarisation factor
    (½ Σ over ss, sp, ps, pp) of the interface n1→n2, in and out of the plane
    of incidence (:func:`rayleigh_rice_q`).  Reciprocal, bounded at grazing
    angles, equal to the Fresnel reflectance at specular (its small-slope
    limit), exactly 0 for n1 = n2.  DESIGN.md §1 (measured 2026-12-16): within
    1–7 % of RCWA on shallow gratings in the paper's regime, where the
    Kirchhoff factor is 1.2–5.2× (and up to 2766× at grazing retro-reflection)
    too bright; ``bench/rcwa.py`` holds it there.
    Glossy highlight with the exact dielectric Fresnel reflectance.

``paper``
    The paper's scalar (Kirchhoff / Stam 1999) formula::

        ρ_d = 4π² (n1/λ)² (n1/λ_ref)² · F_Schlick(θh) · q⁴ / (4 cos θi cos θo) · PSD(f)

    with the paper's own spectral weight: its ``(w/λ)² · F/(R0 w²)`` is an
    apparent λ⁻² (not Kirchhoff's λ⁻⁴; DESIGN.md §1: cyan to whitish flanks
    instead of blue-only), λ_ref = :data:`PAPER_REF_NM` fixing the dimension.
    ``q² = |wi + wo|²``, Schlick's Fresnel with ``R0 = ((n1−n2)/(n1+n2))²`` at the
    half-vector angle ``cos θh = q/2``; glossy with Schlick too.  Kept to
    reproduce the paper's figures side by side.

``PSD`` in m⁴ (``∫ PSD d²f`` = height variance) is the table's spectrum (the
structure's own).  The paper's incoherent-scattering blur ``G * D_m`` is a
blur in direction, per wavelength, defined in :mod:`.hemisphere_blur`:
:func:`rendered_diffraction_rgb_per_sr` sums it order by order (each
Rayleigh–Rice order keeps its energy; evanescent ones carry nothing),
:func:`diffraction_per_sr` and the direct path take its smooth-spectrum form
(one blurred table, the kernel average of the obliquity).  At normal incidence
``rayleigh-rice`` integrates to Bennett–Porteus' ``TIS = R (4πσ n1/λ)²``
(``paper`` at λ_ref only: elsewhere its λ-weight differs by ``(λ/λ_ref)²``).

Glossy highlight: Cycles' Beckmann microfacet lobe (α from the paper's
Blinn–Phong exponent, ``α = sqrt(2/(e+2))``) with the model's Fresnel at
``wo·h`` and the height-correlated Smith shadowing Cycles uses.  In the
``rayleigh-rice`` model the glossy loses what the diffraction scatters
(first-order perturbation theory, the Debye–Waller / total-integrated-scatter
loss ``1 − (4π n1 σ/λ)² cos θi cos θo``, σ² the spectrum's height variance:
:func:`specular_loss`, reciprocal), so glossy + diffraction stays within the Fresnel
reflectance of the interface (the white furnace in tests/test_physics.py).

:func:`material_rgb_per_sr` is the one BRDF both shading paths estimate:
the direct-light path (``g · A/cos θo · (G * L)(s)``, :func:`direct_rgb_per_sr`)
and the diffraction lobes, drawn order by order with the blur's kernel
(:func:`rendered_rgb_per_sr`).

Spatially varying structure (the shader's Period Scale and Orientation
inputs): scaling the height-field laterally by c (period T → cT) scales its
spectrum as ``PSD_c(f) = c² PSD(c f)`` (the height variance is kept), so the
direct table reads ``L_c(s) = c² L(c s)`` and the lobes map a frequency f drawn
from the same alias table to f/c (the texel's area shrinks by c² as its PSD
grows by c²: the lobe weights do not change).  An orientation ψ turns the
structure about the normal (:func:`structure_frame`).  The functions below
take ``period_scale`` and ``orientation_deg`` (defaults 1 and 0: the scan as
measured).

All functions broadcast over leading axes; cosines are clamped so grazing
directions give finite values.

References
----------
Stam, J. (1999). Diffraction shaders. SIGGRAPH.
Dhillon, D. S. et al. (2014). Interactive diffraction from biological nanostructures. CGF.
Walter, B. et al. (2007). Microfacet models for refraction through rough surfaces. EGSR.
Bennett, H. E., Porteus, J. O. (1961). Relation between surface roughness and specular reflectance. JOSA.
Church, E. L., Takacs, P. Z. (1986). Surface scattering. In Handbook of Optics.
Stover, J. C. (2012). Optical Scattering: Measurement and Analysis, 3rd ed., ch. 5. SPIE.
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .colour_tables import integrate_rgb, rgb_weights, wavelengths_nm
from .errors import UserError
from .filters import gaussian_blur
from .hemisphere_blur import blurred_geometry, gaussian_2d, level_blend, propagating_mass
from .params import MODELS as _MODELS

if TYPE_CHECKING:
    from .tables import Tables

__all__ = [
    "MODELS",
    "DEFAULT_MODEL",
    "check_model",
    "direction",
    "r0_from_ior",
    "fresnel_dielectric",
    "fresnel_schlick",
    "rayleigh_rice_q",
    "blinn_phong_to_beckmann",
    "diffraction_factor",
    "probed_frequency_per_m",
    "diffraction_per_sr",
    "specular_per_sr",
    "glossy_per_sr",
    "scattered_variance_m2",
    "inv_lambda2_rgb",
    "specular_loss",
    "specular_loss_rgb",
    "glossy_rgb_per_sr",
    "loss_strength",
    "beckmann_D",
    "ggx_D",
    "smith_G",
    "microfacet_eval",
    "integrate_rgb_diffraction",
    "brdf_rgb_per_sr",
    "direct_table_lookup",
    "direct_geometry",
    "direct_path_geometry",
    "blurred_psd_m4",
    "spectral_prefactor",
    "direct_diffraction_rgb_per_sr",
    "direct_rgb_per_sr",
    "blurred_diffraction_per_sr",
    "rendered_diffraction_rgb_per_sr",
    "rendered_rgb_per_sr",
    "material_rgb_per_sr",
    "diffraction_efficiency",
    "check_period_scale",
    "structure_frame",
]

#: Diffraction models: small-perturbation (Rayleigh–Rice, default) and the paper's Kirchhoff/Stam formula.
MODELS = _MODELS
DEFAULT_MODEL = MODELS[0]

#: Smallest cosine used in divisions (grazing directions stay finite).
COS_EPS = 1e-6
#: Microfacet distribution of the diffraction lobes (the shader's ``microfacet("beckmann", ...)``;
#: tests/test_shader_formulas.py holds the two equal).  Beckmann, not GGX: a GGX lobe keeps
#: ≈ 4α²/r² of its energy beyond r, and on a sharp spectrum those heavy tails colour the dark
#: skirts of a grating's peaks (bipm in water, α = 0.01: lobes vs material ΔE2000 median 0.67 with
#: GGX, 0.16 with Beckmann; bench/path_agreement.py); Beckmann falls off as exp(−tan²θ/α²).
LOBE_DISTRIBUTION = "beckmann"
#: Reference wavelength (nm, in vacuum) of the ``paper`` model's λ⁻² weight
#: ``4π²(n1/λ)²(n1/λ_ref)²`` (:func:`spectral_prefactor`; the OSL's SC_PAPER_REF_NM).
PAPER_REF_NM = 550.0


def check_model(model: str) -> str:
    """``model`` if it is one of :data:`MODELS`, else a one-line UserError naming it."""
    if model not in MODELS:
        raise UserError(f"model: '{model}' is not one of {', '.join(MODELS)}")
    return model


def check_period_scale(period_scale: float) -> float:
    """``period_scale`` as a float if finite and > 0, else a one-line UserError naming it."""
    c = float(period_scale)
    if not (math.isfinite(c) and c > 0.0):
        raise UserError(f"period_scale: must be a finite number > 0, got {period_scale}")
    return c


def structure_frame(wi: ArrayLike, wo: ArrayLike, orientation_deg: float = 0.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``wi`` and ``wo`` in the frame of a structure turned by ψ = ``orientation_deg`` about the normal.

    The shader's Orientation input turns the tangent by ψ towards the
    bitangent (``X' = cos ψ X + sin ψ Y``): the scan's X axis then lies along
    X', which is the scan rotated by +ψ.  A direction's coordinates in that
    frame are ``R(−ψ)`` of its own.  Every λ-free factor (g, the glossy lobe)
    is invariant under a rotation about the normal; only the PSD sees ψ.
    """
    wi = np.asarray(wi, dtype=np.float64)
    wo = np.asarray(wo, dtype=np.float64)
    psi = math.radians(float(orientation_deg))
    if not math.isfinite(psi):
        raise UserError(f"orientation_deg: must be finite, got {orientation_deg}")
    if psi == 0.0:
        return wi, wo
    c, s = math.cos(psi), math.sin(psi)

    def rot(v: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1], v[..., 2]], axis=-1)

    return rot(wi), rot(wo)


def direction(theta_deg: ArrayLike, phi_deg: ArrayLike) -> NDArray[np.float64]:
    """Unit vector at polar angle θ from the normal and azimuth φ from the tangent X."""
    t = np.radians(np.asarray(theta_deg, dtype=np.float64))
    p = np.radians(np.asarray(phi_deg, dtype=np.float64))
    return np.stack(np.broadcast_arrays(np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)), axis=-1)


def r0_from_ior(n1: float, n2: float) -> float:
    """Normal-incidence reflectance ``((n1−n2)/(n1+n2))²``."""
    return ((n1 - n2) / (n1 + n2)) ** 2


def fresnel_dielectric(cos_i: ArrayLike, n1: float, n2: float) -> NDArray[np.float64]:
    """Exact unpolarised Fresnel reflectance from medium n1 onto n2.

    Total internal reflection (n1 > n2 beyond the critical angle) gives 1;
    ``n1 == n2`` gives exactly 0.
    """
    c = np.clip(np.asarray(cos_i, dtype=np.float64), 0.0, 1.0)
    if n1 == n2:  # no interface: exactly 0, also at grazing where the formula is 0/0
        return np.zeros_like(c)
    eta = n1 / n2
    sin_t2 = eta * eta * (1.0 - c * c)
    tir = sin_t2 >= 1.0
    ct = np.sqrt(np.clip(1.0 - sin_t2, 0.0, 1.0))
    rs_num, rs_den = n1 * c - n2 * ct, n1 * c + n2 * ct
    rp_num, rp_den = n2 * c - n1 * ct, n2 * c + n1 * ct
    with np.errstate(invalid="ignore", divide="ignore"):
        rs = np.where(rs_den > 0, rs_num / rs_den, 1.0)
        rp = np.where(rp_den > 0, rp_num / rp_den, 1.0)
    return np.where(tir, 1.0, 0.5 * (rs * rs + rp * rp))


def fresnel_schlick(cos_h: ArrayLike, r0: float) -> NDArray[np.float64]:
    """Schlick's approximation ``R0 + (1 − R0)(1 − cos)⁵``."""
    c = np.clip(np.asarray(cos_h, dtype=np.float64), 0.0, 1.0)
    return r0 + (1.0 - r0) * (1.0 - c) ** 5


def blinn_phong_to_beckmann(exponent: float) -> float:
    """Beckmann α matching a Blinn–Phong exponent: ``sqrt(2/(e+2))`` (Walter 2007)."""
    if not np.isfinite(exponent) or exponent < 0:
        raise ValueError(f"glossy exponent must be >= 0, got {exponent}")
    return float(np.sqrt(2.0 / (exponent + 2.0)))


def _split(wi: ArrayLike, wo: ArrayLike) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
    wi = np.asarray(wi, dtype=np.float64)
    wo = np.asarray(wo, dtype=np.float64)
    s = wi + wo
    q2 = np.sum(s * s, axis=-1)
    cos_i = np.clip(wi[..., 2], 0.0, 1.0)
    cos_o = np.clip(wo[..., 2], 0.0, 1.0)
    return s, q2, cos_i, cos_o, (wi[..., 2] > 0) & (wo[..., 2] > 0)


def probed_frequency_per_m(wi: ArrayLike, wo: ArrayLike, lam_nm: ArrayLike, n1: float) -> NDArray[np.float64]:
    """``f = n1 (u, v) / λ`` (cycles/m), shape ``(..., L, 2)`` for λ on a new axis."""
    s, *_ = _split(wi, wo)
    lam_m = np.asarray(lam_nm, dtype=np.float64) * 1e-9
    return -s[..., None, :2] * (n1 / lam_m)[..., :, None]


def rayleigh_rice_q(wi: ArrayLike, wo: ArrayLike, n1: float, n2: float) -> NDArray[np.float64]:
    """Unpolarised Rayleigh–Rice polarisation factor Q of the interface n1→n2.

    ``Q = ½ (Q_ss + Q_sp + Q_ps + Q_pp)`` (Stover, *Optical Scattering*, eq. 5.14
    with ε = (n2/n1)² relative to the medium; first letter the incident, second
    the scattered polarisation), with φ the azimuth of ``wo`` from the specular
    direction of ``wi``.  At specular it is the unpolarised Fresnel reflectance;
    n1 = n2 gives 0 exactly; ε < 1 (n2 < n1) takes the complex square roots.
    """
    wi = np.asarray(wi, dtype=np.float64)
    wo = np.asarray(wo, dtype=np.float64)
    eps = (n2 / n1) ** 2
    ci = np.clip(wi[..., 2], 0.0, 1.0)
    co = np.clip(wo[..., 2], 0.0, 1.0)
    bi = np.sqrt(eps - (1.0 - ci * ci) + 0j)
    bo = np.sqrt(eps - (1.0 - co * co) + 0j)
    # sin θi sin θo cos φ and sin φ, φ = 0 at the specular direction (wo_xy = −wi_xy).
    c = -(wi[..., 0] * wo[..., 0] + wi[..., 1] * wo[..., 1])
    d = wi[..., 0] * wo[..., 1] - wi[..., 1] * wo[..., 0]
    ss = np.sqrt(c * c + d * d)  # sin θi sin θo
    tiny = ss < 1e-12  # normal incidence or exit: φ is arbitrary and the unpolarised sum does not depend on it
    cos_p = np.where(tiny, 1.0, c / np.where(tiny, 1.0, ss))
    sin_p = np.where(tiny, 0.0, d / np.where(tiny, 1.0, ss))
    e1 = eps - 1.0
    dsi, dso = ci + bi, co + bo
    dpi, dpo = eps * ci + bi, eps * co + bo
    with np.errstate(invalid="ignore", divide="ignore"):
        q_ss = np.abs(e1 * cos_p / (dsi * dso)) ** 2
        q_sp = np.abs(e1 * bo * sin_p / (dsi * dpo)) ** 2
        q_ps = np.abs(e1 * bi * sin_p / (dpi * dso)) ** 2
        q_pp = np.abs(e1 * (bo * bi * cos_p - eps * ss) / (dpi * dpo)) ** 2
    q = 0.5 * (q_ss + q_sp + q_ps + q_pp)
    return np.where(np.isfinite(q), q, 0.0)


def direct_geometry(wi: ArrayLike, wo: ArrayLike, n1: float, n2: float, model: str = DEFAULT_MODEL) -> NDArray[np.float64]:
    """The λ-free angular factor g of ρ_d = K(λ) g PSD (0 below the surface; K: :func:`spectral_prefactor`).

    ``rayleigh-rice``: ``4 cos θi cos θo Q``; ``paper``: ``F_Schlick(q/2) q⁴ / (4 cos θi cos θo)``,
    written with ``q⁴`` (bounded by 16) so that no cancelling large terms appear
    near grazing angles.
    """
    check_model(model)
    s, q2, cos_i, cos_o, above = _split(wi, wo)
    if model == "rayleigh-rice":
        g = 4.0 * cos_i * cos_o * rayleigh_rice_q(wi, wo, n1, n2)
    else:
        fres = fresnel_schlick(np.sqrt(q2) / 2.0, r0_from_ior(n1, n2))
        g = fres * q2 * q2 / (4.0 * np.maximum(cos_i, COS_EPS) * np.maximum(cos_o, COS_EPS))
    return np.where(above, g, 0.0)


def direct_path_geometry(
    wi: ArrayLike, wo: ArrayLike, n1: float, n2: float, model: str = DEFAULT_MODEL, blur_alpha: float = 0.0
) -> NDArray[np.float64]:
    """The direct path's angular factor ``(h̄, v)``: its diffraction is ``K · (L_α(s) h̄ + v · ∇L_α(s))``.

    ``rayleigh-rice``: :func:`.hemisphere_blur.blurred_geometry` of ``g/Z``,
    the order-by-order blur to first order in the kernel's width;
    ``paper``: ``(g, 0)`` (its plain blur).
    """
    if model != "rayleigh-rice" or not blur_alpha > 0:
        g = np.asarray(direct_geometry(wi, wo, n1, n2, model))
        return g, np.zeros(g.shape + (2,))
    return blurred_geometry(wi, wo, lambda a, b: direct_geometry(a, b, n1, n2, model), blur_alpha)


def spectral_prefactor(lam_nm: ArrayLike, n1: float, model: str = DEFAULT_MODEL) -> NDArray[np.float64]:
    """The λ-weight of ρ_d (1/m⁴), shape of ``lam_nm``: ``4π²(n1/λ)⁴`` or the paper's ``4π²(n1/λ)²(n1/λ_ref)²``.

    ``rayleigh-rice`` carries the λ⁻⁴ of small-perturbation theory.  The
    paper's formula ``(w/λ)² (G * D_m)(n1 u/λ, n1 v/λ) · F/(R0 w²)`` carries
    λ⁻² (the w² cancels): ``paper`` weights by ``(n1/λ)²`` and fixes the
    dimension with :data:`PAPER_REF_NM` (equal to the λ⁻⁴ weight there; the
    paper's relative units rescale it away).
    """
    check_model(model)
    k = n1 / (np.asarray(lam_nm, dtype=np.float64) * 1e-9)
    if model == "rayleigh-rice":
        return 4.0 * np.pi**2 * k**4
    k_ref = n1 / (PAPER_REF_NM * 1e-9)
    return 4.0 * np.pi**2 * (k * k) * (k_ref * k_ref)


def diffraction_factor(
    wi: ArrayLike, wo: ArrayLike, lam_nm: ArrayLike, n1: float, n2: float, model: str = DEFAULT_MODEL
) -> NDArray[np.float64]:
    """Everything in ρ_d but the PSD: :func:`spectral_prefactor` × ``g(wi, wo)`` (1/m⁴ sr), shape ``(..., L)``."""
    pref = spectral_prefactor(lam_nm, n1, model)
    return direct_geometry(wi, wo, n1, n2, model)[..., None] * pref


def blurred_psd_m4(
    tables: "Tables", fx: ArrayLike, fy: ArrayLike, lam_nm: float, units: str | None = None, period_scale: float = 1.0
) -> NDArray[np.float64]:
    """PSD of the structure scaled by c, blurred at λ by the scattering blur: ``c² (G_{c σ_f} * PSD)(c f)``.

    ``σ_f = n1 α / λ`` (:mod:`.hemisphere_blur`: a fixed width α in direction
    is this width in frequency); bilinear between texel centres.  Without blur
    (α = 0) the texel holding c f (:meth:`.Tables.psd_m4`).
    """
    c = float(period_scale)
    fx = np.asarray(fx, dtype=np.float64) * c
    fy = np.asarray(fy, dtype=np.float64) * c
    alpha = tables.blur_alpha
    if not alpha > 0:
        return tables.psd_m4(fx, fy, units=units) * (c * c)
    sigma_px = c * tables.n1 * alpha / (float(lam_nm) * 1e-9) / tables.texel_per_m
    key = round(sigma_px, 6)
    plane = tables.blur_cache.get(key)
    if plane is None:
        if len(tables.blur_cache) > 64:
            tables.blur_cache.clear()
        plane = gaussian_blur(np.asarray(tables.spectrum, dtype=np.float64), sigma_px)
        # the FFT convolution leaves rounding residue (~1e-16 of the peak) far from any power:
        # cleared, so frequencies the blurred spectrum does not reach stay exactly 0
        plane[plane < 1e-12 * plane.max(initial=0.0)] = 0.0
        tables.blur_cache[key] = plane
    n = tables.resolution
    x = (fx + tables.f_max_per_m) / tables.texel_per_m - 0.5
    y = (fy + tables.f_max_per_m) / tables.texel_per_m - 0.5
    inside = (x > -1.0) & (x < n) & (y > -1.0) & (y < n)
    j0 = np.clip(np.floor(x), -1, n - 1).astype(np.int64)
    i0 = np.clip(np.floor(y), -1, n - 1).astype(np.int64)
    tx, ty = x - j0, y - i0
    padded = np.pad(plane, 1)  # zero beyond the grid: index -1 -> 0, n -> n + 1
    v = ((1 - ty) * ((1 - tx) * padded[i0 + 1, j0 + 1] + tx * padded[i0 + 1, j0 + 2])
         + ty * ((1 - tx) * padded[i0 + 2, j0 + 1] + tx * padded[i0 + 2, j0 + 2]))
    return np.where(inside, v, 0.0) * tables._scale(units) * (c * c)


def diffraction_per_sr(
    tables: "Tables",
    wi: ArrayLike,
    wo: ArrayLike,
    lam_nm: ArrayLike,
    units: str | None = None,
    period_scale: float = 1.0,
    orientation_deg: float = 0.0,
) -> NDArray[np.float64]:
    """First-order diffraction BRDF ρ_d (1/sr) with the scattering blur, shape ``(..., L)``.

    The direct path's form of the blur, per wavelength: ``K(λ) · (h̄ P + v · ∇_s P)``
    with ``P = c² (G_{c σ_f} * PSD)(c f)`` (:func:`blurred_psd_m4`) and ``(h̄, v)``
    :func:`direct_path_geometry`: what the direct table holds summed over λ.  The order-by-order
    blur (what the lobes draw) is :func:`rendered_diffraction_rgb_per_sr`.
    ``period_scale`` c and ``orientation_deg`` ψ: the structure scaled
    laterally by c and turned by ψ, ``PSD_c(f) = c² PSD(c f)`` in the turned
    frame (module docstring).
    """
    c = check_period_scale(period_scale)
    wi, wo = structure_frame(wi, wo, orientation_deg)
    lam = np.atleast_1d(np.asarray(lam_nm, dtype=np.float64))
    s, *_ = _split(wi, wo)
    alpha = tables.blur_alpha
    mean, v = direct_path_geometry(wi, wo, tables.n1, tables.n2, tables.model, alpha)
    step = 0.25 * alpha

    def psd_at(sxy: NDArray, k: int) -> NDArray[np.float64]:
        f = -sxy * (tables.n1 / (lam[k] * 1e-9))  # f = −n1 s/λ
        return blurred_psd_m4(tables, f[..., 0], f[..., 1], lam[k], units, c)

    out = []
    for k in range(lam.size):
        val = mean * psd_at(s[..., :2], k)
        if np.any(v != 0):  # the first-order term in the blurred spectrum's slope (direct_path_geometry)
            ex, ey = np.array([step, 0.0]), np.array([0.0, step])
            d_x = (psd_at(s[..., :2] + ex, k) - psd_at(s[..., :2] - ex, k)) / (2.0 * step)
            d_y = (psd_at(s[..., :2] + ey, k) - psd_at(s[..., :2] - ey, k)) / (2.0 * step)
            val = np.maximum(val + v[..., 0] * d_x + v[..., 1] * d_y, 0.0)
        out.append(val)
    return spectral_prefactor(lam, tables.n1, tables.model) * np.stack(out, axis=-1)


def beckmann_D(cos_m: ArrayLike, alpha: float) -> NDArray[np.float64]:
    """Beckmann normal distribution (per steradian of the half vector)."""
    c = np.clip(np.asarray(cos_m, dtype=np.float64), COS_EPS, 1.0)
    c2 = c * c
    tan2 = (1.0 - c2) / c2
    return np.exp(-tan2 / (alpha * alpha)) / (np.pi * alpha * alpha * c2 * c2)


def ggx_D(cos_m: ArrayLike, alpha: float) -> NDArray[np.float64]:
    """GGX / Trowbridge–Reitz normal distribution."""
    c = np.clip(np.asarray(cos_m, dtype=np.float64), 0.0, 1.0)
    a2 = alpha * alpha
    d = 1.0 + (a2 - 1.0) * c * c
    return a2 / (np.pi * d * d)


def _smith_lambda(cos_n: NDArray, alpha: float, dist: str) -> NDArray[np.float64]:
    c = np.clip(cos_n, COS_EPS, 1.0)
    tan2 = (1.0 - c * c) / (c * c)
    if dist == "ggx":
        return 0.5 * (np.sqrt(1.0 + alpha * alpha * tan2) - 1.0)
    # Beckmann, Walter et al.'s rational fit (as in Cycles' bsdf_lambda).
    a = 1.0 / np.maximum(alpha * np.sqrt(tan2), 1e-30)
    return np.where(a < 1.6, (1.0 - 1.259 * a + 0.396 * a * a) / (3.535 * a + 2.181 * a * a), 0.0)


def smith_G(cos_i: ArrayLike, cos_o: ArrayLike, alpha: float, dist: str = "beckmann") -> NDArray[np.float64]:
    """Height-correlated Smith shadowing-masking ``1/(1 + Λ(i) + Λ(o))`` (Cycles' form)."""
    ci = np.asarray(cos_i, dtype=np.float64)
    co = np.asarray(cos_o, dtype=np.float64)
    return 1.0 / (1.0 + _smith_lambda(ci, alpha, dist) + _smith_lambda(co, alpha, dist))


def microfacet_eval(wi: ArrayLike, wo: ArrayLike, normal: ArrayLike, alpha: float, dist: str = "ggx") -> NDArray[np.float64]:
    """A Cycles microfacet reflection closure (no Fresnel) as rendered: ``f · cos(N, wi)``.

    ``normal`` is the closure's own normal (for diffraction lobes, the half
    vector of the sampled direction).  Zero when either direction is below it.
    """
    wi = np.asarray(wi, dtype=np.float64)
    wo = np.asarray(wo, dtype=np.float64)
    n = np.asarray(normal, dtype=np.float64)
    cni = np.sum(wi * n, axis=-1)
    cno = np.sum(wo * n, axis=-1)
    h = wi + wo
    h = h / np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-30)
    cnh = np.sum(h * n, axis=-1)
    d = ggx_D(cnh, alpha) if dist == "ggx" else beckmann_D(cnh, alpha)
    g = smith_G(cni, cno, alpha, dist)
    val = d * g / (4.0 * np.maximum(cno, COS_EPS))
    return np.where((cni > 0) & (cno > 0) & (cnh > 0), val, 0.0)


def specular_per_sr(
    wi: ArrayLike, wo: ArrayLike, alpha: float, n1: float, n2: float, model: str = DEFAULT_MODEL
) -> NDArray[np.float64]:
    """Glossy highlight BRDF: Beckmann D · Smith G · F(wo·h) / (4 cos θi cos θo).

    F is the exact dielectric reflectance n1→n2 (``rayleigh-rice``; Cycles'
    ``dielectric_bsdf``, so n1 = n2 reflects nothing) or Schlick's (``paper``;
    Cycles' ``generalized_schlick_bsdf``).
    """
    check_model(model)
    wi = np.asarray(wi, dtype=np.float64)
    wo = np.asarray(wo, dtype=np.float64)
    s, q2, cos_i, cos_o, above = _split(wi, wo)
    q = np.sqrt(np.maximum(q2, 1e-300))
    cos_h = s[..., 2] / q
    cos_oh = q / 2.0
    fres = fresnel_dielectric(cos_oh, n1, n2) if model == "rayleigh-rice" else fresnel_schlick(cos_oh, r0_from_ior(n1, n2))
    val = (
        beckmann_D(cos_h, alpha)
        * smith_G(cos_i, cos_o, alpha, "beckmann")
        * fres
        / (4.0 * np.maximum(cos_i, COS_EPS) * np.maximum(cos_o, COS_EPS))
    )
    return np.where(above, val, 0.0)


def glossy_per_sr(tables: "Tables", wi: ArrayLike, wo: ArrayLike) -> NDArray[np.float64]:
    """The tables' glossy highlight (their roughness, indices and model), 1/sr."""
    return specular_per_sr(wi, wo, tables.glossy_alpha, tables.n1, tables.n2, tables.model)


def scattered_variance_m2(tables: "Tables", units: str | None = None, period_scale: float = 1.0) -> float:
    """Height variance σ² (m²) of the tables' spectrum, ``∫ PSD d²f``: what the diffraction scatters.

    A lateral scale keeps the variance.  0 where no visible wavelength can
    diffract into the hemisphere at ``period_scale`` (the manifest's reach:
    the add-on then sets Strength 0, and the glossy loses nothing, as in the
    shader).
    """
    medium = tables.manifest.get("medium")
    if period_scale != 1.0 and isinstance(medium, dict):
        from .reach import reach_at_scale

        if not reach_at_scale(medium, tables.n1, check_period_scale(period_scale))["diffraction_visible"]:
            return 0.0
    elif tables.manifest.get("diffraction_visible", True) is False:
        return 0.0
    _, psd, cell = tables.nonzero_texels(units)
    return float(np.sum(psd) * cell)


@functools.lru_cache(maxsize=1)
def _inv_lambda2_rgb() -> tuple[float, float, float]:
    lam = wavelengths_nm(1.0)
    m = (1e3 / lam) ** 2 @ rgb_weights(lam)  # weights sum to 1 per channel (white stays white)
    return float(m[0]), float(m[1]), float(m[2])


def inv_lambda2_rgb() -> NDArray[np.float64]:
    """``⟨(1 µm/λ)²⟩`` per linear Rec.709 channel of a white D65 light, 1 nm steps (the OSL's SC_INV_LAM2_UM2)."""
    return np.array(_inv_lambda2_rgb())


def _loss_exponent(sigma2_m2: float, wi: ArrayLike, wo: ArrayLike, n1: float) -> NDArray[np.float64]:
    """``(4π n1 σ)² cos θi cos θo`` in µm² (divide by λ² in µm² for the scatter loss)."""
    cos_i = np.clip(np.asarray(wi, dtype=np.float64)[..., 2], 0.0, 1.0)
    cos_o = np.clip(np.asarray(wo, dtype=np.float64)[..., 2], 0.0, 1.0)
    return (4.0 * np.pi * n1) ** 2 * (cos_i * cos_o) * (max(float(sigma2_m2), 0.0) * 1e12)


def specular_loss(sigma2_m2: float, wi: ArrayLike, wo: ArrayLike, lam_nm: ArrayLike, n1: float) -> NDArray[np.float64]:
    """What the glossy keeps of the specular reflection: ``max(0, 1 − TIS)``, shape ``(..., L)``.

    First-order perturbation theory (the Debye–Waller factor to first order,
    Bennett–Porteus): a surface of height variance σ² scatters the fraction
    ``TIS = (4π n1 σ cos θ / λ)²`` of its specular reflection into the
    diffraction, and the specular beam loses it.  The same order as the
    Rayleigh–Rice diffraction (both ∝ σ²), so glossy + diffraction stays at
    the Fresnel reflectance (tests/test_physics.py's furnace).

    Off the mirror direction the glossy lobe pairs two angles; the loss
    takes ``cos² θ → cos θi cos θo`` (the geometric mean of the two
    directions' exponents), so the glossy stays reciprocal, ρ(wi, wo) =
    ρ(wo, wi) (a loss of cos θo alone is 0.3–3.3 % non-reciprocal near specular).  The
    shader's glossy closure, whose weight cannot depend on the light, takes
    its mirror direction, where cos θi = cos θo and the two agree.  Against
    RCWA's zeroth order the cos² law is what it is: bench/README.md's table
    (``bench/first_order.py specular``) shows where it over- and
    underestimates.
    """
    a = _loss_exponent(sigma2_m2, wi, wo, n1)[..., None]
    lam_um = np.asarray(lam_nm, dtype=np.float64) * 1e-3
    return np.clip(1.0 - a / (lam_um * lam_um), 0.0, 1.0)


def specular_loss_rgb(sigma2_m2: float, wi: ArrayLike, wo: ArrayLike, n1: float) -> NDArray[np.float64]:
    """:func:`specular_loss` against a white D65 light, per linear Rec.709 channel, shape ``(..., 3)``.

    TIS is linear in λ⁻², so its channel average is ``(4π n1 σ)² cos θi cos θo ⟨λ⁻²⟩``
    exactly (:func:`inv_lambda2_rgb`); clamped to [0, 1] per channel.
    """
    a = _loss_exponent(sigma2_m2, wi, wo, n1)[..., None]
    return np.clip(1.0 - a * inv_lambda2_rgb(), 0.0, 1.0)


def loss_strength(strength: float) -> float:
    """The share of the scatter loss the glossy takes at the shader's Strength (its ``Diffraction`` input).

    Up to 1, Strength is the relief made shallower: σ² × Strength scales the
    diffraction and the loss alike, so the highlight takes back what the
    colour gives up (energy conserved).  Above 1 it is a gain on the colour
    alone: the highlight keeps Strength 1's loss, and the surface reflects
    more than it receives.  So ``clip(strength, 0, 1)``.
    """
    s = float(strength)
    if not math.isfinite(s) or s < 0.0:
        raise UserError(f"strength: {strength!r} is not a finite number ≥ 0")
    return min(s, 1.0)


def glossy_rgb_per_sr(
    tables: "Tables", wi: ArrayLike, wo: ArrayLike, units: str | None = None, period_scale: float = 1.0,
    strength: float = 1.0,
) -> NDArray[np.float64]:
    """The glossy highlight against a white D65 light (1/sr, RGB), less what the diffraction scatters.

    ``rayleigh-rice``: :func:`glossy_per_sr` × :func:`specular_loss_rgb` of
    the tables' spectrum in ``units`` (energy: the furnace bound), its
    variance times :func:`loss_strength` of ``strength``; ``paper``: the
    paper's glossy as it is (no loss term), grey.
    """
    spec = np.asarray(glossy_per_sr(tables, wi, wo), dtype=np.float64)[..., None]
    if tables.model != "rayleigh-rice":
        return np.repeat(spec, 3, axis=-1)
    sigma2 = loss_strength(strength) * scattered_variance_m2(tables, units, period_scale)
    return spec * specular_loss_rgb(sigma2, wi, wo, tables.n1)


def integrate_rgb_diffraction(
    tables: "Tables",
    wi: ArrayLike,
    wo: ArrayLike,
    lam_nm: ArrayLike,
    units: str | None = None,
    period_scale: float = 1.0,
    orientation_deg: float = 0.0,
) -> NDArray[np.float64]:
    """Diffraction BRDF against a white D65 light, linear Rec.709 (1/sr), shape ``(..., 3)``."""
    return integrate_rgb(diffraction_per_sr(tables, wi, wo, lam_nm, units, period_scale, orientation_deg), lam_nm)


def brdf_rgb_per_sr(
    tables: "Tables",
    wi: ArrayLike,
    wo: ArrayLike,
    lam_nm: ArrayLike,
    units: str | None = None,
    period_scale: float = 1.0,
    orientation_deg: float = 0.0,
    strength: float = 1.0,
) -> NDArray[np.float64]:
    """Total BRDF (diffraction + glossy less its scatter loss) against a white D65 light, linear Rec.709 (1/sr).

    ``strength``: the shader's Strength, a gain on the diffraction; the glossy's loss follows
    :func:`loss_strength`.
    """
    diff = integrate_rgb_diffraction(tables, wi, wo, lam_nm, units, period_scale, orientation_deg)
    return float(strength) * diff + glossy_rgb_per_sr(tables, wi, wo, units, period_scale, strength)


def direct_table_lookup(table: NDArray, s_xy: ArrayLike, s_max: float = 2.0) -> NDArray[np.float64]:
    """L(s) from the direct-light table, bilinear, as the shader's "linear" lookup.

    ``table`` is ``(n, n, 3)`` over ``s ∈ [−s_max, s_max]²`` (row along s_y,
    texel centres at ``−s_max + (index + ½)·2 s_max/n``; s_max = 2 covers the
    hemisphere, 2 c_max a period scale up to c_max); ``s_xy`` is ``(..., 2)``.
    Lookups are clamped to the outermost texel centres, as the shader clamps
    them (Cycles ignores the texture "wrap" option and fades to black over the
    last half texel), and are 0 beyond the table's disk ``|s| > s_max`` (a
    period scale beyond what the table was built for), as in the shader.
    Bilinear, not nearest: in-plane directions put s_y = 0 exactly on a texel
    edge, where a nearest lookup picks a row at random.
    """
    s_xy = np.asarray(s_xy, dtype=np.float64)
    lut = np.asarray(table, dtype=np.float64)
    n = lut.shape[0]
    span = 2.0 * float(s_max)
    x = np.clip((s_xy[..., 0] + s_max) * n / span - 0.5, 0.0, n - 1.0)
    y = np.clip((s_xy[..., 1] + s_max) * n / span - 0.5, 0.0, n - 1.0)
    j0 = np.minimum(np.floor(x).astype(np.int64), n - 2)
    i0 = np.minimum(np.floor(y).astype(np.int64), n - 2)
    fx = (x - j0)[..., None]
    fy = (y - i0)[..., None]
    val = (1 - fy) * ((1 - fx) * lut[i0, j0] + fx * lut[i0, j0 + 1]) + fy * ((1 - fx) * lut[i0 + 1, j0] + fx * lut[i0 + 1, j0 + 1])
    inside = np.sum(s_xy * s_xy, axis=-1) <= float(s_max) ** 2
    return np.where(inside[..., None], val, 0.0)


def direct_diffraction_rgb_per_sr(
    tables: "Tables",
    wi: ArrayLike,
    wo: ArrayLike,
    table: NDArray | None = None,
    period_scale: float = 1.0,
    orientation_deg: float = 0.0,
    s_max: float | None = None,
) -> NDArray[np.float64]:
    """Diffraction colour the direct-light path renders: ``g_A(wi, wo) · c² L_c(c s)``, ``s = (wi + wo)_xy``.

    ``L_c`` is the direct table blurred for period scale c: the tables' blur
    levels (:func:`.hemisphere_blur.level_blend`, linear in log c between two
    levels), ``g_A`` :func:`direct_path_geometry`.  Equal to
    :func:`integrate_rgb_diffraction` at 1 nm up to the table's sampling
    (bilinear over s, 2 nm); ``s`` in the structure's frame turned by ψ
    (:func:`structure_frame`).  ``table`` (one level, ``(n, n, 3)``) replaces the
    tables' own levels; its half extent ``s_max`` defaults to the tables' for
    their own table and to 2 (``build_direct_table``'s default) for another.
    """
    c = check_period_scale(period_scale)
    if s_max is None:
        s_max = tables.direct_s_max if table is None else 2.0
    wi, wo = structure_frame(wi, wo, orientation_deg)
    s, *_ = _split(wi, wo)

    def lookup(sxy: NDArray) -> NDArray[np.float64]:
        if table is not None:
            return direct_table_lookup(table, c * sxy, s_max) * (c * c)
        k0, k1, w = level_blend(c, tables.direct_levels)
        val = direct_table_lookup(tables.direct_level(k0), c * sxy, s_max)
        if w > 0:
            val = (1.0 - w) * val + w * direct_table_lookup(tables.direct_level(k1), c * sxy, s_max)
        return val * (c * c)

    alpha = tables.blur_alpha
    mean, v = direct_path_geometry(wi, wo, tables.n1, tables.n2, tables.model, alpha)
    out = mean[..., None] * lookup(s[..., :2])
    if np.any(v != 0):
        # the table's gradient by central differences over a quarter α
        h = 0.25 * alpha
        ex, ey = np.array([h, 0.0]), np.array([0.0, h])
        d_x = (lookup(s[..., :2] + ex) - lookup(s[..., :2] - ex)) / (2.0 * h)
        d_y = (lookup(s[..., :2] + ey) - lookup(s[..., :2] - ey)) / (2.0 * h)
        out = out + v[..., 0:1] * d_x + v[..., 1:2] * d_y
    return np.maximum(out, 0.0)


def direct_rgb_per_sr(
    tables: "Tables", wi: ArrayLike, wo: ArrayLike, period_scale: float = 1.0, orientation_deg: float = 0.0
) -> NDArray[np.float64]:
    """What the direct-light path renders per unit irradiance·cos θi: table diffraction + glossy (1/sr, RGB)."""
    diff = direct_diffraction_rgb_per_sr(tables, wi, wo, period_scale=period_scale, orientation_deg=orientation_deg)
    return diff + glossy_rgb_per_sr(tables, wi, wo, period_scale=period_scale)


#: Elements (texel subsamples × wavelengths) the order-by-order blur evaluates at once (memory bound).
_LOBE_CHUNK = 1 << 19
#: Radius of the scattering blur's kernel, in α, beyond which an order adds nothing (exp(−6²/2) ≈ 1.5·10⁻⁸).
BLUR_RADIUS_ALPHAS = 6.0


def _order_blur_sum(
    tables: "Tables", wi: NDArray, wo: NDArray, f_sub: NDArray, psd: NDArray, cell: float,
    lam: NDArray, li: NDArray, alpha: float, minlength: int,
) -> NDArray[np.float64]:
    """Σ over (frequency, λ) orders of each order's kernel value at (wi, wo), per λ index (1/sr).

    An order of frequency f at λ leaves wi's incidence at ``c = −wi_xy − (λ/n1) f``;
    Rayleigh–Rice: its efficiency ``η = K g(wi, ĉ) PSD (λ/n1)² cell`` times
    ``G_α(wo_xy − c)/Z(c)``, 0 if ``|c| ≥ 1``; ``paper``: the plain blur
    ``K g(wi, wo) PSD (λ/n1)² cell G_α(wo_xy − c)``.
    """
    n1 = tables.n1
    sc = lam[li] * 1e-9 / n1
    c_xy = -wi[:2] - sc[:, None] * f_sub
    d2 = np.sum((wo[:2] - c_xy) ** 2, axis=1)
    if tables.model == "rayleigh-rice":
        r2 = np.sum(c_xy * c_xy, axis=1)
        ok = (r2 < 1.0) & (d2 < (BLUR_RADIUS_ALPHAS * alpha) ** 2)
        if not ok.any():
            return np.zeros(minlength)
        c_xy, r2, d2, sc, li, psd = c_xy[ok], r2[ok], d2[ok], sc[ok], li[ok], psd[ok]
        c_hat = np.concatenate([c_xy, np.sqrt(1.0 - r2)[:, None]], axis=1)
        g = direct_geometry(wi, c_hat, n1, tables.n2, tables.model) / propagating_mass(np.sqrt(r2), alpha)
    else:
        ok = d2 < (BLUR_RADIUS_ALPHAS * alpha) ** 2
        if not ok.any():
            return np.zeros(minlength)
        d2, sc, li, psd = d2[ok], sc[ok], li[ok], psd[ok]
        g = np.broadcast_to(direct_geometry(wi, wo, n1, tables.n2, tables.model), d2.shape)
    energy = g * spectral_prefactor(lam[li], n1, tables.model) * psd * sc * sc * cell
    return np.bincount(li, weights=energy * gaussian_2d(d2, alpha), minlength=minlength)


def blurred_diffraction_per_sr(
    tables: "Tables",
    wi: ArrayLike,
    wo: ArrayLike,
    lam_nm: ArrayLike,
    units: str | None = None,
    texel_subsamples: int = 1,
    period_scale: float = 1.0,
    orientation_deg: float = 0.0,
) -> NDArray[np.float64]:
    """The diffraction BRDF with the scattering blur summed order by order, per wavelength (1/sr, ``(L,)``).

    The definition of the blur (:mod:`.hemisphere_blur`), and what the
    shader's lobes draw: each (λ, texel) order's energy spread about its exit
    by the kernel normalised over the propagating directions
    (:func:`_order_blur_sum`).  One (wi, wo) pair; each texel at
    ``texel_subsamples``² points (the shader jitters the frequency inside the
    texel).  Without a blur (α = 0) the unblurred BRDF (:func:`diffraction_per_sr`).

    ``period_scale`` c maps each frequency f to f/c (its texel's area to 1/c²,
    its PSD to c²: the energy per texel is unchanged; α is a width in
    direction and stays), in the frame turned by ``orientation_deg``.
    """
    c = check_period_scale(period_scale)
    lam = np.atleast_1d(np.asarray(lam_nm, dtype=np.float64))
    alpha = tables.blur_alpha
    if not alpha > 0:
        return np.asarray(diffraction_per_sr(tables, wi, wo, lam, units, c, orientation_deg)).reshape(lam.shape)
    wi, wo = structure_frame(wi, wo, orientation_deg)
    wi = np.asarray(wi, dtype=np.float64).reshape(3)
    wo = np.asarray(wo, dtype=np.float64).reshape(3)
    per_lam = np.zeros(lam.size)
    if wi[2] <= 0 or wo[2] <= 0:
        return per_lam
    fxy, psd, cell = tables.nonzero_texels(units)
    if fxy.shape[0] == 0:
        return per_lam
    n_sub = max(int(texel_subsamples), 1)
    off = ((np.arange(n_sub) + 0.5) / n_sub - 0.5) * tables.texel_per_m
    oy, ox = np.meshgrid(off, off, indexing="ij")
    off = np.stack([ox.ravel(), oy.ravel()], axis=1)  # (n_sub², 2)
    g = fxy / c
    scale = lam * 1e-9 / tables.n1
    reach = BLUR_RADIUS_ALPHAS * alpha + 0.5 * math.sqrt(2.0) * scale.max() * tables.texel_per_m / c
    target = -wi[:2] - wo[:2]  # an order at s_f = −(λ/n1) f near s = wi + wo reaches wo
    block = max(1, _LOBE_CHUNK // g.shape[0])
    for l0 in range(0, lam.size, block):
        sc = scale[l0 : l0 + block]
        xy = sc[None, :, None] * g[:, None, :]  # (λ/n1) f/c: the order's −s_f (texel, λ, 2)
        near = np.sum((xy - target) ** 2, axis=2) < reach * reach
        kk, ll = np.nonzero(near)
        step = max(1, _LOBE_CHUNK // off.shape[0])
        for p0 in range(0, kk.size, step):
            k, li = kk[p0 : p0 + step], ll[p0 : p0 + step] + l0
            f_sub = (fxy[k][:, None, :] + off[None, :, :]).reshape(-1, 2) / c
            per_lam += _order_blur_sum(
                tables, wi, wo, f_sub, np.repeat(psd[k] * (c * c), off.shape[0]), cell / (c * c) / off.shape[0],
                lam, np.repeat(li, off.shape[0]), alpha, lam.size,
            )
    return per_lam


def rendered_diffraction_rgb_per_sr(
    tables: "Tables",
    wi: ArrayLike,
    wo: ArrayLike,
    lam_step_nm: float = 5.0,
    units: str | None = None,
    texel_subsamples: int = 1,
    period_scale: float = 1.0,
    orientation_deg: float = 0.0,
) -> NDArray[np.float64]:
    """:func:`blurred_diffraction_per_sr` against a white D65 light (1/sr, RGB): the lobes' expectation.

    λ by the rectangle rule at ``lam_step_nm``; pairs along leading axes are
    taken one at a time.
    """
    lam = np.arange(380.0 + lam_step_nm / 2, 780.0, lam_step_nm)
    w_rgb = rgb_weights(lam) * lam_step_nm
    wi_a, wo_a = np.broadcast_arrays(np.asarray(wi, dtype=np.float64), np.asarray(wo, dtype=np.float64))
    if wi_a.ndim > 1:
        flat = [blurred_diffraction_per_sr(tables, a, b, lam, units, texel_subsamples, period_scale, orientation_deg)
                for a, b in zip(wi_a.reshape(-1, 3), wo_a.reshape(-1, 3))]
        return (np.asarray(flat) @ w_rgb).reshape(wi_a.shape[:-1] + (3,))
    return blurred_diffraction_per_sr(tables, wi_a, wo_a, lam, units, texel_subsamples, period_scale, orientation_deg) @ w_rgb


def rendered_rgb_per_sr(
    tables: "Tables",
    wi: ArrayLike,
    wo: ArrayLike,
    lam_step_nm: float = 5.0,
    units: str | None = None,
    texel_subsamples: int = 1,
    period_scale: float = 1.0,
    orientation_deg: float = 0.0,
) -> NDArray[np.float64]:
    """Expected value of the whole material for one direction pair (lobes + glossy)."""
    spec = glossy_rgb_per_sr(tables, wi, wo, units, period_scale)
    diff = rendered_diffraction_rgb_per_sr(
        tables, wi, wo, lam_step_nm, units=units, texel_subsamples=texel_subsamples,
        period_scale=period_scale, orientation_deg=orientation_deg,
    )
    return diff + spec


def material_rgb_per_sr(
    tables: "Tables",
    wi: ArrayLike,
    wo: ArrayLike,
    units: str | None = None,
    period_scale: float = 1.0,
    orientation_deg: float = 0.0,
    strength: float = 1.0,
) -> NDArray[np.float64]:
    """The material's BRDF against a white D65 light (1/sr, linear Rec.709): what both shading paths estimate.

    The diffraction with the scattering blur summed order by order
    (:func:`rendered_diffraction_rgb_per_sr`) over the visible range at 1 nm
    (the CIE tables' step), plus the glossy highlight.  The lobes draw it;
    the direct-light path approximates it by its table (:func:`direct_rgb_per_sr`:
    bilinear over s, 2 nm, the smooth-spectrum form of the blur).
    ``period_scale`` c and ``orientation_deg`` ψ: the structure scaled
    laterally by c and turned by ψ (the shader's Period Scale and Orientation
    inputs; module docstring).  ``strength``: the node's Strength, a gain on
    the diffraction (the glossy's loss: :func:`loss_strength`).
    """
    diff = rendered_diffraction_rgb_per_sr(tables, wi, wo, 1.0, units, 1, period_scale, orientation_deg)
    return float(strength) * diff + glossy_rgb_per_sr(tables, wi, wo, units, period_scale, strength)


def diffraction_efficiency(
    tables: "Tables", wi: ArrayLike, lam_nm: ArrayLike, units: str | None = None
) -> NDArray[np.float64]:
    """Diffracted fraction ``∫ ρ_d cos θo dωo`` over the hemisphere, per wavelength (shape ``(L,)``).

    The first-order efficiency of a grating (all orders the spectrum holds).
    Exact for the piecewise-constant spectrum: ``cos θo dωo = (λ/n1)² d²f``,
    so it sums ρ_d over the texels with power whose exit direction propagates
    (|wo_xy| < 1), at the texel centres.  The scattering blur moves each
    order's energy over the propagating directions and keeps it
    (:mod:`.hemisphere_blur`; ``rayleigh-rice``), so this is also the
    efficiency of the blurred BRDF (tests/test_rcwa.py integrates that over
    the hemisphere).
    """
    wi = np.asarray(wi, dtype=np.float64).reshape(3)
    lam = np.atleast_1d(np.asarray(lam_nm, dtype=np.float64))
    fxy, psd, cell = tables.nonzero_texels(units)
    out = np.zeros(lam.size)
    if wi[2] <= 0 or fxy.shape[0] == 0:
        return out
    for li, lam_nm_i in enumerate(lam):
        scale = lam_nm_i * 1e-9 / tables.n1
        xy = -wi[:2] - scale * fxy  # wo_xy for frequency f: −(wi + wo)_xy = λ f / n1
        r2 = np.sum(xy * xy, axis=1)
        ok = r2 < 1.0
        if not ok.any():
            continue
        wo = np.concatenate([xy[ok], np.sqrt(1.0 - r2[ok])[:, None]], axis=1)
        rho = diffraction_factor(wi, wo, [lam_nm_i], tables.n1, tables.n2, tables.model)[:, 0] * psd[ok]
        out[li] = float(np.sum(rho) * scale * scale * cell)
    return out
