"""Direct path (NumPy L(s) estimator) ÷ material_rgb_per_sr at a few pairs, for the small egg
fixture of tests/test_shader_hard_cases.py at spectrum resolution 64 (the test's) and 256.

The fuzzed direct-mode test once drew (6.5°, 0°) → (73°, 0°), where the 64-texel table gives
0.955 / 0.897 / 0.952; at 256 texels it is ≈ 1.01: a coarse-table effect, not a shader error.

Run: .venv/bin/python bench/coarse_table_pair.py
"""
from __future__ import annotations

import pathlib
import sys
import tempfile

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from precompute import brdf  # noqa: E402
from precompute.params import BuildParams  # noqa: E402
from precompute.synthetic import egg_sac_like  # noqa: E402
from precompute.tables import build_tables, load_tables, write_tables  # noqa: E402

PAIRS = [((6.5, 0), (73, 0)), ((10, 0), (80, 0)), ((45, 0), (45, 180))]


def main() -> None:
    hf = egg_sac_like(size_px=512, extent_m=24e-6)
    for resolution in (64, 256):
        with tempfile.TemporaryDirectory() as tmp:
            d = pathlib.Path(tmp) / "tables"
            params = BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9, resolution=resolution)
            write_tables(build_tables(hf, params), d)
            t = load_tables(d)
            for sun, cam in PAIRS:
                wi, wo = brdf.direction(*sun), brdf.direction(*cam)
                ref = brdf.material_rgb_per_sr(t, wi, wo)
                ratio = brdf.direct_rgb_per_sr(t, wi, wo) / np.maximum(ref, 1e-30)
                print(f"resolution {resolution:4d}  sun {sun}  camera {cam}  direct/reference {np.round(ratio, 3)}")


if __name__ == "__main__":
    main()
