"""Lobes far below Cycles' 1e-5 closure cutoff: mean ± standard error over seeds against the reference.

    .venv/bin/python bench/small_weights.py [--rev REV] [--strength 3e-5] [--seeds 8] [--first-seed 0]
        [--samples 256] [--resolution 48] [--light-threshold 0.01] [--tables DIR]

tests/test_shader.py's flat patch (sun at 60°, camera at 60° back-scatter, the
egg-sac tables of tests/conftest.py) in lobes mode at the node group's Strength
``--strength``.  Each seed ``i`` sets both the node's Seed input and Cycles'
seed to ``i``, so the renders are independent; the figure is the mean over
seeds of each render's mean colour divided by ``brdf.material_rgb_per_sr``'s,
with its standard error (std over seeds / sqrt(seeds)), and the median.

``--rev`` renders the shader of a git revision (``osl/`` of that commit, as
bench/shader_ab.py does); ``--light-threshold`` sets Cycles' Light Threshold
(``scene.cycles.light_sampling_threshold``, default 0.01: shadow rays whose
contribution is below it are Russian-rouletted with probability
contribution / threshold; 0 turns that off).

Prints JSON (one object per run) and writes ``bench/results/small_weights.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "tests"))
import shader_ab  # noqa: E402  (revision_shader; sets up bpy and the package path)
import shader_helpers  # noqa: E402

from structcolor.addon import material as scm  # noqa: E402
from structcolor.addon import scene_setup as ss  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like  # noqa: E402
from structcolor.precompute.tables import build_tables, write_tables  # noqa: E402

SUN = 3.0
PAIR = ((60, 0), (60, 0))


def render_mean(tables: Path, shader: Path, strength: float, seed: int, samples: int, res: int,
                threshold: float | None, tmp: Path) -> tuple[np.ndarray, np.ndarray, float]:
    """One lobes-mode render of the patch (node Seed and Cycles seed = ``seed``).

    Returns its mean RGB, the standard error of that mean from the pixel spread (what
    tests/shader_helpers.check_mean uses) and the fraction of pixels that are not black.
    """
    scene = ss.new_scene()
    ss.configure_render(scene, samples, (res, res), seed=seed)
    if threshold is not None:
        scene.cycles.light_sampling_threshold = threshold
    ob = ss.add_mesh(scene, "plane")
    ss.add_camera(scene, *PAIR[1])
    ss.add_sun(scene, *PAIR[0], SUN)
    shipped = scm.SHADER_PATH
    scm.SHADER_PATH = shader
    try:
        mat = scm.apply_material(ob, str(tables), mode="lobes", lobes=8, base_alpha=0.0)
    finally:
        scm.SHADER_PATH = shipped
    g = shader_helpers.group(mat)
    g.inputs["Strength"].default_value = strength
    g.inputs["Seed"].default_value = float(seed)
    _, img = shader_helpers.render(scene, tmp, "r.exr")
    pix = img.reshape(-1, 3)
    se = pix.std(axis=0, ddof=1) / math.sqrt(pix.shape[0])
    return pix.mean(axis=0), se, float(np.mean(pix.max(axis=1) > 0.0))


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser()
    p.add_argument("--rev", default="", help="git revision whose osl/ to render ('' = the working tree)")
    p.add_argument("--strength", type=float, default=3e-5)
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--first-seed", type=int, default=0, help="seeds first-seed .. first-seed + seeds - 1")
    p.add_argument("--samples", type=int, default=256)
    p.add_argument("--resolution", type=int, default=48)
    p.add_argument("--light-threshold", type=float, default=None, help="Cycles' Light Threshold (default: Cycles')")
    p.add_argument("--tables", default=str(Path(tempfile.gettempdir()) / "structcolor-small-weights" / "egg"),
                   help="table folder (built there when missing)")
    p.add_argument("--out", default=str(ROOT / "bench" / "results"), help="results folder ('' prints only)")
    args = p.parse_args(argv)
    tables = Path(args.tables)
    if not (tables / "manifest.json").exists():
        write_tables(build_tables(egg_sac_like(), BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9)), tables)
    tmp = Path(tempfile.mkdtemp(prefix="structcolor-small-weights-"))
    shader = scm.SHADER_PATH
    if args.rev:
        (tmp / "rev").mkdir()
        shader = shader_ab.revision_shader(args.rev, tmp / "rev")
    ref = shader_helpers.reference(tables, *PAIR, SUN) * args.strength
    runs = [render_mean(tables, shader, args.strength, s, args.samples, args.resolution, args.light_threshold, tmp)
            for s in range(args.first_seed, args.first_seed + args.seeds)]
    means = np.array([r[0] for r in runs])
    ratio = means / ref
    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", args.rev or "HEAD"],
                         capture_output=True, text=True).stdout.strip() + ("" if args.rev else "+tree")
    res = {
        "rev": rev, "strength": args.strength, "seeds": args.seeds, "first_seed": args.first_seed, "samples": args.samples,
        "resolution": args.resolution,
        "light_threshold": args.light_threshold if args.light_threshold is not None else "default",
        "reference_rgb": ref.tolist(),
        "mean_rgb": means.mean(axis=0).tolist(),
        "ratio_mean": ratio.mean(axis=0).round(4).tolist(),
        "ratio_se": (ratio.std(axis=0, ddof=1) / math.sqrt(args.seeds)).round(4).tolist(),
        "ratio_median": np.median(ratio, axis=0).round(4).tolist(),
        # the spread of one render's ratio over seeds, and what its pixels say it is (median over seeds)
        "ratio_std_over_seeds": ratio.std(axis=0, ddof=1).round(4).tolist(),
        "ratio_pixel_se_median": np.median(np.array([r[1] for r in runs]) / ref, axis=0).round(4).tolist(),
        "lit_pixel_fraction_median": round(float(np.median([r[2] for r in runs])), 4),
        "ratio_per_seed": ratio.round(4).tolist(),
    }
    print(json.dumps(res))
    if args.out:
        out = Path(args.out) / "small_weights.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        runs = json.loads(out.read_text()) if out.exists() else []
        out.write_text(json.dumps(runs + [res], indent=1) + "\n")
    return res


if __name__ == "__main__":
    main()
