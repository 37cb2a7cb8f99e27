"""Diffraction tables: texture layout, alias table, direct-light table, manifest, crash-safe write, verification, cache.

A table folder holds::

    manifest.json     inputs, scan hash, every parameter, units, grid, constants,
                      each file's size and SHA-256 ("integrity")
    spectrum.exr      Y: power spectrum T(f) in band-mean units (mean 1 over μ±σ)
    alias.exr         RGB: (keep threshold, alias texel index, texel probability)
    rgb_weights.exr   RGB: spectral weights per nm, 380-780 nm, 401 x 1
    direct.exr        RGB: L(s), the spectral integral of the direct-light path over |s| ≤ 2

Grid (spectrum and alias): ``N x N`` texels covering ``|f_x|, |f_y| ≤ f_max``;
texel ``(row i, col j)`` is centred at ``f = (−f_max + (j+½)Δf, −f_max + (i+½)Δf)``,
so texture coordinates are ``s = (f_x + f_max)/(2 f_max)``,
``t = (f_y + f_max)/(2 f_max)`` (OSL: array row 0 is t = 0).  Flat texel index
``k = i N + j``.

PSD in m⁴ = ``T · psd_scale_m4[units]``: ``physical`` is the scan as measured,
``relative`` follows the paper's normalisation (:func:`relative_scale_m4`):
the brightest diffraction colour just saturates the planar reflectance, i.e.
at its peak (retro-reflection, θ ≤ 60°, brightest channel) the diffraction
BRDF equals the specular peak of the flat surface (light and view along the
normal).  Every scan then shows its colour at the highlight's brightness.
"""

from __future__ import annotations

import json
import math
import os
import shlex
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import __version__
from .atomic import fault_point, folder_lock, recover_folder, replace_folder
from .brdf import DEFAULT_MODEL, blinn_phong_to_beckmann, check_model, direct_geometry, direct_table_lookup, direction, r0_from_ior, specular_per_sr
from .colour_tables import rgb_weights, wavelengths_nm
from .detect import Periodicity, detect_period
from .errors import UserError, native_output_captured
from .limits import check, check_band, check_build_memory
from .filters import gaussian_blur
from .heightfield import HeightField, check_plausible_heights
from .params import MODELS, SCATTER_BLUR_REF_NM, VISIBLE_NM, BuildParams, default_period_std_m
from .spectrum import SpectrumResult, compute_spectrum, power_band_per_m, table_axis

__all__ = [
    "Tables",
    "build_alias_table",
    "build_direct_table",
    "build_tables",
    "write_tables",
    "load_tables",
    "read_manifest",
    "verify_tables",
    "tables_up_to_date",
    "check_table_target",
    "TABLE_FILES",
    "cache_key",
    "relative_scale_m4",
    "RELATIVE_RULE",
    "UNITS",
    "TABLES_FORMAT",
    "reach_at_scale",
    "reach_over_scales",
    "direct_table_resolution",
]

UNITS = ("relative", "physical")
#: Bumped when the folder layout or a formula behind a table changes (invalidates caches).
#: 5: the manifest records each file's size and SHA-256 ("integrity", issue 19; 3 and 4 are
#: taken by issues 12 and 14); 6: 5 plus issue 14's relative-units rule; 7: 6 plus issue 12's
#: diffraction model, scattering blur in frequency space, area-weighted resampling, unblurred L(s).
TABLES_FORMAT = 7
#: Largest angle from the normal of the retro-reflection geometries the relative
#: normalisation searches for the diffraction peak (grazing views would let the
#: 1/cos growth of the geometry factor set the scale).
RELATIVE_PEAK_MAX_THETA_DEG = 60.0
#: The relative-units rule, as the manifest and the README state it.
RELATIVE_RULE = (
    "relative units (the paper's normalisation): the diffraction just saturates the planar reflectance — "
    "the peak of the diffraction BRDF (retro-reflection, light at the camera, theta <= 60 deg, brightest "
    "RGB channel) equals the specular peak of the flat surface (light and view along the normal); "
    "Strength scales it from there"
)
#: Spectral step of the direct-light table's λ sum: bench/direct_table.py measured
#: mean ΔE2000 0.034 (1 nm), 0.038 (2 nm), 0.053 (3 nm), 0.089 (10 nm), 0.75 (50 nm)
#: against the 1 nm spectral sum at 256² (bilinear lookup), so 2 nm halves the
#: build time at no visible cost.
DIRECT_LAM_STEP_NM = 2.0
#: Glossy exponent of the paper's renders (Blinn–Phong).
DEFAULT_GLOSSY_EXPONENT = BuildParams.glossy_exponent
#: GGX roughness of each diffraction lobe: near-delta, because the spectrum already
#: carries the incoherent-scattering blur (spectrum.scattering_blur).  Wider lobes
#: blur a second time, anisotropically and with heavy tails, which is what made the
#: lobes and the direct table disagree (DESIGN.md §1, measured 2026-12-16).
LOBE_ALPHA = 0.01

Progress = Callable[[float, str], None]


