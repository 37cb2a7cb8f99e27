"""Side-by-side renders of the two diffraction models: the paper's (Kirchhoff/Stam, Schlick) and the default (Rayleigh–Rice).

The egg-sac-like tube (the embedded default scan, μ 230 nm, σ 72 nm) lit by a
point light at the camera, as in the paper's Fig. 9 and ``make demo``, in
water and in air; one row per medium, paper model left, default right.
Same light, exposure and sample count in every panel.  Writes
``docs/models_tube.png``.

Usage: ``.venv/bin/python bench/model_images.py [--samples 16] [--resolution 240x180]``.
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


def render_panel(out: Path, medium: str, model: str, samples: int, resolution: str, light_w: float) -> None:
    """One panel: the tube in ``medium`` with ``model``, point light at the camera, written to ``out``."""
    rc = render_cli.main(["-o", str(out), "--mesh", "tube", "--medium", medium, "--point-at-camera", str(light_w),
                          "--samples", str(samples), "--resolution", resolution, "--model", model, "--json"])
    if rc != 0:
        raise SystemExit(f"render failed: {medium} {model}")


def main(argv: list[str] | None = None) -> Path:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=16)
    p.add_argument("--resolution", default="240x180")
    p.add_argument("--light", type=float, default=3000.0, help="point light at the camera, W (the docs image's; make demo now uses 18 kW)")
    p.add_argument("-o", "--output", default=str(ROOT / "docs" / "models_tube.png"))
    args = p.parse_args(argv)
    from PIL import Image, ImageDraw

    tiles, stats = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for medium in MEDIA:
            row = []
            for model in MODELS:
                png = Path(tmp) / f"{medium}-{model}.png"
                render_panel(png, medium, model, args.samples, args.resolution, args.light)
                img = Image.open(png).convert("RGB")
                ImageDraw.Draw(img).text((6, 4), f"{model}, {medium}", fill=(255, 255, 255))
                row.append(img)
                a = np.asarray(img, dtype=np.float64) / 255.0
                stats[f"{medium}/{model}"] = {"mean_srgb": a.reshape(-1, 3).mean(axis=0).round(4).tolist(),
                                              "clipped_fraction": float(np.mean(np.any(a >= 0.999, axis=-1)))}
            tiles.append(row)
    w, h = tiles[0][0].size
    sheet = Image.new("RGB", (w * len(MODELS), h * len(MEDIA)))
    for r, row in enumerate(tiles):
        for c, img in enumerate(row):
            sheet.paste(img, (c * w, r * h))
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(out)
    print(json.dumps({"output": str(out), "stats": stats}))
    return out


if __name__ == "__main__":
    main()
