"""The direct-light table L(s): the spectral integral behind the direct path's one lookup per light.

Also the paper's relative units, whose scale is set from L(s) (:func:`relative_scale_m4`),
capped by energy (:func:`relative_energy_cap_m4`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numpy.typing import NDArray

from .brdf import DEFAULT_MODEL, direct_table_lookup, direction, spectral_prefactor
from .colour_tables import rgb_weights, wavelengths_nm
from .params import VISIBLE_NM, BuildParams

__all__ = [
    "build_direct_table",
    "direct_table_resolution",
    "relative_scale_m4",
    "relative_energy_cap_m4",
    "RELATIVE_RULE",
    "RELATIVE_PEAK_MAX_THETA_DEG",
    "DIRECT_LAM_STEP_NM",
]

#: Largest angle from the normal of the retro-reflection geometries the relative
#: normalisation searches for the diffraction peak (grazing views would let the
#: 1/cos growth of the geometry factor set the scale).
RELATIVE_PEAK_MAX_THETA_DEG = 60.0
#: The relative-units rule, as the manifest and the README state it.
RELATIVE_RULE = (
    "relative units (the paper's normalisation): the diffraction just saturates the planar reflectance — "
    "the peak of the diffraction BRDF (retro-reflection, light at the camera, theta <= 60 deg, brightest "
    "RGB channel) equals the specular peak of the flat surface (light and view along the normal); "
    "Strength scales it from there. Energy wins over that rule: the scale is capped where the glossy's "
    "total integrated scatter (4 pi n1 sigma / lambda)^2 reaches 1 at normal incidence and 380 nm, so glossy + "
    "diffraction stay within the Fresnel reflectance (the manifest's relative_peak says whether the cap "
    "applied and the diffraction peak over the planar peak it leaves: peak_over_planar). Where by the grating "
    "equation no visible wavelength reaches retro-reflection within 60 deg (a 190 nm band in air), the band's "
    "heights are scaled to reference_rms_m instead (relative_peak.rule: fallback)"
)
#: Spectral step of the direct-light table's λ sum: bench/direct_table.py measured
#: mean ΔE2000 0.034 (1 nm), 0.038 (2 nm), 0.053 (3 nm), 0.089 (10 nm), 0.75 (50 nm)
#: against the 1 nm spectral sum at 256² (bilinear lookup), so 2 nm halves the
#: build time at no visible cost.
DIRECT_LAM_STEP_NM = 2.0
#: Wavelengths summed in float32 before :func:`build_direct_table` adds them in float64.
_LAM_BLOCK = 16
#: Texel columns per matrix product: 3 × 16 × 4096 stays under OpenBLAS's threshold for threading.
_GEMM_CHUNK = 4096


def build_direct_table(
    spectrum: NDArray[np.float64],
    f_max_per_m: float,
    psd_scale_m4: float,
    n1: float,
    resolution: int = 256,
    lam_step_nm: float = 1.0,
    s_max: float = 2.0,
    model: str = DEFAULT_MODEL,
) -> NDArray[np.float32]:
    """L(s) = Σ_λ K(λ) PSD(−n1 s/λ) w(λ) Δλ over the disk |s| ≤ s_max (RGB, 1/sr per unit g).

    K(λ) is the model's λ-weight (:func:`.brdf.spectral_prefactor`): 4π²(n1/λ)⁴
    for ``rayleigh-rice``, the paper's 4π²(n1/λ)²(n1/λ_ref)² for ``paper``.

    The probed frequency is ``f = −n1 s/λ`` (:func:`.brdf.probed_frequency_per_m`),
    as in the lobe path, whose lobe of frequency f sits at s = −λ f/n1.

    With it the direct-light path needs one lookup per light:
    ``RGB = g(wi, wo) · L(s)``, ``s = (wi + wo)_xy``, g the model's λ-free
    angular factor (:func:`.brdf.direct_geometry`); L(s) depends on the
    model through K(λ) only.
    Grid: ``resolution²`` texels over ``s ∈ [−s_max, s_max]²``, centres at
    ``−s_max + (j+½)·2 s_max/resolution``; outside the disk the value is 0.
    ``s_max = 2`` covers the hemisphere (|s| ≤ 2); a period scale c reads
    ``c² L(c s)`` (:mod:`.brdf`), so tables for scales up to c_max need
    ``s_max = 2 c_max``.  Unblurred: the scattering blur is applied to the
    table afterwards, per period-scale level (:func:`.hemisphere_blur.blur_levels_table`).
    """
    n = int(resolution)
    s_max = float(s_max)
    c = -s_max + (np.arange(n) + 0.5) * 2.0 * s_max / n
    inside = c[:, None] ** 2 + c[None, :] ** 2 <= s_max * s_max  # row i: s_y = c[i]; column j: s_x = c[j]
    lam = wavelengths_nm(lam_step_nm)
    w = rgb_weights(lam) * lam_step_nm
    nt = spectrum.shape[0]
    df = 2.0 * f_max_per_m / nt
    nz_i, nz_j = np.nonzero(spectrum > 0)
    if nz_i.size == 0:
        return np.zeros((n, n, 3), dtype=np.float32)
    ct = -f_max_per_m + (np.arange(nt) + 0.5) * df
    f_hi = np.hypot(ct[nz_i], ct[nz_j]).max() + df
    # The probed texel is separable: row i(λ, s_y) and column j(λ, s_x), so each λ is one
    # outer gather spec[i, j] (no per-texel index arithmetic).  Off-grid indices point at a
    # zero row/column appended to the spectrum.  Rows and columns with |n1 s/λ| beyond the
    # highest powered frequency (+1 texel) read only zeros and are skipped: a λ visits the
    # centred square |s_x|, |s_y| ≤ f_hi λ/n1 (a block of λ the square of its longest λ).
    padded = np.zeros((nt + 1, nt + 1), dtype=np.float32)
    padded[:nt, :nt] = spectrum
    k_all = n1 / (lam * 1e-9)
    if model == DEFAULT_MODEL:  # written as before the paper's weight existed: the default table is bitwise unchanged
        coef = (4.0 * np.pi**2 * psd_scale_m4) * k_all[:, None] ** 4 * w  # (λ, RGB)
    else:
        coef = psd_scale_m4 * spectral_prefactor(lam, n1, model)[:, None] * w
    # Gathers and products in float32 (the spectrum is stored in float32 anyway; 3x faster
    # than float64 here: L(s) moves by < 2e-7 of its peak); each block's sum is added in
    # float64.
    coef_t = np.ascontiguousarray(coef.T, dtype=np.float32)  # (RGB, λ)

    def partial(blocks: range) -> NDArray[np.float64]:
        planes = np.zeros((3, n, n))
        for start in blocks:
            ks = k_all[start:start + _LAM_BLOCK]
            # the block's square is set by its smallest k (longest λ); symmetric about s = 0
            half = int(np.count_nonzero(np.abs(c[: n // 2]) * ks.min() < f_hi))
            lo, hi = n // 2 - half, n - n // 2 + half
            if hi <= lo:
                continue
            m = hi - lo
            idx = np.floor((f_max_per_m - ks[:, None] * c[None, lo:hi]) / df).astype(np.int64)
            idx[(idx < 0) | (idx >= nt)] = nt
            g = np.empty((ks.size, m * m), dtype=np.float32)
            for b in range(ks.size):
                g[b] = padded[idx[b]][:, idx[b]].ravel()
            # (RGB, λ) @ (λ, texels) in column chunks small enough that OpenBLAS runs each
            # on the calling thread (its own threads made one large product 10-100x slower
            # on a busy 2-core machine).
            acc = np.empty((3, m * m), dtype=np.float32)
            cw = coef_t[:, start:start + ks.size]
            for s0 in range(0, m * m, _GEMM_CHUNK):
                np.matmul(cw, g[:, s0:s0 + _GEMM_CHUNK], out=acc[:, s0:s0 + _GEMM_CHUNK])
            planes[:, lo:hi, lo:hi] += acc.reshape(3, m, m)
        return planes

    # Two fixed halves of the blocks (NumPy and OpenBLAS release the GIL), summed
    # in one order: the table does not depend on how many cores ran them.
    starts = range(0, lam.size, _LAM_BLOCK)
    with ThreadPoolExecutor(max_workers=2) as pool:
        first, second = pool.map(partial, (starts[0::2], starts[1::2]))
    out = first + second
    out = np.ascontiguousarray(out.transpose(1, 2, 0))
    out[~inside] = 0.0
    out = np.where(np.isfinite(out), np.maximum(out, 0.0), 0.0)
    return out.astype(np.float32)


def direct_table_resolution(params: BuildParams) -> int:
    """Texels per side of the direct table: ``direct_resolution`` per 4 units of s, over ``2·2 c_max``."""
    return int(math.ceil(params.direct_resolution * params.period_scale_max - 1e-9))


def relative_scale_m4(
    direct_unit: NDArray,
    geometry: Callable[[NDArray, NDArray], NDArray],
    planar_peak_per_sr: float,
    fallback_m4: float,
    s_max: float = 2.0,
    energy_cap_m4: float | None = None,
    retro_visible: bool = True,
) -> tuple[float, dict[str, object]]:
    """PSD scale (m⁴ per unit of T) of the paper's relative units: diffraction peak = planar peak.

    Parameters
    ----------
    direct_unit
        The direct-light table L(s) built with a PSD scale of 1 m⁴ per unit of T
        (it is linear in the scale).
    geometry
        The λ-free angular factor g(ωi, ωo) of the direct path
        (:func:`.brdf.direct_geometry` of the model the tables shade with).
    planar_peak_per_sr
        The brightest value the flat surface reflects: its specular BRDF with
        light and view along the normal (:func:`.brdf.specular_per_sr`).
    fallback_m4
        Returned when no visible diffraction reaches a retro-reflection geometry
        with θ ≤ :data:`RELATIVE_PEAK_MAX_THETA_DEG` (band-RMS units instead).
    s_max
        Half extent of ``direct_unit``'s s grid (2 c_max for tables serving period
        scales up to c_max; the rule is set at scale 1).
    energy_cap_m4
        The largest scale energy allows (:func:`relative_energy_cap_m4`); the
        peak rule yields to it (``None``: no cap, the paper model).
    retro_visible
        Whether the structure's own spectrum reaches a visible wavelength at
        retro-reflection within θ ≤ :data:`RELATIVE_PEAK_MAX_THETA_DEG`
        (:func:`.reach.retro_reach_visible`, the grating equation).  If not,
        whatever ``direct_unit`` holds there is the blur's tail at the CMFs'
        violet end, and scaling it to the planar peak would multiply the
        diffraction by ~10⁸ (the paper model, a 190 nm band in air): the
        fallback is used.

    Returns
    -------
    scale, info
        The scale and what it was set from (the planar peak in 1/sr, the
        diffraction peak's θ, φ).

    Notes
    -----
    The diffraction BRDF of the direct path is ``g(ωi, ωo) · L(s)``
    (:func:`.brdf.direct_diffraction_rgb_per_sr`); at retro-reflection
    ``ωi = ωo = ω``, ``s = 2 ω_xy``.  Its largest channel, maximised over ω,
    is set equal to ``planar_peak_per_sr``.
    """
    theta = np.linspace(0.0, RELATIVE_PEAK_MAX_THETA_DEG, 61)
    phi = np.linspace(0.0, 360.0, 145)[:-1]
    tt, pp = np.meshgrid(theta, phi, indexing="ij")
    w = direction(tt, pp)
    diff = np.asarray(geometry(w, w))[..., None] * direct_table_lookup(direct_unit, 2.0 * w[..., :2], s_max)
    peak_map = diff.max(axis=-1)
    k = int(np.argmax(peak_map))
    peak_unit = float(peak_map.ravel()[k])
    planar = float(planar_peak_per_sr)
    info: dict[str, object] = {"planar_peak_per_sr": planar, "peak_theta_deg": float(tt.ravel()[k]),
                               "peak_phi_deg": float(pp.ravel()[k])}
    if not (retro_visible and peak_unit > 0.0 and math.isfinite(peak_unit) and planar > 0.0):
        info["rule"] = "fallback: no diffraction at retro-reflection within 60 deg (band RMS units)"
        return float(fallback_m4), info
    scale = planar / peak_unit
    info["rule"] = "diffraction peak = planar peak"
    if energy_cap_m4 is not None and scale > energy_cap_m4:
        info["rule"] = "energy cap: total integrated scatter 1 at normal incidence, 380 nm (the peak rule yields)"
        info["peak_rule_scale_m4"] = scale
        scale = float(energy_cap_m4)
    info["peak_over_planar"] = scale * peak_unit / planar
    return scale, info


def relative_energy_cap_m4(variance_per_unit_m2: float, n1: float) -> float:
    """Largest relative PSD scale (m⁴ per unit of T) that keeps glossy + diffraction within the Fresnel reflectance.

    The glossy loses the total integrated scatter ``TIS = (4π n1 σ cos θ/λ)²``
    (:func:`.brdf.specular_loss`); the scale at which TIS reaches 1 at normal
    incidence and the shortest visible wavelength is where the diffraction
    has taken the whole specular reflection.  Beyond it the diffraction would
    add energy the glossy can no longer give up (the white furnace of
    tests/test_physics.py fails), so relative units stop there:
    ``σ² = (λ_min / (4π n1))²``.  ``variance_per_unit_m2`` is ``∫ T d²f``
    (the spectrum's sum × texel area).
    """
    if not (variance_per_unit_m2 > 0.0 and math.isfinite(variance_per_unit_m2)):
        return math.inf
    sigma_m = VISIBLE_NM[0] * 1e-9 / (4.0 * math.pi * n1)
    return sigma_m * sigma_m / variance_per_unit_m2
