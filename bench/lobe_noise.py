"""Pixel noise of the lobe path per shader variant, over independent seeds (what a cost change costs in noise).

bench/lobe_cost.py's flat patch (sun at 60°, back-scatter, 64², K = 8) rendered
with ``--seeds`` values of the material's Seed per variant; per render the
pixel noise std/mean per channel (the patch is flat: its pixels are independent
estimates of nearly one value), then the mean over seeds ± its standard error.
Variants are bench/lobe_cost.py's (e.g. ``random-buckets``: each draw its own
uniform bucket, the access pattern before the shuffled buckets).  Usage::

    .venv/bin/python bench/lobe_noise.py [--variants shipped,random-buckets] [--seeds 8] [--samples 64] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
import lobe_cost  # noqa: E402
import shader_cost as sc  # noqa: E402  (bpy set-up, scenes, render timing)

from structcolor.addon import material as scm  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like  # noqa: E402
from structcolor.precompute.tables import build_tables, write_tables  # noqa: E402


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser()
    p.add_argument("--variants", default="shipped,random-buckets")
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--samples", type=int, default=64)
    p.add_argument("--resolution", type=int, default=64)
    p.add_argument("--out", default="", help="write the results as JSON to this file")
    args = p.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="structcolor-bench-"))
    egg = write_tables(build_tables(egg_sac_like(), BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9)), tmp / "egg")
    out = str(tmp / "r.exr")
    shipped_path = scm.SHADER_PATH
    result: dict = {"samples": args.samples, "seeds": args.seeds}
    for name in args.variants.split(","):
        path = tmp / f"{name}.osl"
        path.write_text(lobe_cost.variant_source(name))
        rel = []
        scm.SHADER_PATH = path
        try:
            for seed in range(args.seeds):
                scene, ob = sc._patch_scene(args, (60, 0), (60, 0))
                mat = scm.apply_material(ob, str(egg), mode="lobes", lobes=8, base_alpha=0.0)
                for node in mat.node_tree.nodes:  # the group's Seed input drives the script node
                    if "Seed" in node.inputs:
                        node.inputs["Seed"].default_value = 7.31 * seed
                sc.timed_render(scene, out)
                st = sc.render_stats[-1]
                rel.append([s / m if m > 0 else 0.0 for s, m in zip(st["std_rgb"], st["mean_rgb"])])
        finally:
            scm.SHADER_PATH = shipped_path
        rel = np.array(rel)
        result[name] = {"noise_rel": rel.mean(axis=0).tolist(),
                        "noise_rel_sem": (rel.std(axis=0, ddof=1) / np.sqrt(len(rel))).tolist() if len(rel) > 1 else None}
        print(json.dumps({name: result[name]}), flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    return result


if __name__ == "__main__":
    main()
