"""Diffraction tables of a scan: :func:`build_tables`, and the one place to import table code from.

The work is done in one module per job:

* :mod:`.table_layout`: what a folder holds, the format number, :class:`Tables`;
* :mod:`.alias`: the alias table the lobes sample texels with;
* :mod:`.direct_table`: L(s), the direct path's table, and the relative units set from it;
* :mod:`.reach`: which wavelengths can diffract in the medium;
* :mod:`.table_io`: EXR files, manifest, crash-safe write, verified load;
* :mod:`.table_cache`: cache key and cache folder names.

This module re-exports their public names (``from .tables import load_tables``
keeps working).
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import __version__
from .alias import alias_buckets, build_alias_table
from .brdf import blinn_phong_to_beckmann, direct_path_geometry, r0_from_ior, specular_per_sr
from .detect import Periodicity, detect_period
from .direct_table import (
    DIRECT_LAM_STEP_NM,
    RELATIVE_PEAK_MAX_THETA_DEG,
    RELATIVE_RULE,
    build_direct_table,
    direct_table_resolution,
    relative_energy_cap_m4,
    relative_scale_m4,
)
from .errors import UserError
from .first_order import first_order_check, white_furnace
from .heightfield import HeightField, check_plausible_heights, check_plausible_scan
from .limits import check, check_band, check_build_memory
from .hemisphere_blur import blur_levels_table, level_scales
from .params import VISIBLE_NM, BuildParams, default_period_std_m
from .reach import (REACH_POWER_FRACTION, VISIBLE_WEIGHT_FRACTION, reach_at_scale, reach_over_scales, reach_summary,
                    retro_reach_visible, visible_reach)
from .spectrum import compute_spectrum, power_band_per_m
from .table_cache import cache_folder, cache_key
from .table_io import (  # noqa: F401  (_write_exr: tests patch it through table_io)
    TABLE_FILES,
    _write_exr,
    check_table_target,
    load_tables,
    read_exr,
    read_manifest,
    tables_up_to_date,
    verify_tables,
    write_tables,
)
from .table_layout import DEFAULT_GLOSSY_EXPONENT, LOBE_ALPHA, TABLES_FORMAT, UNITS, Progress, Tables

__all__ = [
    "Tables",
    "build_alias_table",
    "alias_buckets",
    "build_direct_table",
    "build_tables",
    "write_tables",
    "load_tables",
    "read_manifest",
    "read_exr",
    "verify_tables",
    "tables_up_to_date",
    "check_table_target",
    "TABLE_FILES",
    "cache_key",
    "cache_folder",
    "relative_scale_m4",
    "relative_energy_cap_m4",
    "RELATIVE_RULE",
    "RELATIVE_PEAK_MAX_THETA_DEG",
    "DIRECT_LAM_STEP_NM",
    "LOBE_ALPHA",
    "DEFAULT_GLOSSY_EXPONENT",
    "UNITS",
    "TABLES_FORMAT",
    "reach_at_scale",
    "reach_over_scales",
    "reach_summary",
    "visible_reach",
    "REACH_POWER_FRACTION",
    "VISIBLE_WEIGHT_FRACTION",
    "direct_table_resolution",
    "MIN_BAND_RMS_M",
]

#: What the manifest's ``band.power`` says of the layer blur (``spectrum._layer_blur``).
LAYER_BLUR_POWER_RULE = (
    "in-band power after the layer blur and the second band-pass equals the band's power without the blur "
    "(the blurred spectrum rescaled by 1 / layer_blur_kept); band_rms_m is the scan's RMS in the band"
)

#: Band RMS below this (a femtometre, 10⁴ under any AFM's noise floor) is rounding
#: residue of the levelling (flat, constant or planar scans), not structure: no power.
MIN_BAND_RMS_M = 1e-15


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
    check_plausible_scan(hf)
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
    alias = alias_buckets(build_alias_table(spectrum))
    report(0.9, "direct-light table")
    glossy_alpha = blinn_phong_to_beckmann(glossy_exponent)
    # L(s) is linear in the PSD scale: build it once at the band-RMS scale, then set the
    # relative scale by the paper's rule (peak = planar reflectance) and rescale.  Period scales
    # up to c_max read c² L(c s) with |c s| ≤ 2 c_max: the table covers that disk at the texel
    # pitch direct_resolution gives over |s| ≤ 2.  The scattering blur is a fixed width α in s
    # for every λ (hemisphere_blur): L(s) is blurred after its spectral sum, once per level of
    # period scale (c² L(c s) blurred by α is c² (G_{cα} * L)(c s)).
    band_rms_scale = scales["relative"]
    direct_s_max = 2.0 * params.period_scale_max
    direct_n = direct_table_resolution(params)
    blur_alpha = params.scatter_blur_s
    levels = level_scales(params.period_scale_max)
    unblurred = build_direct_table(
        spectrum, spec.f_max_per_m, band_rms_scale, params.medium_ior, direct_n,
        DIRECT_LAM_STEP_NM, s_max=direct_s_max, model=model,
    )
    direct = blur_levels_table(unblurred, direct_s_max, blur_alpha, levels)
    del unblurred
    rel_info: dict[str, object] = {"rule": "no power"}
    no_power = {"diffraction_visible": False, "reachable_nm": None, "f_min_power_per_m": None}
    reach = visible_reach(spec, params.medium_ior) if scales["physical"] > 0 else no_power
    if band_rms_scale > 0:
        unit = direct.astype(np.float64) / band_rms_scale
        k1 = min(range(len(levels)), key=lambda k: abs(levels[k] - 1.0))
        n1, n2 = params.medium_ior, params.material_ior
        normal = np.array([0.0, 0.0, 1.0])
        planar = float(specular_per_sr(normal, normal, glossy_alpha, n1, n2, model))
        cap = relative_energy_cap_m4(float(spectrum.sum()) * spec.texel_per_m**2, n1) if model == "rayleigh-rice" else None
        scales["relative"], rel_info = relative_scale_m4(
            unit[k1 * direct_n:(k1 + 1) * direct_n],
            lambda wi, wo: direct_path_geometry(wi, wo, n1, n2, model, blur_alpha)[0], planar, band_rms_scale,
            s_max=direct_s_max, energy_cap_m4=cap,
            retro_visible=retro_reach_visible(reach["f_min_power_per_m"], n1, RELATIVE_PEAK_MAX_THETA_DEG))
        direct = np.where(np.isfinite(unit * scales[units]), unit * scales[units], 0.0).astype(np.float32)
    scan_hash = hf.content_hash()
    band_rms = math.sqrt(max(variance, 0.0))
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
            "band_rms_m": band_rms,
            "layer_blur_kept": spec.layer_blur_kept,
            "power": LAYER_BLUR_POWER_RULE,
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
            "scatter_blur_s": blur_alpha,
            "scatter_blur": "Gaussian of sigma scatter_blur_s in the projected disk of directions, every wavelength, "
                            "normalised over the propagating directions (Rayleigh-Rice: each order keeps its energy)",
        },
        "direct": {
            "resolution": direct_n,
            "s_max": direct_s_max,
            "period_scale_max": params.period_scale_max,
            "blur_levels": levels,
            "blur_sigma_s": [c * blur_alpha for c in levels],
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
    tables = Tables(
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
    report(0.95, "white furnace")
    furnace = white_furnace(tables, units) if model == "rayleigh-rice" else None
    manifest["first_order"] = first_order_check(band_rms, params.medium_ior, furnace, model)
    manifest["seconds"] = time.perf_counter() - t0
    report(1.0, "tables done")
    return tables
