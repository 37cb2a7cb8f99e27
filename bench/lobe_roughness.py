"""The lobes' roughness α: their bias against the material (NumPy) and their noise under a sun (rendered).

    .venv/bin/python bench/lobe_roughness.py [--alphas 0.01,0.005] [--dists beckmann,ggx] [--samples 64] [--resolution 32] [--out JSON]

The bipm grating in water (bench/path_agreement.py's first scan), a flat patch
under a delta sun seen by an orthographic camera (tests/test_shader.py's set-up)
in lobes mode, K = 8, the node's LobeRoughness set to each α.  Per (ωi, ωo)
pair and α it prints the render's mean against ``brdf.material_rgb_per_sr``
(× E cos θi), the relative standard error of that mean, and the per-pixel noise
(the pixels' relative standard deviation at this sample count, luminance) — what
a user sees under a small light — next to the NumPy expectation of the lobes at
that α (``brdf.rendered_diffraction_rgb_per_sr``, bench/path_agreement.py's quadrature) as ΔE2000 against
the material.  A narrower lobe blurs less but is hit less often by a delta
light: its noise grows about as 1/α.  Writes ``bench/results/lobe_roughness.json``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "tests"))
import _bootstrap  # noqa: E402

_bootstrap.load()

import path_agreement as pa  # noqa: E402
import shader_helpers  # noqa: E402

from structcolor.addon import material as scm  # noqa: E402
from structcolor.addon import scene_setup as ss  # noqa: E402
from structcolor.precompute import brdf  # noqa: E402
from structcolor.precompute.readers import read_scan  # noqa: E402
from structcolor.precompute.tables import build_tables, load_tables, write_tables  # noqa: E402

SUN = 3.0
LUMA = np.array([0.2126, 0.7152, 0.0722])
#: tests/test_shader.py's direct-vs-lobes pairs on this grating: back-scatter, grazing, off-plane.
PAIRS = [((60, 0), (60, 0)), ((80, 0), (80, 0)), ((60, 10), (50, -5))]


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--alphas", default="0.01,0.005")
    ap.add_argument("--samples", type=int, default=64)
    ap.add_argument("--resolution", type=int, default=32)
    ap.add_argument("--dists", default=brdf.LOBE_DISTRIBUTION,
                    help="lobe distributions to compare, e.g. beckmann,ggx (the shader and its NumPy twin)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "lobe_roughness.json"), help="results JSON")
    args = ap.parse_args(argv)
    alphas = [float(a) for a in args.alphas.split(",")]
    file, params = pa.SCANS["bipm grating (water)"]
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        write_tables(build_tables(read_scan(pa.AFM / file), params), tmp / "tables")
        t = load_tables(tmp / "tables")
        for wi_deg, wo_deg in PAIRS:
            wi, wo = brdf.direction(*wi_deg), brdf.direction(*wo_deg)
            ref = shader_helpers.reference(tmp / "tables", wi_deg, wo_deg, SUN)
            mat_d = brdf.material_rgb_per_sr(t, wi, wo) - brdf.glossy_rgb_per_sr(t, wi, wo)
            for dist, a in [(d, a) for d in args.dists.split(",") for a in alphas]:
                with _lobe_distribution(dist, tmp):
                    lobes_d = brdf.rendered_diffraction_rgb_per_sr(t, wi, wo, pa.LOBE_LAM_STEP_NM, lobe_alpha=a,
                                                                   texel_subsamples=pa.lobe_subsamples(a))
                    row = _render_row(args, tmp, wi_deg, wo_deg, a, ref, lobes_d, mat_d)
                row["lobe_distribution"] = dist
                print(json.dumps(row), flush=True)
                out.append(row)
    Path(args.out).write_text(json.dumps(out, indent=2))
    return out


@contextlib.contextmanager
def _lobe_distribution(dist: str, tmp: Path):
    """The shader and brdf's expectation with lobes of ``dist`` (a variant of the shipped shader)."""
    shipped_src, shipped_path, shipped_dist = scm.shader_source(), scm.SHADER_PATH, brdf.LOBE_DISTRIBUTION
    call = f'microfacet("{shipped_dist}", h, LobeRoughness'
    if call not in shipped_src:
        raise SystemExit(f"lobe_roughness: the shader no longer contains {call!r}")
    path = tmp / f"lobes_{dist}.osl"
    path.write_text(shipped_src.replace(call, f'microfacet("{dist}", h, LobeRoughness'))
    scm.SHADER_PATH, brdf.LOBE_DISTRIBUTION = path, dist
    try:
        yield
    finally:
        scm.SHADER_PATH, brdf.LOBE_DISTRIBUTION = shipped_path, shipped_dist


def _render_row(args, tmp: Path, wi_deg, wo_deg, a: float, ref, lobes_d, mat_d) -> dict:
    """Render the bipm patch in lobes mode at roughness ``a``: its mean, noise and the NumPy ΔE."""
    scene = ss.new_scene()
    ss.configure_render(scene, args.samples, (args.resolution, args.resolution))
    ob = ss.add_mesh(scene, "plane")
    ss.add_camera(scene, *wo_deg)
    ss.add_sun(scene, *wi_deg, SUN)
    mat = scm.apply_material(ob, str(tmp / "tables"), mode="lobes", lobes=8, base_alpha=0.0)
    scm.script_node(mat).inputs["LobeRoughness"].default_value = a
    t0 = time.perf_counter()
    _, img = shader_helpers.render(scene, tmp, "r.exr")
    secs = time.perf_counter() - t0
    pix = img.reshape(-1, 3)
    mean = pix.mean(axis=0)
    lum = pix @ LUMA
    row = {
        "wi_deg": wi_deg, "wo_deg": wo_deg, "lobe_alpha": a, "samples": args.samples,
        "pixels": int(pix.shape[0]),
        "render_over_material": (mean / ref).tolist(),
        "rel_se_of_mean": (pix.std(axis=0, ddof=1) / math.sqrt(pix.shape[0]) / mean).tolist(),
        "pixel_rel_std_luminance": float(lum.std(ddof=1) / lum.mean()),
        "numpy_lobes_vs_material_dE2000": pa.delta_e2000(lobes_d, mat_d, mat_d),
        "render_seconds": secs,
    }
    return row


if __name__ == "__main__":
    main()
