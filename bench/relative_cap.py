"""Where issue 14's peak rule yields to the energy cap of relative units (issue 12).

For the embedded egg-sac-like scan and real scans in air and water, builds the
tables (relative units, default model) and prints the relative PSD scale's rule,
the peak rule's scale, the cap, and ``peak_over_planar``: the diffraction peak
(retro-reflection, θ ≤ 60°, brightest channel) over the flat surface's specular
peak after the cap (1 = the peak rule holds; < 1 = energy wins by that factor).

Usage: ``.venv/bin/python bench/relative_cap.py`` (≈ 1 min).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import conftest  # noqa: E402,F401  (imports the repository as the package ``structcolor``)

from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.readers import read_scan  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like  # noqa: E402
from structcolor.precompute.tables import build_tables  # noqa: E402

AFM = Path(os.environ.get("STRUCTCOLOR_AFM_DIR", Path(__file__).resolve().parents[2] / "shared" / "afm"))
SCANS = [
    ("egg-sac-like (230±72 nm)", None, dict(period_mean_m=230e-9, period_std_m=72e-9)),
    ("bipm grating (.gsf)", AFM / "DERIVED__bipm_from_gwyo.gsf", {}),
    ("erma0x grooves (README sun)", AFM / "erma0x__topography_in_nanometers.txt", {}),
    ("Veeco CuPc film", AFM / "nanoscopeAFM__Veeco_20160622.003", dict(period_mean_m=230e-9, period_std_m=72e-9)),
]


def main() -> None:
    print("| scan | medium | rule | peak rule scale / cap | peak_over_planar |")
    print("|---|---|---|---|---|")
    for name, path, kw in SCANS:
        if path is not None and not path.exists():
            continue
        hf = egg_sac_like(size_px=512, extent_m=24e-6) if path is None else read_scan(path)
        for n1, medium in ((1.0, "air"), (1.33, "water")):
            t = build_tables(hf, BuildParams(medium_ior=n1, resolution=256, **kw), units="relative")
            info = t.manifest["normalisation"]["relative_peak"]
            ratio = info.get("peak_rule_scale_m4", t.psd_scale_m4["relative"]) / t.psd_scale_m4["relative"]
            capped = "energy cap" if "peak_rule_scale_m4" in info else "peak rule"
            print(f"| {name} | {medium} | {capped} | {ratio:.2f} | {info.get('peak_over_planar', float('nan')):.3f} |")


if __name__ == "__main__":
    main()
