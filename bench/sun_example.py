"""The README's sun example, side by side (docs/sun_example.png).

Left: the command the README quotes, on the grooves' detected period (2.88 µm);
right: the same render of tables built on the grooves' second harmonic
(``build --period-mean 1.43um``, the band the detector chose before issue 13).
Top row the renders, bottom row the highlight's neighbourhood enlarged 3×.
Prints each render's mean RGB.

Usage: ``.venv/bin/python bench/sun_example.py [-o docs/sun_example.png]`` (≈ 30 s).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCAN = str(Path(os.environ.get("STRUCTCOLOR_AFM_DIR", ROOT.parent / "shared" / "afm")) / "erma0x__topography_in_nanometers.txt")
RENDER = ["--mesh", "sphere", "--sun", "45,180,3", "--medium", "air", "--resolution", "320x320", "--samples", "16"]


def _run(*args: str) -> str:
    p = subprocess.run([str(ROOT / "structcolor"), *args], capture_output=True, text=True, check=True)
    return p.stdout.strip().splitlines()[-1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("-o", "--output", default=str(ROOT / "docs" / "sun_example.png"))
    args = ap.parse_args()
    from PIL import Image

    with tempfile.TemporaryDirectory() as tmp:
        left, right = Path(tmp, "detected.png"), Path(tmp, "harmonic.png")
        print("detected period:", _run("render", SCAN, "-o", str(left), *RENDER))
        _run("build", SCAN, "--medium", "air", "--period-mean", "1.43um", "-o", str(Path(tmp, "t143")))
        print("1.43 um harmonic:", _run("render", str(Path(tmp, "t143")), "-o", str(right), *RENDER))
        a, b = Image.open(left).convert("RGB"), Image.open(right).convert("RGB")
        # Top: the renders as they are; bottom: the highlight's neighbourhood, 3x (nearest).
        w, h = a.width, a.height
        box = (w // 2 - w // 6, h // 2 - h // 6, w // 2 + w // 6, h // 2 + h // 6)
        out = Image.new("RGB", (2 * w, 2 * h))
        for i, im in enumerate((a, b)):
            out.paste(im, (i * w, 0))
            out.paste(im.crop(box).resize((w, h), Image.NEAREST), (i * w, h))
        out.save(args.output)
        crop = np.asarray(out)
        print(f"wrote {args.output} ({crop.shape[1]}x{crop.shape[0]})")


if __name__ == "__main__":
    sys.exit(main())
