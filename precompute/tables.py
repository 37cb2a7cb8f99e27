"""Diffraction tables: texture layout, alias table, direct-light table, manifest, atomic write, cache.

A table folder holds::

    manifest.json     inputs, scan hash, every parameter, units, grid, constants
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
``relative`` rescales the band-passed heights to ``reference_rms_m`` (the
paper's relative units: every scan has the same mean power in μ±σ).
"""

from __future__ import annotations

import errno
import json
import math
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import __version__
from .brdf import blinn_phong_to_beckmann, r0_from_ior
from .colour_tables import rgb_weights, wavelengths_nm
from .detect import Periodicity, detect_period
from .limits import check, check_band, check_build_memory
from .errors import UserError
from .filters import gaussian_blur
from .heightfield import HeightField, check_plausible_heights
from .params import VISIBLE_NM, BuildParams
from .spectrum import SpectrumResult, compute_spectrum, table_axis

__all__ = [
    "Tables",
    "build_alias_table",
    "build_direct_table",
    "build_tables",
    "write_tables",
    "load_tables",
    "read_manifest",
    "cache_key",
    "UNITS",
    "TABLES_FORMAT",
]

UNITS = ("relative", "physical")
#: Bumped when the folder layout or a formula behind a table changes (invalidates caches).
TABLES_FORMAT = 2
#: Spectral step of the direct-light table's λ sum: bench/direct_table.py measured
#: mean ΔE2000 0.034 (1 nm), 0.038 (2 nm), 0.053 (3 nm), 0.089 (10 nm), 0.75 (50 nm)
#: against the 1 nm spectral sum at 256² (bilinear lookup), so 2 nm halves the
#: build time at no visible cost.
DIRECT_LAM_STEP_NM = 2.0
#: Glossy exponent of the paper's renders (Blinn–Phong).
DEFAULT_GLOSSY_EXPONENT = BuildParams.glossy_exponent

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
    def lobe_alpha(self) -> float:
        """Roughness of the diffraction lobes: tied to the glossy roughness."""
        return self.glossy_alpha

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


def direct_table_blur_sigma_s(lobe_alpha: float) -> float:
    """Width (in s) of the incoherent-scattering blur folded into L(s).

    A GGX lobe of roughness α about the half vector spreads the reflected
    direction by about 2α in the projected disk near normal view; its
    Gaussian equivalent (same second moment within the core) is ~α.
    """
    return float(lobe_alpha)


