"""How far the two light paths' expectations differ: direct table vs diffraction lobes, ΔE2000.

Both paths estimate one BRDF, ``brdf.material_rgb_per_sr``: the spectrum
carries the incoherent-scattering blur once (in frequency space), the direct
path reads L(s) built from it, the lobes are near-delta GGX lobes about
directions drawn from its alias table.  Over random visible (ωi, ωo) pairs
on two real scans in water this prints, per scan, the CIEDE2000 difference of
the diffraction colours (both scaled so that the material's colour has
luminance Y = 1) between

* the direct path (``brdf.direct_rgb_per_sr``: bilinear L(s), 2 nm) and the
  lobes' expectation (``brdf.rendered_rgb_per_sr``, texels subsampled), and
* each of them and the material itself,

as median, 90th percentile and maximum, and writes ``results/path_agreement.json``.

Usage: ``.venv/bin/python bench/path_agreement.py [--pairs 60] [--lobe-alpha A] [--out JSON]``.
"""

from __future__ import annotations

import argparse
import json
import math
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
#: Quadrature of the lobes' NumPy expectation (the shader's λ are continuous and it jitters inside
#: each texel): λ step and texel subsamples per axis.  Convergence on 15 visible bipm pairs
#: (bench/README.md, issue 12): from 4 nm, 2×2 to 1 nm, 8×8 the ΔE2000 against the material moves
#: by ≤ 0.025 (median 0.007; 2 nm: 0.008 / 0.002 at twice the cost), so the quadrature is not what
#: separates the paths.  Those runs cut each lobe at 20α; its tail beyond (now summed) is taken at
#: texel centres, which tests/test_tables.py holds to 0.1 % of subsampling every texel.
LOBE_LAM_STEP_NM = 4.0
LOBE_TEXEL_SUBSAMPLES = 2


def lobe_subsamples(lobe_alpha: float) -> int:
    """Texel subsamples per axis for lobes of roughness α: 2 at α = 0.01, more as the lobe narrows
    below a texel's image (at α = 0.005, 2² moved one bipm pair's ΔE by 0.06 against 4²)."""
    return max(LOBE_TEXEL_SUBSAMPLES, math.ceil(LOBE_TEXEL_SUBSAMPLES * 0.01 / lobe_alpha - 1e-9))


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


def run_scan(name: str, file: str, params: BuildParams, n_pairs: int, seed: int, lobe_alpha: float | None = None) -> dict:
    tables = build_tables(read_scan(AFM / file), params)
    rng = np.random.default_rng(seed)
    # Candidate pairs; keep those whose diffraction is visible next to the brightest.
    th = rng.uniform(5.0, 88.0, (40 * n_pairs, 2))
    ph = rng.uniform(-180.0, 180.0, (40 * n_pairs, 2))
    wi, wo = brdf.direction(th[:, 0], ph[:, 0]), brdf.direction(th[:, 1], ph[:, 1])
    diff = brdf.material_rgb_per_sr(tables, wi, wo) - brdf.glossy_per_sr(tables, wi, wo)[:, None]
    lum = diff @ np.array([0.2126, 0.7152, 0.0722])
    visible = np.flatnonzero(lum > VISIBLE_FRACTION * lum.max())[:n_pairs]
    alpha = tables.lobe_alpha if lobe_alpha is None else lobe_alpha
    d_dl, d_dm, d_lm, rel = [], [], [], []
    for k in visible:
        a, b = wi[k], wo[k]
        spec = brdf.glossy_per_sr(tables, a, b)
        mat = diff[k]
        direct = brdf.direct_rgb_per_sr(tables, a, b) - spec
        # As brdf.rendered_rgb_per_sr (lobes + glossy) less the same grey glossy, with the lobes' α.
        lobes = brdf.rendered_diffraction_rgb_per_sr(
            tables, a, b, LOBE_LAM_STEP_NM, lobe_alpha=alpha, texel_subsamples=lobe_subsamples(alpha)
        ) + (brdf.glossy_rgb_per_sr(tables, a, b) - spec)
        d_dl.append(delta_e2000(direct, lobes, mat))
        d_dm.append(delta_e2000(direct, mat, mat))
        d_lm.append(delta_e2000(lobes, mat, mat))
        rel.append(float(np.max(np.abs(direct - lobes) / np.maximum(mat.max(), 1e-300))))
    out = {
        "scan": name,
        "file": file,
        "pairs": int(len(visible)),
        "lobe_alpha": alpha,
        "lobe_texel_subsamples": lobe_subsamples(alpha),
        "direct_vs_lobes_dE2000": _stats(d_dl),
        "direct_vs_material_dE2000": _stats(d_dm),
        "lobes_vs_material_dE2000": _stats(d_lm),
        "direct_vs_lobes_max_channel_rel": _stats(rel),
    }
    print(json.dumps(out), flush=True)
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--lobe-alpha", type=float, default=None, help="lobes' GGX roughness (default: the tables', LOBE_ALPHA)")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "path_agreement.json")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    results = [run_scan(name, f, p, args.pairs, args.seed, args.lobe_alpha) for name, (f, p) in SCANS.items()]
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
