"""Hue of the tube's diffraction flanks per model and medium: the measurement behind docs/models_tube.png.

Renders the scene of ``bench/model_images.py`` (the egg-sac-like tube, point
light at the camera, same light and samples) to linear EXR, takes the flank
pixels (the outer fifth of the tube's height on each side, the middle 60 % of
its length, where the glossy highlight does not reach) and reports the
dominant wavelength (CIE 1931 2°, D65 white point, colour-science) of their
mean linear Rec.709 colour, the 10th–90th percentile of the per-pixel dominant
wavelength (pixels above 5 % of the flank's 99th-percentile luminance: a few grazing rim pixels must not set it), and the mean
luminance of the flanks relative to the highlight's peak, the fraction of the
panel's pixels clipped in the PNG (a channel ≥ 1), and per model the flanks'
mean luminance in air over that in water (same light, same units: the
"no colour in air" figure of the ``periodic-190`` band).  A negative dominant
wavelength is colour-science's complementary (purple) one.

Usage: ``.venv/bin/python bench/flank_hue.py [--band egg-sac|periodic-190] [--units relative|physical] [--light W]
[--samples 16] [--resolution 240x180] | tail -1``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import _bootstrap  # noqa: E402

_bootstrap.load()
import colour  # noqa: E402

from model_images import BANDS, MEDIA, MODELS, render_panel  # noqa: E402  (bench/ is on sys.path: the script's own folder)
from structcolor.addon import render_cli  # noqa: E402
D65_XY = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]


def flank_pixels(rgb: np.ndarray) -> tuple[np.ndarray, float]:
    """Linear RGB of the flank pixels (N, 3) and the highlight's peak luminance."""
    lum = rgb @ np.array([0.2126, 0.7152, 0.0722])
    obj = lum > 1e-6
    rows, cols = np.nonzero(obj)
    r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    h, w = r1 - r0, c1 - c0
    band = max(int(round(0.2 * h)), 1)
    cs = slice(c0 + int(0.2 * w), c1 - int(0.2 * w))
    flank = np.concatenate([rgb[r0:r0 + band, cs].reshape(-1, 3), rgb[r1 - band:r1, cs].reshape(-1, 3)])
    mid = lum[r0 + band:r1 - band, cs]
    return flank, float(mid.max()) if mid.size else 0.0


def dominant_nm(rgb: np.ndarray) -> np.ndarray:
    xyz = colour.RGB_to_XYZ(rgb, colour.RGB_COLOURSPACES["ITU-R BT.709"], apply_cctf_decoding=False)
    xy = colour.XYZ_to_xy(xyz)
    return np.asarray(colour.dominant_wavelength(xy, D65_XY)[0], dtype=np.float64)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=16)
    p.add_argument("--resolution", default="240x180")
    p.add_argument("--band", default="egg-sac", choices=list(BANDS), help="model_images.py's band (egg-sac)")
    p.add_argument("--light", type=float, help="point light at the camera, W (default: the band's, model_images.BANDS)")
    p.add_argument("--units", choices=("relative", "physical"), help="override the band's units (model_images.BANDS)")
    args = p.parse_args(argv)
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for medium in MEDIA:
            for model in MODELS:
                exr = Path(tmp) / f"{medium}-{model}.exr"
                render_panel(exr, medium, model, args.samples, args.resolution, args.band, args.light, args.units)
                w, h = (int(x) for x in args.resolution.split("x"))
                rgb = render_cli._read_exr_rgb(str(exr)).reshape(h, w, 3).astype(np.float64)
                flank, peak = flank_pixels(rgb)
                mean = flank.mean(axis=0)
                lum = flank @ np.array([0.2126, 0.7152, 0.0722])
                ref = np.percentile(lum, 99.0)
                bright = flank[lum > 0.05 * ref] if ref > 0 else flank[:0]
                per_px = dominant_nm(bright) if bright.size else np.array([np.nan])
                out[f"{medium}/{model}"] = {
                    "flank_mean_rgb": mean.round(6).tolist(),
                    "dominant_nm_of_mean": float(dominant_nm(mean)),
                    "dominant_nm_p10_p50_p90": np.percentile(per_px, [10, 50, 90]).round(1).tolist(),
                    "flank_pixels_used": int(bright.shape[0]),
                    "flank_over_highlight_peak": float(np.mean(lum) / peak) if peak > 0 else None,
                    "flank_mean_luminance": float(np.mean(lum)),
                    "clipped_fraction": float(np.mean(np.any(rgb >= 1.0, axis=-1))),
                }
    for model in MODELS:
        water, air = out[f"water/{model}"]["flank_mean_luminance"], out[f"air/{model}"]["flank_mean_luminance"]
        out[f"air_over_water/{model}"] = air / water if water > 0 else None
    print(json.dumps(out))  # the last line (each render prints its own --json line before it)
    return out


if __name__ == "__main__":
    main()