@dataclass
class Tables:
    """Diffraction tables in memory (what a table folder holds).

    Attributes
    ----------
    spectrum
        ``(N, N)`` float64, T(f) ≥ 0, mean 1 over the pass band (0 if no power).
    f_max_per_m
        Half extent of the frequency grid (cycles/m).
    psd_scale_m4
        ``{"relative": ..., "physical": ...}``: m⁴ per unit of T.
    n1, n2
        Medium and material indices.
    manifest
        Everything else, JSON-ready.
    """

    spectrum: NDArray[np.float64]
    f_max_per_m: float
    psd_scale_m4: dict[str, float]
    n1: float
    n2: float
    units: str = "relative"
    glossy_exponent: float = DEFAULT_GLOSSY_EXPONENT
    manifest: dict = field(default_factory=dict)
    model: str = DEFAULT_MODEL
    alias: NDArray[np.float32] | None = None
    direct: NDArray[np.float32] | None = None

    @property
    def resolution(self) -> int:
        return int(self.spectrum.shape[0])

    @property
    def texel_per_m(self) -> float:
        return 2.0 * self.f_max_per_m / self.resolution

    @property
    def r0(self) -> float:
        return r0_from_ior(self.n1, self.n2)

    @property
    def glossy_alpha(self) -> float:
        return blinn_phong_to_beckmann(self.glossy_exponent)

    @property
    def direct_s_max(self) -> float:
        """Half extent of the direct table's s grid: 2 (the hemisphere) times the largest period scale it serves."""
        return float(self.manifest.get("direct", {}).get("s_max", 2.0))

    @property
    def lobe_alpha(self) -> float:
        """Roughness of the diffraction lobes (near-delta, :data:`LOBE_ALPHA`)."""
        return float(self.manifest.get("shading", {}).get("lobe_alpha", LOBE_ALPHA))

    def with_model(self, model: str | None) -> "Tables":
        """The same tables shaded with another diffraction model (``None``: unchanged)."""
        if model is None or model == self.model:
            return self
        import dataclasses

        return dataclasses.replace(self, model=check_model(model))

    def _scale(self, units: str | None) -> float:
        u = units or self.units
        if u not in UNITS:
            raise UserError(f"units: '{u}' is not one of {', '.join(UNITS)}")
        return float(self.psd_scale_m4[u])

    def psd_m4(self, fx: ArrayLike, fy: ArrayLike, units: str | None = None) -> NDArray[np.float64]:
        """PSD (m⁴) at frequencies (cycles/m): the texel holding f, 0 off the grid."""
        fx = np.asarray(fx, dtype=np.float64)
        fy = np.asarray(fy, dtype=np.float64)
        n = self.resolution
        df = self.texel_per_m
        j = np.floor((fx + self.f_max_per_m) / df)
        i = np.floor((fy + self.f_max_per_m) / df)
        inside = (i >= 0) & (i < n) & (j >= 0) & (j < n)
        ii = np.where(inside, i, 0).astype(np.int64)
        jj = np.where(inside, j, 0).astype(np.int64)
        return np.where(inside, self.spectrum[ii, jj], 0.0) * self._scale(units)

    def nonzero_texels(self, units: str | None = None) -> tuple[NDArray, NDArray, float]:
        """Centres (K, 2) as (f_x, f_y), PSD (K,) in m⁴ and texel area (m⁻²) of texels with power."""
        c = table_axis(self.resolution, self.f_max_per_m)
        i, j = np.nonzero(self.spectrum > 0)
        fxy = np.stack([c[j], c[i]], axis=1)
        return fxy, self.spectrum[i, j] * self._scale(units), self.texel_per_m**2


#: Rounds of bulk pairing before the few texels left go through Vose's loop.
_ALIAS_BULK_ROUNDS = 64


def _pair_in_bulk(scaled: NDArray[np.float64], threshold: NDArray[np.float64], alias: NDArray[np.int64]) -> None:
    """Vose's pairing of light (< 1) and heavy (≥ 1) texels, a round at a time, in place.

    Lay the light texels' deficits (1 − s) end to end against the heavy
    texels' surpluses (s − 1): each light texel takes its whole deficit from
    the heavy one whose cumulative surplus covers the end of its deficit.  A
    heavy texel so loses at most one deficit more than its surplus, never
    below 0; if it drops under 1 it is light in the next round.  Each texel
    is settled once, as in Vose's loop, which finishes the rare remainder.
    """
    light = np.flatnonzero(scaled < 1.0)
    heavy = np.flatnonzero(scaled >= 1.0)
    for _ in range(_ALIAS_BULK_ROUNDS):
        if light.size == 0 or heavy.size == 0:
            break
        surplus = np.cumsum(scaled[heavy] - 1.0)
        deficit = np.cumsum(1.0 - scaled[light])
        j = np.searchsorted(surplus, deficit * (1.0 - 1e-12), side="left")
        ok = j < heavy.size  # beyond the total surplus only by rounding: left for the loop
        if not ok.any():
            break
        k, g = light[ok], heavy[j[ok]]
        threshold[k] = scaled[k]
        alias[k] = g
        taken = np.bincount(j[ok], weights=1.0 - scaled[k], minlength=heavy.size)
        scaled[heavy] = np.maximum(scaled[heavy] - taken, 0.0)
        scaled[k] = 1.0  # settled
        dropped = scaled[heavy] < 1.0
        light = np.concatenate([light[~ok], heavy[dropped]])
        heavy = heavy[~dropped]
    # Vose's loop for what is left (plain Python lists: numpy scalars are slow).
    sc = scaled.tolist()
    small, large = light.tolist(), heavy.tolist()
    while small and large:
        k = small.pop()
        g = large[-1]
        threshold[k] = sc[k]
        alias[k] = g
        sc[g] -= 1.0 - sc[k]
        if sc[g] < 1.0:
            large.pop()
            small.append(g)
    # Leftovers are 1 up to rounding: they keep themselves.
    for k in small + large:
        threshold[k] = 1.0
        alias[k] = k


