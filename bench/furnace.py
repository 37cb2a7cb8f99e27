"""White furnace in NumPy: directional albedo (glossy, diffraction) over the Fresnel reflectance F(θi).

For the egg-sac-like scan (μ 230 nm, σ 72 nm) in air and water, both units and
both models, prints per θi the glossy albedo ∫ glossy cos θo dωo and the
largest diffraction efficiency over λ = 400–700 nm, each divided by F(θi) of
the interface; ``tests/test_physics.py`` asserts the bounds.

Usage: ``.venv/bin/python bench/furnace.py`` (≈ 1 min).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
import conftest  # noqa: E402,F401  (imports the repository as the package ``structcolor``)
import test_physics as T  # noqa: E402

from structcolor.precompute import brdf  # noqa: E402


def main() -> None:
    print("| medium | units | model | " + " | ".join(f"{t:g}°" for t in T.FURNACE_THETAS) + " |")
    print("|---|---|---|" + "---|" * len(T.FURNACE_THETAS))
    for n1 in (1.0, 1.33):
        for units in ("relative", "physical"):
            for model in brdf.MODELS:
                t = T._furnace_tables(n1, units).with_model(model)
                cells = []
                for theta in T.FURNACE_THETAS:
                    wi = brdf.direction(theta, 0.0)
                    f = float(brdf.fresnel_dielectric(np.cos(np.radians(theta)), n1, t.n2))
                    g = T.glossy_albedo(t, wi)
                    d = brdf.diffraction_efficiency(t, wi, T.FURNACE_LAM).max()
                    cells.append(f"{g / f:.3f} / {d / f:.3f}")
                print(f"| {'air' if n1 == 1.0 else 'water'} | {units} | {model} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
