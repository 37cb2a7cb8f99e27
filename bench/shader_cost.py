"""Cost of the structcolor shader against a Principled glossy baseline (same scene, same run).

    .venv/bin/python bench/shader_cost.py [--samples 64] [--resolution 64] [--repeats 3]

Prints JSON (and writes ``bench/results/shader_cost.json``): render seconds
(best of ``repeats``) per configuration and the ratio to the Principled glossy
material rendered in the same scene.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import _bootstrap  # noqa: E402

_bootstrap.load()

import bpy  # noqa: E402

from structcolor.addon import material as scm  # noqa: E402
from structcolor.addon import scene_setup as ss  # noqa: E402
from structcolor.addon.render_cli import render_scene  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like, sinusoidal_grating  # noqa: E402
from structcolor.precompute.tables import build_tables, write_tables  # noqa: E402


def _time(scene, out, repeats):
    best = None
    for _ in range(repeats):
        r = render_scene(scene, out)
        best = r["seconds"] if best is None else min(best, r["seconds"])
    return best, r["mean_rgb"]


def _patch_scene(args, wi, wo):
    scene = ss.new_scene()
    ss.configure_render(scene, args.samples, (args.resolution, args.resolution))
    ob = ss.add_mesh(scene, "plane")
    ss.add_camera(scene, *wo)
    ss.add_sun(scene, *wi, 3.0)
    return scene, ob


def _sphere_scene(args):
    """Sphere on a diffuse floor under a sun: diffuse bounces reach the sphere."""
    scene = ss.new_scene()
    ss.configure_render(scene, args.samples, (args.resolution, args.resolution))
    ob = ss.add_mesh(scene, "sphere")
    floor = ss.add_mesh(scene, "plane")
    floor.location.z = -1.0
    fm = bpy.data.materials.new("floor")
    floor.data.materials.append(fm)
    ss.add_camera(scene, 60, 0, "sphere")
    ss.add_sun(scene, 50, 0, 3.0)
    return scene, ob


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--samples", type=int, default=64)
    p.add_argument("--resolution", type=int, default=64)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", default=str(ROOT / "bench" / "results"), help="results folder ('' prints only)")
    args = p.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="structcolor-bench-"))
    egg = tmp / "egg"
    t = build_tables(egg_sac_like(), BuildParams(period_mean_m=230e-9, period_std_m=72e-9))
    write_tables(t, egg)
    g190 = tmp / "g190w"
    write_tables(build_tables(sinusoidal_grating(190e-9, 20e-9, size_px=256),
                              BuildParams(period_mean_m=190e-9, period_std_m=10e-9, medium_ior=1.33, resolution=256)), g190)
    out = str(tmp / "r.exr")
    sh = t.manifest["shading"]
    res: dict[str, object] = {"samples": args.samples, "resolution": args.resolution, "repeats": args.repeats, "patch": {}, "sphere": {}, "skip_unreachable": {}}

    # 1. Flat patch, back-scatter (coloured), sun.
    configs = [("principled-glossy", None, None, 0.0), ("lobes K=8", "lobes", 8, 0.0), ("lobes K=4", "lobes", 4, 0.0),
               ("lobes K=16", "lobes", 16, 0.0), ("lobes K=32", "lobes", 32, 0.0), ("direct", "direct", 8, 0.0)]
    # The direct path's spectral-sum reference mode at the paper's steps (issue 9: the table replaces it).
    configs += [(f"direct spectral {step:g} nm", "direct", 8, step) for step in (5.0, 10.0, 50.0)]
    for name, mode, k, step in configs:
        scene, ob = _patch_scene(args, (60, 0), (60, 0))
        if mode is None:
            ss.principled_glossy(ob, sh["glossy_alpha"], sh["n1"], sh["n2"])
        else:
            scm.apply_material(ob, str(egg), mode=mode, lobes=k, direct_spectral_step=step)
        res["patch"][name] = {"seconds": _time(scene, out, args.repeats)[0]}
    base = res["patch"]["principled-glossy"]["seconds"]
    for v in res["patch"].values():
        v["x_principled"] = v["seconds"] / base

    # 2. Fewer lobes on diffuse bounces (sphere over a diffuse floor).
    for name, kd in (("principled-glossy", None), ("LobesDiffuse=8", 8), ("LobesDiffuse=2", 2), ("LobesDiffuse=0", 0)):
        scene, ob = _sphere_scene(args)
        if kd is None:
            ss.principled_glossy(ob, sh["glossy_alpha"], sh["n1"], sh["n2"])
        else:
            scm.apply_material(ob, str(egg), mode="lobes", lobes=8, lobes_diffuse=kd)
        res["sphere"][name] = {"seconds": _time(scene, out, args.repeats)[0]}
    base = res["sphere"]["principled-glossy"]["seconds"]
    for v in res["sphere"].values():
        v["x_principled"] = v["seconds"] / base

    # 3. Unreachable-annulus skip: T = 190 nm in water seen at 20° (no λ reaches the disk).
    for name, skip in (("principled-glossy", None), ("SkipUnreachable=1", 1), ("SkipUnreachable=0", 0)):
        scene, ob = _patch_scene(args, (25, 0), (20, 180))
        if skip is None:
            ss.principled_glossy(ob, sh["glossy_alpha"], sh["n1"], sh["n2"])
        else:
            mat = scm.apply_material(ob, str(g190), mode="lobes", lobes=8)
            scm.script_node(mat).inputs["SkipUnreachable"].default_value = skip
        res["skip_unreachable"][name] = {"seconds": _time(scene, out, args.repeats)[0]}
    base = res["skip_unreachable"]["principled-glossy"]["seconds"]
    for v in res["skip_unreachable"].values():
        v["x_principled"] = v["seconds"] / base
    res["threads"] = bpy.context.scene.render.threads
    res["machine"] = {"machine": platform.machine(), "cores": os.cpu_count(), "python": platform.python_version()}
    text = json.dumps(res, indent=1)
    print(text)
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "shader_cost.json").write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
