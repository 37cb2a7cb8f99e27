"""How far the two light paths' expectations differ: direct table vs diffraction lobes, ΔE2000.

Both paths estimate one BRDF, ``brdf.material_rgb_per_sr``: the scattering
blur summed order by order (precompute/hemisphere_blur.py), which the lobes
draw exactly (their expectation is ``brdf.rendered_rgb_per_sr``, the same sum
at a coarser λ step) and the direct path approximates by its blurred table
(``brdf.direct_rgb_per_sr``: bilinear L(s), 2 nm, the kernel average of the
angular factor near the horizon).  Over random visible (ωi, ωo) pairs on two
real scans in water this prints, per scan, the CIEDE2000 difference of the
diffraction colours (both scaled so that the material's colour has luminance
Y = 1) between the direct path and the lobes' expectation, the largest
channel difference over the material's brightest channel, and the same at
retro-reflection 75° and 80° (the tube's flanks under a light at the
camera), and writes ``results/path_agreement.json``.

Usage: ``.venv/bin/python bench/path_agreement.py [--pairs 60] [--out JSON]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import _bootstrap  # noqa: E402

_bootstrap.load()
from structcolor.precompute import brdf  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.readers import read_scan  # noqa: E402
from structcolor.precompute.tables import build_tables  # noqa: E402

AFM = ROOT.parent / "shared" / "afm"
#: Two real scans in water: a line grating (period detected, 294 nm) and an aperiodic film
#: band-passed at the egg sac's 230 ± 72 nm (a broad random ring, like the paper's scan).
SCANS = {
    "bipm grating (water)": ("SciFiDatasets__GwiddionReader_bipm.gwy", BuildParams(medium_ior=1.33)),
    "Veeco CuPc film, 230±72 nm (water)": (
        "nanoscopeAFM__Veeco_20160622.003",
        BuildParams(period_mean_m=230e-9, period_std_m=72e-9, medium_ior=1.33),
    ),
}
#: A pair is "visible" when the material's diffraction reaches this fraction of the scan's
#: brightest sampled diffraction (pairs in the dark only compare blur tails).
VISIBLE_FRACTION = 0.02
#: λ step of the lobes' expectation (the order-by-order sum; 4 nm moves ΔE2000 against 1 nm by < 0.03).
LOBE_LAM_STEP_NM = 4.0
#: Retro-reflection angles checked besides the random pairs.
RETRO_DEG = (75.0, 80.0)


def delta_e2000(rgb_a: np.ndarray, rgb_b: np.ndarray, rgb_ref: np.ndarray) -> float:
    """CIEDE2000 between two linear Rec.709 colours, both scaled so that ``rgb_ref`` has Y = 1."""
    import colour

    m = np.asarray(colour.models.RGB_COLOURSPACE_BT709.matrix_RGB_to_XYZ)
    scale = 1.0 / max(float((m @ rgb_ref)[1]), 1e-300)
    lab = [colour.XYZ_to_Lab(m @ (np.maximum(c, 0.0) * scale)) for c in (rgb_a, rgb_b)]
    return float(colour.delta_E(lab[0], lab[1], method="CIE 2000"))


def _stats(x: list[float]) -> dict[str, float]:
    a = np.asarray(x)
    return {"median": float(np.median(a)), "p90": float(np.percentile(a, 90)), "max": float(a.max())}


def run_scan(name: str, file: str, params: BuildParams, n_pairs: int, seed: int) -> dict:
    tables = build_tables(read_scan(AFM / file), params)
    rng = np.random.default_rng(seed)
    # Candidate pairs; keep those whose diffraction (the direct path's, vectorised) is visible.
    th = rng.uniform(5.0, 88.0, (40 * n_pairs, 2))
    ph = rng.uniform(-180.0, 180.0, (40 * n_pairs, 2))
    wi, wo = brdf.direction(th[:, 0], ph[:, 0]), brdf.direction(th[:, 1], ph[:, 1])
    diff = brdf.direct_diffraction_rgb_per_sr(tables, wi, wo)
    lum = diff @ np.array([0.2126, 0.7152, 0.0722])
    visible = list(np.flatnonzero(lum > VISIBLE_FRACTION * lum.max())[:n_pairs])
    d_dl, rel, retro = [], [], {}
    pairs = [(wi[k], wo[k], None) for k in visible]
    pairs += [(brdf.direction(t, 0.0), brdf.direction(t, 0.0), t) for t in RETRO_DEG]
    for a, b, tag in pairs:
        direct = brdf.direct_diffraction_rgb_per_sr(tables, a, b)
        lobes = brdf.rendered_diffraction_rgb_per_sr(tables, a, b, LOBE_LAM_STEP_NM)
        if tag is not None:
            retro[f"{tag:.0f}"] = {"direct_over_lobes": (direct / np.maximum(lobes, 1e-300)).tolist(),
                                   "dE2000": delta_e2000(direct, lobes, lobes)}
            continue
        d_dl.append(delta_e2000(direct, lobes, lobes))
        rel.append(float(np.max(np.abs(direct - lobes) / np.maximum(lobes.max(), 1e-300))))
    out = {
        "scan": name,
        "file": file,
        "pairs": int(len(visible)),
        "direct_vs_lobes_dE2000": _stats(d_dl),
        "direct_vs_lobes_max_channel_rel": _stats(rel),
        "retro_reflection": retro,
    }
    print(json.dumps(out), flush=True)
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "path_agreement.json")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    results = [run_scan(name, f, p, args.pairs, args.seed) for name, (f, p) in SCANS.items()]
    summary = {
        "results": results,
        "seconds": time.perf_counter() - t0,
        "visible_fraction": VISIBLE_FRACTION,
        "lobe_lam_step_nm": LOBE_LAM_STEP_NM,
    }
    args.out.write_text(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    main()
