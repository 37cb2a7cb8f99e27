"""How far the two light paths' expectations differ: direct table vs diffraction lobes.

The direct path reads L(s), whose incoherent-scattering blur is a Gaussian of
σ = α in s; the lobes blur with the GGX lobes themselves
(``brdf.rendered_diffraction_rgb_per_sr``).  Over random (ωi, ωo) pairs with
colour, this prints the median, 90th percentile and mean of the relative
difference of the summed RGB.  Usage: ``.venv/bin/python bench/path_agreement.py``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import _bootstrap  # noqa: E402

_bootstrap.load()
from structcolor.precompute import brdf  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like  # noqa: E402
from structcolor.precompute.tables import build_tables  # noqa: E402


def main(n_pairs: int = 40, seed: int = 0) -> dict:
    tables = build_tables(egg_sac_like(), BuildParams(period_mean_m=230e-9, period_std_m=72e-9))
    rng = np.random.default_rng(seed)
    errs = []
    while len(errs) < n_pairs:
        ti, to = rng.uniform(10, 75, 2)
        pi, po = rng.uniform(-180, 180, 2)
        wi, wo = brdf.direction(ti, pi), brdf.direction(to, po)
        # Pairs with colour (the exact BRDF's RGB sum above 1e-5 /sr); blur tails alone are not compared.
        if brdf.integrate_rgb_diffraction(tables, wi, wo, np.arange(380.0, 781.0, 5.0)).sum() <= 1e-5:
            continue
        lobes = brdf.rendered_diffraction_rgb_per_sr(tables, wi, wo).sum()
        errs.append(brdf.direct_diffraction_rgb_per_sr(tables, wi, wo).sum() / lobes - 1.0)
    e = np.asarray(errs)
    out = {"pairs": n_pairs, "median_abs": float(np.median(np.abs(e))), "p90_abs": float(np.percentile(np.abs(e), 90)), "mean": float(e.mean())}
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