def build_alias_table(weights: NDArray[np.float64]) -> NDArray[np.float32]:
    """Walker/Vose alias table for sampling texels in proportion to ``weights``.

    Returns ``(N, N, 3)`` float32: keep threshold, alias index (exact integer
    in float32 for N ≤ 4096) and the texel's probability.  Sampling: pick
    ``k = floor(u₁ N²)``; keep it if ``u₂ < threshold[k]``, else take
    ``alias[k]``.  Texels of zero weight are never returned.  All-zero
    weights give threshold 0 and probability 0 everywhere (nothing to sample).
    """
    n_rows, n_cols = weights.shape
    w = np.asarray(weights, dtype=np.float64).ravel()
    w = np.where(np.isfinite(w) & (w > 0), w, 0.0)
    if w.max(initial=0.0) > 0:
        w = w / w.max()  # huge weights must not overflow the sum, denormal ones not lose precision
    m = w.size
    out = np.zeros((m, 3), dtype=np.float64)
    total = w.sum()
    if total <= 0 or not np.isfinite(total):
        return out.reshape(n_rows, n_cols, 3).astype(np.float32)
    prob = w / total
    scaled = prob * m
    threshold = np.ones(m)
    alias = np.arange(m, dtype=np.int64)
    _pair_in_bulk(scaled, threshold, alias)
    # A zero-weight texel with threshold 1 (rounding) must not return itself.
    zero = prob == 0
    if zero.any():
        fix = zero & (alias == np.arange(m))
        threshold[fix] = 0.0
        alias[fix] = int(np.argmax(prob))
    out[:, 0] = threshold
    out[:, 1] = alias
    out[:, 2] = prob
    return out.reshape(n_rows, n_cols, 3).astype(np.float32)


def build_direct_table(
    spectrum: NDArray[np.float64],
    f_max_per_m: float,
    psd_scale_m4: float,
    n1: float,
    resolution: int = 256,
    blur_sigma_s: float = 0.0,
    lam_step_nm: float = 1.0,
    s_max: float = 2.0,
) -> NDArray[np.float32]:
    """L(s) = Σ_λ 4π²(n1/λ)⁴ PSD(−n1 s/λ) w(λ) Δλ over the disk |s| ≤ s_max (RGB, 1/sr per unit g).

    The probed frequency is ``f = −n1 s/λ`` (:func:`.brdf.probed_frequency_per_m`),
    as in the lobe path, whose lobe of frequency f sits at s = −λ f/n1.

    With it the direct-light path needs one lookup per light:
    ``RGB = g(wi, wo) · L(s)``, ``s = (wi + wo)_xy``, g the model's λ-free
    angular factor (:func:`.brdf.direct_geometry`); L(s) itself does not
    depend on the model.
    Grid: ``resolution²`` texels over ``s ∈ [−s_max, s_max]²``, centres at
    ``−s_max + (j+½)·2 s_max/resolution``; outside the disk the value is 0.
    ``s_max = 2`` covers the hemisphere (|s| ≤ 2); a period scale c reads
    ``c² L(c s)`` (:mod:`.brdf`), so tables for scales up to c_max need
    ``s_max = 2 c_max``.

    Parameters
    ----------
    blur_sigma_s
        Gaussian blur in s units (0 = none, the default: the spectrum already
        carries the incoherent-scattering blur, in frequency space).
    """
    n = int(resolution)
    s_max = float(s_max)
    c = -s_max + (np.arange(n) + 0.5) * 2.0 * s_max / n
    sy, sx = np.meshgrid(c, c, indexing="ij")
    inside = sx * sx + sy * sy <= s_max * s_max
    lam = wavelengths_nm(lam_step_nm)
    w = rgb_weights(lam) * lam_step_nm
    nt = spectrum.shape[0]
    df = 2.0 * f_max_per_m / nt
    # Only texels whose frequency n1 s/λ holds power contribute: sort the disk
    # by |s| once, and per λ visit the slice whose radius maps into the
    # spectrum's non-zero annulus (a fraction of the disk).
    ct = -f_max_per_m + (np.arange(nt) + 0.5) * df
    fr_nonzero = np.hypot(ct[:, None], ct[None, :])[spectrum > 0]
    out = np.zeros((n * n, 3))
    if fr_nonzero.size == 0:
        return out.reshape(n, n, 3).astype(np.float32)
    f_lo, f_hi = fr_nonzero.min() - df, fr_nonzero.max() + df
    flat = np.flatnonzero(inside.ravel())
    radius = np.hypot(sx.ravel()[flat], sy.ravel()[flat])
    order = np.argsort(radius)
    flat, radius = flat[order], radius[order]
    px, py = sx.ravel()[flat], sy.ravel()[flat]
    spec_flat = np.ascontiguousarray(spectrum, dtype=np.float64).ravel()
    # Accumulate in radius order (contiguous slices), scatter to the grid once.
    acc = np.zeros((flat.size, 3))
    for li, lam_nm in enumerate(lam):
        k = n1 / (lam_nm * 1e-9)
        a, b = np.searchsorted(radius, [f_lo / k, f_hi / k])
        if a >= b:
            continue
        j = np.floor((f_max_per_m - k * px[a:b]) / df).astype(np.int64)
        i = np.floor((f_max_per_m - k * py[a:b]) / df).astype(np.int64)
        ok = (i >= 0) & (i < nt) & (j >= 0) & (j < nt)
        val = np.where(ok, spec_flat[np.where(ok, i * nt + j, 0)], 0.0) * (4.0 * np.pi**2 * k**4 * psd_scale_m4)
        acc[a:b] += val[:, None] * w[li]
    out[flat] = acc
    out = out.reshape(n, n, 3)
    if blur_sigma_s > 0:
        sigma_px = blur_sigma_s / (2.0 * s_max / n)
        for ch in range(3):
            out[..., ch] = gaussian_blur(out[..., ch], sigma_px)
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
    if not (peak_unit > 0.0 and math.isfinite(peak_unit) and planar > 0.0):
        info["rule"] = "fallback: no diffraction at retro-reflection within 60 deg (band RMS units)"
        return float(fallback_m4), info
    info["rule"] = "diffraction peak = planar peak"
    return planar / peak_unit, info


