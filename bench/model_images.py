"""Side-by-side renders of the two diffraction models: the paper's (Kirchhoff/Stam, Schlick) and the default (Rayleigh–Rice).

The egg-sac-like tube (the embedded default scan) lit by a point light at the
camera, as in the paper's Fig. 9 and ``make demo``, in water and in air; one
row per medium, paper model left, default right.  Same light, exposure, units
and sample count in every panel of an image.  Two bands of the same scan
(:data:`BANDS`), one image each:

``egg-sac`` → ``docs/models_tube.png``
    μ 230 nm, σ 72 nm (``precompute.params.EGG_SAC_IN_WATER``), relative units,
    3 kW.  This band *does* colour in air: retro-reflection diffracts
    λ = 2 n1 T sin θ, and its longest periods (μ + σ = 302 nm) reach up to
    604 nm in air near grazing; the paper model's Kirchhoff factor makes that
    bright.
``periodic-190`` → ``docs/models_tube_190nm.png``
    μ 190 nm, σ 19 nm (the paper's quasi-periodic 190 nm, 10 % spread), where
    the paper's claim lives: in air the first order leaves the hemisphere for
    λ > n1 T (1 + sin θi) ≥ 2 T only at grazing, so the longest period 209 nm
    reaches at most 418 nm (deep violet, where the eye is blind); in water
    (n1 = 1.33) up to 556 nm: blue-green flanks.  Physical units (the scan's
    measured heights, one scale in both media: the relative units' rule is set
    per medium and would compare two different surfaces), hence the 2 MW light:
    the flanks are ~3·10⁻⁴ of the highlight and the highlight clips.

Usage: ``.venv/bin/python bench/model_images.py [--band egg-sac|periodic-190|both] [--samples 16] [--resolution 240x180]``.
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
from structcolor.addon import render_cli  # noqa: E402

MODELS = ("paper", "rayleigh-rice")
MEDIA = ("water", "air")
#: The two bands of the embedded scan rendered (module docstring): render's band-pass options, its units,
#: the point light at the camera (W) and the image written.
BANDS: dict[str, dict[str, str]] = {
    "egg-sac": {"period_mean": "230nm", "period_std": "72nm", "units": "relative", "light": "3000",
                "image": "models_tube.png"},
    "periodic-190": {"period_mean": "190nm", "period_std": "19nm", "units": "physical", "light": "2e6",
                     "image": "models_tube_190nm.png"},
}


def render_panel(out: Path, medium: str, model: str, samples: int, resolution: str, band: str = "egg-sac",
                 light_w: float | None = None, units: str | None = None) -> None:
    """One panel: the tube in ``medium`` with ``model`` and ``band``, point light at the camera, written to ``out``.

    ``light_w`` and ``units`` override the band's (:data:`BANDS`)."""
    b = BANDS[band]
    light = b["light"] if light_w is None else str(light_w)
    units = units or b["units"]
    rc = render_cli.main(["-o", str(out), "--base-alpha", "0", "--mesh", "tube", "--medium", medium, "--point-at-camera", light,
                          "--samples", str(samples), "--resolution", resolution, "--model", model,
                          "--period-mean", b["period_mean"], "--period-std", b["period_std"], "--units", units,
                          "--json"])
    if rc != 0:
        raise SystemExit(f"render failed: {band} {medium} {model}")


def sheet(band: str, samples: int, resolution: str, light_w: float | None, output: Path) -> dict:
    """Render the four panels of ``band`` and write them as one image; sRGB mean and clipped fraction per panel."""
    from PIL import Image, ImageDraw

    b = BANDS[band]
    tiles, stats = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for medium in MEDIA:
            row = []
            for model in MODELS:
                png = Path(tmp) / f"{medium}-{model}.png"
                render_panel(png, medium, model, samples, resolution, band, light_w)
                img = Image.open(png).convert("RGB")
                ImageDraw.Draw(img).text((6, 4), f"{model}, {medium}, {b['period_mean']}±{b['period_std']}",
                                         fill=(255, 255, 255))
                row.append(img)
                a = np.asarray(img, dtype=np.float64) / 255.0
                stats[f"{medium}/{model}"] = {"mean_srgb": a.reshape(-1, 3).mean(axis=0).round(4).tolist(),
                                              "clipped_fraction": float(np.mean(np.any(a >= 0.999, axis=-1)))}
            tiles.append(row)
    w, h = tiles[0][0].size
    out = Image.new("RGB", (w * len(MODELS), h * len(MEDIA)))
    for r, row in enumerate(tiles):
        for c, img in enumerate(row):
            out.paste(img, (c * w, r * h))
    output.parent.mkdir(parents=True, exist_ok=True)
    out.save(output)
    return {"output": str(output), "units": b["units"], "light_w": float(light_w or b["light"]), "stats": stats}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--band", default="both", choices=[*BANDS, "both"], help="which image (default both)")
    p.add_argument("--samples", type=int, default=16)
    p.add_argument("--resolution", default="240x180")
    p.add_argument("--light", type=float, help="point light at the camera, W (default: the band's, BANDS)")
    p.add_argument("-o", "--output", help="image path (one band only; default docs/<the band's image>)")
    args = p.parse_args(argv)
    bands = list(BANDS) if args.band == "both" else [args.band]
    if args.output and len(bands) > 1:
        p.error("-o needs one --band")
    result = {band: sheet(band, args.samples, args.resolution, args.light,
                          Path(args.output) if args.output else ROOT / "docs" / BANDS[band]["image"]) for band in bands}
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main()