def build_direct_table(
    spectrum: NDArray[np.float64],
    f_max_per_m: float,
    psd_scale_m4: float,
    n1: float,
    resolution: int = 256,
    blur_sigma_s: float = 0.0,
    lam_step_nm: float = 1.0,
) -> NDArray[np.float32]:
    """L(s) = Σ_λ 4π²(n1/λ)⁴ PSD(−n1 s/λ) w(λ) Δλ over the disk |s| ≤ 2 (RGB, 1/sr per unit g).

    The probed frequency is ``f = −n1 s/λ`` (:func:`.brdf.probed_frequency_per_m`),
    as in the lobe path, whose lobe of frequency f sits at s = −λ f/n1.

    With it the direct-light path needs one lookup per light:
    ``RGB = F(θh) q⁴/(4 cos θi cos θo) · L(s)``, ``s = (wi + wo)_xy``.
    Grid: ``resolution²`` texels over ``s ∈ [−2, 2]²``, centres at
    ``−2 + (j+½)·4/resolution``; outside the disk the value is 0.

    Parameters
    ----------
    blur_sigma_s
        Gaussian blur (in s units) standing for the lobes' incoherent
        scattering; 0 = none.
    """
    n = int(resolution)
    c = -2.0 + (np.arange(n) + 0.5) * 4.0 / n
    sy, sx = np.meshgrid(c, c, indexing="ij")
    inside = sx * sx + sy * sy <= 4.0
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
        sigma_px = blur_sigma_s / (4.0 / n)
        for ch in range(3):
            out[..., ch] = gaussian_blur(out[..., ch], sigma_px)
        out[~inside] = 0.0
    out = np.where(np.isfinite(out), np.maximum(out, 0.0), 0.0)
    return out.astype(np.float32)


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
    :data:`REACH_POWER_FRACTION` of the power lies.
    """
    power = spec.psd_m4
    total = float(power.sum())
    if not total > 0:
        return {"diffraction_visible": False, "reachable_nm": None, "f_min_power_per_m": None}
    c = table_axis(spec.resolution, spec.f_max_per_m)
    fr = np.hypot(c[:, None], c[None, :]).ravel()
    order = np.argsort(fr)
    cum = np.cumsum(power.ravel()[order])
    k = int(np.searchsorted(cum, REACH_POWER_FRACTION * total, side="right"))
    f_min = float(fr[order][min(k, fr.size - 1)])
    lam_max_nm = 2.0 * n1 / max(f_min, 1e-300) * 1e9
    # Visible means colour one can see: the reachable part of the spectrum must
    # carry at least VISIBLE_WEIGHT_FRACTION of some channel's weight (a line
    # reaching 383 nm, where the CMFs are ~0, is not visible diffraction).
    w = rgb_weights()
    lam = wavelengths_nm(1.0)
    reach_weight = w[lam <= lam_max_nm].sum(axis=0) / w.sum(axis=0)
    visible = bool(np.max(reach_weight) >= VISIBLE_WEIGHT_FRACTION)
    return {
        "diffraction_visible": bool(visible),
        "reachable_nm": [VISIBLE_NM[0], float(min(lam_max_nm, VISIBLE_NM[1]))] if visible else None,
        "f_min_power_per_m": f_min,
    }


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
) -> Tables:
    """Compute all tables of a scan in memory (nothing written).

    ``units`` and ``glossy_exponent`` override ``params.units`` and
    ``params.glossy_exponent`` (the overridden values are what the manifest
    and its cache key record).

    The period defaults to the detected one when ``params.period_mean_m`` is
    ``None`` (and σ to 30 % of it when ``period_std_m`` is ``None``).
    """
    report = progress or (lambda fraction, message: None)
    t0 = time.perf_counter()
    params = params.replace(
        units=params.units if units is None else units,
        glossy_exponent=params.glossy_exponent if glossy_exponent is None else float(glossy_exponent),
    )
    units, glossy_exponent = params.units, params.glossy_exponent
    check_plausible_heights(hf)
    for px in hf.pixel_size_m:  # a file may read with 1 m steps (unit-less XYZ); tables need an AFM's scale
        check("pixel_size_m", px, f"{hf.source or hf.format}: pixel size",
              "the file's lateral unit is probably not metres; give --pixel-size")
    check_build_memory(hf.source or hf.format, hf.shape, params.resolution, params.direct_resolution)
    if params.period_mean_m is not None and params.period_std_m is not None:
        # The band is given: detection would only fill the manifest's "detected" entry.
        period = Periodicity(float("nan"), float("nan"), 0.0)
    else:
        report(0.0, "detecting period")
        period = detect_period(hf)
    mu = params.period_mean_m if params.period_mean_m is not None else period.period_m
    if mu is None or not math.isfinite(mu):
        raise UserError(f"{hf.source or hf.format}: {period.reason or 'no periodic structure found'}; give --period-mean")
    sigma = params.period_std_m if params.period_std_m is not None else 0.3 * mu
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
    lobe_alpha = blinn_phong_to_beckmann(glossy_exponent)
    blur_s = direct_table_blur_sigma_s(lobe_alpha)
    direct = build_direct_table(
        spectrum, spec.f_max_per_m, scales[units], params.medium_ior, params.direct_resolution, blur_s,
        DIRECT_LAM_STEP_NM,
    )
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
            "layout": "row i along f_y, column j along f_x, centre -f_max + (index + 0.5) * texel",
        },
        "normalisation": {
            "spectrum_units": "band mean = 1",
            "psd_scale_m4": scales,
            "units_used": units,
            "reference_rms_m": params.reference_rms_m,
            "spectrum_sum": float(spectrum.sum()),
            "description": {
                "physical": "PSD of the measured heights (first-order Kirchhoff scale)",
                "relative": "heights rescaled so the pass band has RMS reference_rms_m (paper's relative units)",
            },
        },
        "shading": {
            "n1": params.medium_ior,
            "n2": params.material_ior,
            "r0": r0_from_ior(params.medium_ior, params.material_ior),
            "glossy_exponent": glossy_exponent,
            "glossy_alpha": lobe_alpha,
            "lobe_alpha": lobe_alpha,
        },
        "direct": {
            "resolution": params.direct_resolution,
            "s_max": 2.0,
            "blur_sigma_s": blur_s,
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
    )


def _write_exr(path: Path, data: NDArray) -> None:
    import OpenEXR

    arr = np.ascontiguousarray(data, dtype=np.float32)
    if not np.all(np.isfinite(arr)):
        raise RuntimeError(f"refusing to write NaN/Inf into {path.name}")
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    channels = {"RGB": arr} if arr.ndim == 3 else {"Y": arr}
    OpenEXR.File(header, channels).write(str(path))


def read_exr(path: str | os.PathLike) -> NDArray[np.float32]:
    """Read a float EXR written by :func:`write_tables` (``(H, W)`` or ``(H, W, 3)``)."""
    import OpenEXR

    try:
        with OpenEXR.File(str(path)) as f:
            ch = f.channels()
            if "RGB" in ch:
                return np.asarray(ch["RGB"].pixels, dtype=np.float32)
            if "Y" in ch:
                return np.asarray(ch["Y"].pixels, dtype=np.float32)
            keys = ", ".join(ch)
    except Exception as exc:  # OpenEXR raises its own types on damaged files
        raise UserError(f"{Path(path).name}: not a readable OpenEXR table ({exc})") from exc
    raise UserError(f"{Path(path).name}: unexpected channels {keys}")


def write_tables(tables: Tables, out_dir: str | os.PathLike) -> Path:
    """Write a table folder atomically: a temporary sibling, then one rename.

    An existing folder is replaced only after the new one is complete; a
    crash or kill leaves either the old folder or none, never a half one.
    """
    out = Path(out_dir).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        _write_exr(tmp / "spectrum.exr", tables.spectrum)
        _write_exr(tmp / "alias.exr", tables.alias if tables.alias is not None else build_alias_table(tables.spectrum))
        _write_exr(tmp / "rgb_weights.exr", rgb_weights()[None, :, :])
        if tables.direct is not None:
            _write_exr(tmp / "direct.exr", tables.direct)
        with open(tmp / "manifest.json", "w") as f:
            json.dump(tables.manifest, f, indent=2, allow_nan=False)
        _swap_in(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _swap_in(tmp: Path, out: Path) -> None:
    """Rename the finished ``tmp`` to ``out``, replacing an old folder.

    Two builds of one folder at once race here: the other may create ``out``
    between our check and our rename (ENOTEMPTY/EEXIST) or move it away
    (ENOENT); each is retried, and the last complete folder wins.
    """
    old = out.with_name(f".{out.name}.old-{os.getpid()}")
    for attempt in range(5):
        shutil.rmtree(old, ignore_errors=True)
        try:
            if out.exists():
                os.replace(out, old)
                os.replace(tmp, out)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(tmp, out)
            return
        except OSError as exc:
            if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOENT) or attempt == 4:
                raise


def read_manifest(folder: str | os.PathLike) -> dict:
    """The manifest of a table folder, with one-line errors for a missing or damaged one."""
    d = Path(folder)
    mpath = d / "manifest.json"
    if not mpath.is_file():
        raise UserError(f"{d}: not a structcolor table folder (no manifest.json); build it with 'structcolor build'")
    try:
        return json.loads(mpath.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise UserError(f"{mpath}: damaged manifest ({exc}); rebuild the tables") from exc


def load_tables(folder: str | os.PathLike, units: str | None = None) -> Tables:
    """Load a table folder written by :func:`write_tables`."""
    d = Path(folder)
    manifest = read_manifest(d)
    if manifest.get("structcolor_tables") != TABLES_FORMAT:
        raise UserError(f"{d}: tables of format {manifest.get('structcolor_tables')} (this version reads {TABLES_FORMAT}); rebuild them")
    spectrum = read_exr(d / manifest["files"]["spectrum"]).astype(np.float64)
    alias = read_exr(d / manifest["files"]["alias"])
    direct_file = d / manifest["files"].get("direct", "direct.exr")
    direct = read_exr(direct_file) if direct_file.is_file() else None
    sh = manifest["shading"]
    return Tables(
        spectrum=spectrum,
        f_max_per_m=float(manifest["grid"]["f_max_per_m"]),
        psd_scale_m4={k: float(v) for k, v in manifest["normalisation"]["psd_scale_m4"].items()},
        n1=float(sh["n1"]),
        n2=float(sh["n2"]),
        units=units or manifest["normalisation"]["units_used"],
        glossy_exponent=float(sh["glossy_exponent"]),
        manifest=manifest,
        alias=alias,
        direct=direct,
    )


def tables_up_to_date(folder: str | os.PathLike, key: str) -> bool:
    """True when ``folder`` holds complete tables built with cache key ``key``."""
    d = Path(folder)
    try:
        manifest = json.loads((d / "manifest.json").read_text())
    except (OSError, json.JSONDecodeError):
        return False
    if manifest.get("cache_key") != key or manifest.get("structcolor_tables") != TABLES_FORMAT:
        return False
    return all((d / name).is_file() for name in manifest.get("files", {}).values())