def cache_key(scan_hash: str, params: BuildParams) -> str:
    """Content hash of everything that determines a table folder."""
    import hashlib

    blob = json.dumps({"scan": scan_hash, "params": params.to_json(), "format": TABLES_FORMAT}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


#: Band RMS below this (a femtometre, 10⁴ under any AFM's noise floor) is rounding
#: residue of the levelling (flat, constant or planar scans), not structure: no power.
MIN_BAND_RMS_M = 1e-15
#: Fraction of the band's power allowed to lie below the reach radius: window
#: leakage and blur tails carry a little power to every frequency, and a
#: part in a thousand of it is no visible colour.
REACH_POWER_FRACTION = 1e-3
#: Share of a channel's spectral weight the reachable wavelengths must carry.
VISIBLE_WEIGHT_FRACTION = 1e-3


def _visible_reach(spec: SpectrumResult, n1: float) -> dict[str, object]:
    """Which visible wavelengths can diffract into the hemisphere (|s| ≤ 2) for some wi.

    The first order of frequency |f| reaches the hemisphere for λ ≤ 2 n1/|f|
    (grazing in, grazing out); the highest such λ comes from the lowest
    frequency that carries power, taken as the radius below which only
    :data:`REACH_POWER_FRACTION` of the power lies, in the spectrum before the
    scattering blur (the structure's own; the blur's tails past the reach are
    the glossy microfacets' spread, not a diffraction order).
    """
    power = spec.band_psd_m4 if spec.band_psd_m4 is not None else spec.psd_m4
    total = float(power.sum())
    if not total > 0:
        return {"diffraction_visible": False, "reachable_nm": None, "f_min_power_per_m": None}
    c = table_axis(spec.resolution, spec.f_max_per_m)
    fr = np.hypot(c[:, None], c[None, :]).ravel()
    order = np.argsort(fr)
    cum = np.cumsum(power.ravel()[order])
    k = int(np.searchsorted(cum, REACH_POWER_FRACTION * total, side="right"))
    f_min = float(fr[order][min(k, fr.size - 1)])
    # Visible means colour one can see: the reachable part of the spectrum must
    # carry at least VISIBLE_WEIGHT_FRACTION of some channel's weight (a line
    # reaching 383 nm, where the CMFs are ~0, is not visible diffraction).
    return _reach_from_f_min(f_min, n1)


def _reach_from_f_min(f_min: float, n1: float) -> dict[str, object]:
    """The ``medium`` entry for a lowest powered frequency ``f_min`` (:func:`_visible_reach`)."""
    lam_max_nm = 2.0 * n1 / max(f_min, 1e-300) * 1e9
    w = rgb_weights()
    lam = wavelengths_nm(1.0)
    reach_weight = w[lam <= lam_max_nm].sum(axis=0) / w.sum(axis=0)
    visible = bool(np.max(reach_weight) >= VISIBLE_WEIGHT_FRACTION)
    return {
        "diffraction_visible": visible,
        "reachable_nm": [VISIBLE_NM[0], float(min(lam_max_nm, VISIBLE_NM[1]))] if visible else None,
        "f_min_power_per_m": f_min,
    }


def reach_at_scale(medium: dict[str, object], n1: float, period_scale: float) -> dict[str, object]:
    """The manifest's ``medium`` entry for the structure scaled by ``period_scale`` c.

    A lateral scale c moves every frequency f to f/c (``PSD_c(f) = c² PSD(c f)``),
    so the lowest powered frequency becomes ``f_min / c`` and the longest
    wavelength that reaches the hemisphere ``c · 2 n1 / f_min``: periods scaled
    up diffract longer wavelengths.  A scan without power stays without.
    """
    from .brdf import check_period_scale

    c = check_period_scale(period_scale)
    f_min = medium.get("f_min_power_per_m")
    if not _number(f_min) or f_min <= 0:  # no power (None), or an entry that is not a frequency
        return dict(medium)
    return _reach_from_f_min(float(f_min) / c, n1)


def reach_over_scales(medium: dict[str, object], n1: float, period_scale_range: tuple[float, float]) -> dict[str, object]:
    """The ``medium`` entry for any scale in ``[lo, hi]``: the largest scale reaches the longest λ.

    For a Period Scale socket driven by a texture whose values lie in the
    range: diffraction is visible somewhere when it is at ``hi``.
    """
    lo, hi = (float(v) for v in period_scale_range)
    if not lo <= hi:
        raise UserError(f"period_scale_range: low {lo:g} is above high {hi:g}")
    return reach_at_scale(medium, n1, hi)


def reach_summary(medium: dict[str, object], n1: float, blue_nm: float = 450.0) -> str | None:
    """One line on what the medium limits, for a user; ``None`` when every visible λ can diffract.

    Parameters
    ----------
    medium
        The manifest's ``"medium"`` entry (:func:`_visible_reach`).
    n1
        Refractive index of the medium.
    blue_nm
        Wavelength whose least incidence angle is quoted.

    Notes
    -----
    The first order leaves the frequency |f| at sin θo = sin θi − λ|f|/n1, so
    it exists only for sin θi ≥ λ|f|/n1 − 1: fine structure needs oblique light.
    """
    if medium.get("f_min_power_per_m") is None:
        return "No visible diffraction: the scan has no power in the band"
    if not medium.get("diffraction_visible"):
        return "No visible diffraction in this medium: the structure is too fine for visible light here"
    lam_max = float(medium["reachable_nm"][1])
    if lam_max >= VISIBLE_NM[1]:
        return None
    f_min = float(medium["f_min_power_per_m"])

    def sin_min(lam_nm: float) -> float:
        return lam_nm * 1e-9 * f_min / n1 - 1.0

    # Quote the given blue, or violet (400 nm) when even that blue cannot diffract.
    lam_q = blue_nm if sin_min(blue_nm) < 1.0 else 400.0
    sq = sin_min(lam_q)
    if sq <= 0.0:
        where = ""
    elif sq < 1.0:
        where = f"; {lam_q:.0f} nm needs light over {math.degrees(math.asin(sq)):.0f}° from the normal"
    else:
        where = "; only at grazing light"
    return f"Only λ ≤ {lam_max:.0f} nm diffract in this medium{where}"


def build_tables(
    hf: HeightField,
    params: BuildParams,
    progress: Progress | None = None,
    units: str | None = None,
    glossy_exponent: float | None = None,
    model: str | None = None,
) -> Tables:
    """Compute all tables of a scan in memory (nothing written).

    ``units``, ``glossy_exponent`` and ``model`` override ``params.units``,
    ``params.glossy_exponent`` and ``params.model`` (the overridden values are
    what the manifest and its cache key record).

    The period defaults to the detected one when ``params.period_mean_m`` is
    ``None`` (and σ to :func:`~.params.default_period_std_m` of it when ``period_std_m`` is ``None``).
    """
    report = progress or (lambda fraction, message: None)
    t0 = time.perf_counter()
    params = params.replace(
        units=params.units if units is None else units,
        glossy_exponent=params.glossy_exponent if glossy_exponent is None else float(glossy_exponent),
        model=params.model if model is None else model,
    )
    units, glossy_exponent, model = params.units, params.glossy_exponent, params.model
    check_plausible_heights(hf)
    for px in hf.pixel_size_m:  # a file may read with 1 m steps (unit-less XYZ); tables need an AFM's scale
        check("pixel_size_m", px, f"{hf.source or hf.format}: pixel size",
              "the file's lateral unit is probably not metres; give --pixel-size")
    # the direct table's actual side: direct_resolution × period_scale_max (issue 17)
    check_build_memory(hf.source or hf.format, hf.shape, params.resolution, direct_table_resolution(params))
    if params.period_mean_m is not None and params.period_std_m is not None:
        # The band is given: detection would only fill the manifest's "detected" entry.
        period = Periodicity(float("nan"), float("nan"), 0.0)
    else:
        report(0.0, "detecting period")
        period = detect_period(hf)
    mu = params.period_mean_m if params.period_mean_m is not None else period.period_m
    if mu is None or not math.isfinite(mu):
        raise UserError(f"{hf.source or hf.format}: {period.reason or 'no periodic structure found'}; give --period-mean")
    sigma = params.period_std_m if params.period_std_m is not None else default_period_std_m(mu)
    check_band(mu, sigma, ("period-mean (detected)" if params.period_mean_m is None else "period-mean", "period-std"))
    spec = compute_spectrum(hf, params, mu, sigma, progress=lambda f, m: report(0.05 + 0.7 * f, m))
    f_lo, f_hi = spec.band_per_m
    band_area = math.pi * (f_hi**2 - f_lo**2)
    variance = spec.band_variance_m2
    mean_band = variance / band_area if band_area > 0 else 0.0
    if mean_band > 0 and math.isfinite(mean_band) and variance > MIN_BAND_RMS_M**2:
        spectrum = spec.psd_m4 / mean_band
        scales = {"physical": mean_band, "relative": params.reference_rms_m**2 / band_area}
    else:
        spectrum = np.zeros_like(spec.psd_m4)
        scales = {"physical": 0.0, "relative": 0.0}
    spectrum = np.where(np.isfinite(spectrum), spectrum, 0.0)
    report(0.8, "alias table")
    alias = build_alias_table(spectrum)
    report(0.9, "direct-light table")
    glossy_alpha = blinn_phong_to_beckmann(glossy_exponent)
    # L(s) is linear in the PSD scale: build it once at the band-RMS scale, then set the
    # relative scale by the paper's rule (peak = planar reflectance) and rescale.  No blur of
    # its own: the spectrum carries the scattering blur.  Period scales up to c_max read
    # c² L(c s) with |c s| ≤ 2 c_max: the table covers that disk at the texel pitch
    # direct_resolution gives over |s| ≤ 2 (issue 17).
    band_rms_scale = scales["relative"]
    direct_s_max = 2.0 * params.period_scale_max
    direct_n = direct_table_resolution(params)
    direct = build_direct_table(
        spectrum, spec.f_max_per_m, band_rms_scale, params.medium_ior, direct_n, 0.0,
        DIRECT_LAM_STEP_NM, s_max=direct_s_max,
    )
    rel_info: dict[str, object] = {"rule": "no power"}
    if band_rms_scale > 0:
        unit = direct.astype(np.float64) / band_rms_scale
        n1, n2 = params.medium_ior, params.material_ior
        normal = np.array([0.0, 0.0, 1.0])
        planar = float(specular_per_sr(normal, normal, glossy_alpha, n1, n2, model))
        scales["relative"], rel_info = relative_scale_m4(
            unit, lambda wi, wo: direct_geometry(wi, wo, n1, n2, model), planar, band_rms_scale, s_max=direct_s_max)
        direct = np.where(np.isfinite(unit * scales[units]), unit * scales[units], 0.0).astype(np.float32)
    no_power = {"diffraction_visible": False, "reachable_nm": None, "f_min_power_per_m": None}
    reach = _visible_reach(spec, params.medium_ior) if scales["physical"] > 0 else no_power
    scan_hash = hf.content_hash()
    manifest = {
        "structcolor_tables": TABLES_FORMAT,
        "generator": f"structcolor {__version__}",
        "cache_key": cache_key(scan_hash, params),
        "scan": {
            "source": hf.source,
            "format": hf.format,
            "channel": hf.channel,
            "content_sha256": scan_hash,
            "shape": list(hf.shape),
            "pixel_size_m": list(hf.pixel_size_m),
            "invalid_count": hf.invalid_count,
        },
        "params": params.to_json(),
        "detected": {  # NaN (no peak) written as null: the manifest is strict JSON
            k: (v if math.isfinite(v) else None)
            for k, v in (("period_m", period.period_m), ("orientation_deg", period.orientation_deg), ("prominence", period.prominence))
        },
        "band": {
            "period_mean_m": mu,
            "period_std_m": sigma,
            "band_per_m": [f_lo, f_hi],
            "band_m": [1.0 / f_hi, 1.0 / f_lo],
            "band_variance_m2": variance,
            "band_rms_m": math.sqrt(max(variance, 0.0)),
        },
        "grid": {
            "resolution": spec.resolution,
            "f_max_per_m": spec.f_max_per_m,
            "texel_per_m": spec.texel_per_m,
            "power_band_per_m": list(power_band_per_m(spectrum, spec.f_max_per_m)),  # the shader's BandLow/High
            "layout": "row i along f_y, column j along f_x, centre -f_max + (index + 0.5) * texel",
        },
        "normalisation": {
            "spectrum_units": "band mean = 1",
            "psd_scale_m4": scales,
            "units_used": units,
            "reference_rms_m": params.reference_rms_m,
            "relative_peak": rel_info,
            "spectrum_sum": float(spectrum.sum()),
            "description": {
                "physical": "PSD of the measured heights (the first-order model's absolute scale)",
                "relative": RELATIVE_RULE,
            },
        },
        "shading": {
            "n1": params.medium_ior,
            "n2": params.material_ior,
            "r0": r0_from_ior(params.medium_ior, params.material_ior),
            "glossy_exponent": glossy_exponent,
            "glossy_alpha": glossy_alpha,
            "lobe_alpha": LOBE_ALPHA,
            "model": model,
            "glossy_fresnel": "exact dielectric" if model == "rayleigh-rice" else "schlick",
            "scatter_blur_s": params.scatter_blur_s,
            "scatter_blur_per_m": params.scatter_blur_per_m,
            "scatter_blur_ref_nm": SCATTER_BLUR_REF_NM,
        },
        "direct": {
            "resolution": direct_n,
            "s_max": direct_s_max,
            "period_scale_max": params.period_scale_max,
            "blur_sigma_s": 0.0,
            "lam_step_nm": DIRECT_LAM_STEP_NM,
            "units": units,
        },
        "medium": reach,
        "diffraction_visible": reach["diffraction_visible"],
        "wavelengths_nm": [VISIBLE_NM[0], VISIBLE_NM[1], 1.0],
        "files": {
            "spectrum": "spectrum.exr",
            "alias": "alias.exr",
            "rgb_weights": "rgb_weights.exr",
            "direct": "direct.exr",
        },
        "seconds": 0.0,
    }
    manifest["seconds"] = time.perf_counter() - t0
    report(1.0, "tables done")
    return Tables(
        spectrum=spectrum,
        f_max_per_m=spec.f_max_per_m,
        psd_scale_m4=scales,
        n1=params.medium_ior,
        n2=params.material_ior,
        units=units,
        glossy_exponent=glossy_exponent,
        manifest=manifest,
        alias=alias,
        direct=direct,
        model=model,
    )


#: Table files by role: the EXR channel each holds.
TABLE_FILES: dict[str, str] = {"spectrum": "Y", "alias": "RGB", "rgb_weights": "RGB", "direct": "RGB"}


def _write_exr(path: Path, data: NDArray) -> None:
    import OpenEXR

    arr = np.ascontiguousarray(data, dtype=np.float32)
    if not np.all(np.isfinite(arr)):
        raise RuntimeError(f"refusing to write NaN/Inf into {path.name}")
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    channels = {"RGB": arr} if arr.ndim == 3 else {"Y": arr}
    OpenEXR.File(header, channels).write(str(path))


def _sha256(path: Path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_exr(path: str | os.PathLike, channel: str | None = None) -> NDArray[np.float32]:
    """Read a float EXR written by :func:`write_tables` (``(H, W)`` or ``(H, W, 3)``).

    ``channel`` (``"Y"`` or ``"RGB"``) is the one the file must hold.  What the
    OpenEXR library prints about a damaged file is captured into the one-line
    error instead of reaching the terminal.
    """
    import OpenEXR

    name = Path(path).name
    try:
        with native_output_captured() as captured, OpenEXR.File(str(path)) as f:
            ch = f.channels()
            want = [channel] if channel else ["RGB", "Y"]
            for c in want:
                if c in ch:
                    return np.asarray(ch[c].pixels, dtype=np.float32)
            keys = ", ".join(ch) or "none"
    except Exception as exc:  # OpenEXR raises its own types on damaged files
        detail = " ".join(captured.text.split())[:160] if captured.text else str(exc)
        raise UserError(f"{path}: not a readable OpenEXR table ({detail})") from exc
    raise UserError(f"{name}: channels {keys}, expected {' or '.join(want)}")


def check_table_target(out_dir: str | os.PathLike, name: str = "output folder") -> None:
    """Refuse an output that :func:`write_tables` must not replace: a file, or a folder of something else.

    A new path (its parent writable or creatable), an empty folder or a
    table folder (even a damaged one) are fine.
    """
    from .validate import check_folder_target

    out = Path(out_dir)
    if out.is_symlink() and not out.exists():
        raise UserError(f"{name}: '{out}' is a broken link")
    check_folder_target(out, name)
    if out.is_dir() and not (out / "manifest.json").exists() and any(out.iterdir()):
        raise UserError(f"{name}: '{out}' is a folder that does not hold structcolor tables; refusing to replace it (choose a new or empty folder)")


def write_tables(tables: Tables, out_dir: str | os.PathLike) -> Path:
    """Write a table folder crash-safely (:func:`.atomic.replace_folder`); returns it resolved.

    A kill at any point leaves the old folder or the new complete one (the
    next build or read restores the old one after a kill between the two
    renames) and stale temporaries are removed by the next build; two builds
    of one folder take turns.  The manifest records each file's size and
    SHA-256 (``integrity``), checked by :func:`verify_tables`.  An existing
    ``out_dir`` is replaced only when it holds tables (or nothing).
    """
    names = dict(tables.manifest.get("files") or {role: f"{role}.exr" for role in TABLE_FILES})
    arrays = {
        "spectrum": tables.spectrum,
        "alias": tables.alias if tables.alias is not None else build_alias_table(tables.spectrum),
        "rgb_weights": rgb_weights()[None, :, :],
        "direct": tables.direct,
    }
    manifest = dict(tables.manifest)

    def fill(tmp: Path) -> None:
        sha, size = {}, {}
        for role, data in arrays.items():
            if data is None:
                raise ValueError(f"write_tables: no '{role}' table to write")
            name = names[role]
            _write_exr(tmp / name, data)
            sha[name], size[name] = _sha256(tmp / name), (tmp / name).stat().st_size
            fault_point(f"file:{name}")
        manifest["files"] = names
        manifest["integrity"] = {"sha256": sha, "bytes": size}
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2, allow_nan=False), encoding="utf-8")
        fault_point("file:manifest.json")

    out = replace_folder(out_dir, fill, check_table_target)
    tables.manifest["files"], tables.manifest["integrity"] = manifest["files"], manifest["integrity"]
    return out


