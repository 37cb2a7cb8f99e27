"""White furnace in NumPy: directional albedo (glossy, diffraction) over the Fresnel reflectance F(θi).

For the egg-sac-like scan (μ 230 nm, σ 72 nm) in air and water, both units and
both models, prints per θi (φi = 0) the glossy albedo ∫ glossy cos θo dωo
(less its scatter loss ``brdf.specular_loss``, default model; the worst λ),
the largest diffraction efficiency over λ = 400–700 nm, and their largest sum,
each divided by F(θi) of the interface; ``tests/test_physics.py`` asserts
the bound (sum ≤ 1.02 F) for the default model.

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
    print("glossy / diffraction / sum, over F(θi)")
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
                    g = T.glossy_albedo(t, wi, lam_nm=T.FURNACE_LAM, units=units) if model == "rayleigh-rice" else \
                        np.full(T.FURNACE_LAM.shape, T.glossy_albedo(t, wi))
                    d = brdf.diffraction_efficiency(t, wi, T.FURNACE_LAM)
                    cells.append(f"{g.max() / f:.3f} / {d.max() / f:.3f} / **{(g + d).max() / f:.3f}**")
                print(f"| {'air' if n1 == 1.0 else 'water'} | {units} | {model} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