def _rebuild_hint(d: Path, manifest: dict | None) -> str:
    src = None
    if isinstance(manifest, dict) and isinstance(manifest.get("scan"), dict):
        src = manifest["scan"].get("source")
    if isinstance(src, str) and src and not src.startswith(("synthetic", "<")):
        return f"rebuild it: structcolor build {shlex.quote(src)} -o {shlex.quote(str(d))} (with the options it was built with)"
    return f"rebuild it: structcolor build [SCAN] -o {shlex.quote(str(d))} (with the options it was built with)"


def _recover(d: Path) -> None:
    try:
        recover_folder(d)  # a replacement a killed build left half-done
    except OSError:
        pass  # read-only location: read what is there


def read_manifest(folder: str | os.PathLike, recover: bool = True) -> dict:
    """The manifest of a table folder, with one-line errors for a missing or damaged one (no schema check)."""
    d = Path(folder)
    if recover:
        _recover(d)
    mpath = d / "manifest.json"
    if not mpath.is_file():
        what = "no such folder" if not d.exists() else "not a folder" if not d.is_dir() else "no manifest.json"
        raise UserError(f"{d}: not a structcolor table folder ({what}); build one with 'structcolor build SCAN -o {d}'")
    try:
        manifest = json.loads(mpath.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UserError(f"{mpath}: damaged manifest ({reason}); {_rebuild_hint(d, None)}") from exc
    if not isinstance(manifest, dict):
        raise UserError(f"{mpath}: damaged manifest (not a JSON object); {_rebuild_hint(d, None)}")
    return manifest


def _number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


#: Manifest entries the readers rely on: dotted path -> check.
_SCHEMA: dict[str, Callable[[object], bool]] = {
    "cache_key": lambda v: isinstance(v, str) and len(v) == 64,
    "grid.resolution": lambda v: type(v) is int and 1 <= v <= 8192,
    "grid.f_max_per_m": lambda v: _number(v) and v > 0,
    "normalisation.psd_scale_m4": lambda v: isinstance(v, dict) and set(UNITS) <= set(v) and all(_number(x) and x >= 0 for x in v.values()),
    "normalisation.units_used": lambda v: v in UNITS,
    "normalisation.spectrum_sum": lambda v: _number(v) and v >= 0,
    "shading.n1": lambda v: _number(v) and 1.0 <= v <= 4.0,
    "shading.n2": lambda v: _number(v) and 1.0 <= v <= 4.0,
    "shading.glossy_exponent": lambda v: _number(v) and v >= 0,
    "shading.glossy_alpha": lambda v: _number(v) and v > 0,
    "shading.lobe_alpha": lambda v: _number(v) and 0 < v <= 1,
    "shading.model": lambda v: v in MODELS,
    "direct.resolution": lambda v: type(v) is int and 1 <= v <= 8192,
    "direct.s_max": lambda v: _number(v) and v >= 2.0,  # 2 × the largest period scale served (issue 17)
    "shading.lobe_alpha": lambda v: _number(v) and 0 < v <= 1,  # issue 12's fields, read by Tables
    "shading.model": lambda v: v in MODELS,
    "band.period_mean_m": lambda v: _number(v) and v > 0,
    "band.period_std_m": lambda v: _number(v) and v >= 0,
    "band.band_m": lambda v: isinstance(v, list) and len(v) == 2 and all(_number(x) and x > 0 for x in v),
    "medium.reachable_nm": lambda v: v is None or (isinstance(v, list) and len(v) == 2 and all(_number(x) for x in v)),
    "diffraction_visible": lambda v: isinstance(v, bool),
    **{f"files.{role}": (lambda v: isinstance(v, str) and v.endswith(".exr") and Path(v).name == v) for role in TABLE_FILES},
}


def _lookup(manifest: dict, dotted: str) -> object:
    v: object = manifest
    for part in dotted.split("."):
        if not isinstance(v, dict) or part not in v:
            raise KeyError(dotted)
        v = v[part]
    return v


def _check_manifest(d: Path, manifest: dict) -> None:
    mpath = d / "manifest.json"
    fmt = manifest.get("structcolor_tables")
    if fmt != TABLES_FORMAT or type(fmt) is not int:
        raise UserError(f"{mpath}: tables of format {fmt!r}, this version reads format {TABLES_FORMAT}; {_rebuild_hint(d, manifest)}")
    for dotted, ok in _SCHEMA.items():
        try:
            v = _lookup(manifest, dotted)
        except KeyError:
            raise UserError(f"{mpath}: damaged manifest ('{dotted}' is missing); {_rebuild_hint(d, manifest)}") from None
        if not ok(v):
            raise UserError(f"{mpath}: damaged manifest ('{dotted}' = {v!r:.40} is invalid); {_rebuild_hint(d, manifest)}")
    integ = manifest.get("integrity")
    names = [manifest["files"][role] for role in TABLE_FILES]
    good = (
        isinstance(integ, dict) and isinstance(integ.get("sha256"), dict) and isinstance(integ.get("bytes"), dict)
        and all(isinstance(integ["sha256"].get(n), str) and type(integ["bytes"].get(n)) is int for n in names)
    )
    if not good:
        raise UserError(f"{mpath}: damaged manifest (no content hash for every table file); {_rebuild_hint(d, manifest)}")


def _expected_shape(role: str, manifest: dict) -> tuple[int, ...]:
    n = manifest["grid"]["resolution"]
    r = manifest["direct"]["resolution"]
    return {"spectrum": (n, n), "alias": (n, n, 3), "rgb_weights": (1, wavelengths_nm(1.0).size, 3), "direct": (r, r, 3)}[role]


def _verified(folder: str | os.PathLike) -> tuple[dict, dict[str, NDArray[np.float32]]]:
    """Manifest and arrays of a table folder that passed every check of :func:`verify_tables`."""
    d = Path(folder)
    _recover(d)
    with folder_lock(d, shared=True):  # a build waits: the manifest and its files are read from one folder
        return _verified_locked(d)


def _verified_locked(d: Path) -> tuple[dict, dict[str, NDArray[np.float32]]]:
    manifest = read_manifest(d, recover=False)  # recovering takes the exclusive lock: not while we share it
    _check_manifest(d, manifest)
    integ = manifest["integrity"]
    arrays: dict[str, NDArray[np.float32]] = {}
    for role, channel in TABLE_FILES.items():
        name = manifest["files"][role]
        path = d / name

        def damaged(why: str) -> UserError:
            return UserError(f"{path}: damaged table file ({why}); {_rebuild_hint(d, manifest)}")

        if not path.is_file():
            raise damaged("missing")
        size = path.stat().st_size
        if size != integ["bytes"][name]:
            raise damaged(f"{size} bytes, the manifest says {integ['bytes'][name]}")
        if _sha256(path) != integ["sha256"][name]:
            raise damaged("content differs from the SHA-256 in the manifest")
        try:
            arr = read_exr(path, channel)
        except UserError as exc:
            raise damaged(str(exc).split(": ", 1)[-1]) from exc
        want = _expected_shape(role, manifest)
        if arr.shape != want:
            raise damaged(f"shape {arr.shape}, expected {want}")
        if not np.all(np.isfinite(arr)):
            raise damaged("NaN or Inf texels")
        if arr.size and float(arr.min()) < 0.0:
            raise damaged(f"negative texels (min {float(arr.min()):.3g})")
        arrays[role] = arr
    return manifest, arrays


def verify_tables(folder: str | os.PathLike) -> dict:
    """Check a table folder before use; returns its manifest.

    Checks the manifest's format version and the entries readers rely on,
    then each EXR's size and SHA-256 against the manifest, its channel,
    shape, finiteness and sign.  A failure raises :class:`.UserError` with
    one line naming the file and how to rebuild.  A replacement left
    half-done by a killed build is recovered first.
    """
    return _verified(folder)[0]


def load_tables(folder: str | os.PathLike, units: str | None = None) -> Tables:
    """Load a table folder written by :func:`write_tables` (verified first, :func:`verify_tables`)."""
    manifest, arrays = _verified(folder)
    sh = manifest["shading"]
    return Tables(
        spectrum=arrays["spectrum"].astype(np.float64),
        f_max_per_m=float(manifest["grid"]["f_max_per_m"]),
        psd_scale_m4={k: float(v) for k, v in manifest["normalisation"]["psd_scale_m4"].items()},
        n1=float(sh["n1"]),
        n2=float(sh["n2"]),
        units=units or manifest["normalisation"]["units_used"],
        glossy_exponent=float(sh["glossy_exponent"]),
        manifest=manifest,
        alias=arrays["alias"],
        direct=arrays["direct"],
        model=sh.get("model", DEFAULT_MODEL),
    )


def tables_up_to_date(folder: str | os.PathLike, key: str) -> bool:
    """True when ``folder`` holds verified tables (:func:`verify_tables`) built with cache key ``key``."""
    try:
        manifest = read_manifest(folder)
        if manifest.get("cache_key") != key:
            return False
        verify_tables(folder)
    except UserError:
        return False
    return True
