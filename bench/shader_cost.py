"""Cost of the structcolor shader against a Principled glossy baseline (same scene, same run).

    .venv/bin/python bench/shader_cost.py [--samples 64] [--resolution 64] [--rounds 5] [--repeats 2]

Prints JSON (and writes ``bench/results/shader_cost.json``): per configuration the
ratio to the Principled glossy material rendered in the same scene, just before it,
in every round (``x_principled``: median of the per-round wall-clock ratios,
``x_range``: their range; ``x_principled_cpu``: the same from this process's CPU
seconds, less sensitive to other work on a shared machine), the median render
seconds, the image's per-pixel standard deviation (``noise_std_rgb``, the noise
of a flat patch) and the load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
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


#: Stats (mean, pixel std) of the last render of :func:`timed_render`.
render_stats: list[dict] = []


def timed_render(scene, out: str) -> tuple[float, float]:
    """Render once: (wall seconds of the render, CPU seconds of this process over the call).

    The CPU time (all threads) is less sensitive than the wall time to other work on a
    shared machine; it includes writing and reading the small EXR, the same for every scene.
    """
    c0 = time.process_time()
    r = render_scene(scene, out)
    render_stats[:] = [r]
    return r["seconds"], time.process_time() - c0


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


def _round_robin(builds: dict[str, object], base_name: str, rounds: int, repeats: int, out: str) -> dict:
    """Time each configuration against the baseline rendered just before it, in every round.

    ``builds`` maps a name to a function that builds its scene (the baseline under
    ``base_name``).  Per round and configuration: the baseline, then the configuration,
    each the best of ``repeats`` renders, and their ratio (wall and CPU).  The figures
    are medians over rounds, with the range of the per-round ratios: load from other work
    changes between rounds, not within a baseline/configuration pair.
    """
    per: dict[str, dict[str, list]] = {n: {"s": [], "cpu": [], "x": [], "x_cpu": [], "std_rgb": []} for n in builds}

    def best(name):
        scene = builds[name]()
        runs = []
        for _ in range(repeats):
            wall, cpu = timed_render(scene, out)
            runs.append((wall, cpu))
        r = render_stats[-1]
        return min(w for w, _ in runs), min(c for _, c in runs), r

    for _ in range(rounds):
        for name in builds:
            if name == base_name:
                continue
            b_wall, b_cpu, b_stats = best(base_name)
            wall, cpu, stats = best(name)
            per[base_name]["s"].append(b_wall)
            per[base_name]["cpu"].append(b_cpu)
            per[base_name]["std_rgb"].append(b_stats["std_rgb"])
            per[name]["s"].append(wall)
            per[name]["cpu"].append(cpu)
            per[name]["x"].append(wall / b_wall)
            per[name]["x_cpu"].append(cpu / b_cpu)
            per[name]["std_rgb"].append(stats["std_rgb"])
    res = {}
    for name, v in per.items():
        med = statistics.median
        res[name] = {"seconds": med(v["s"]), "cpu_seconds": med(v["cpu"]),
                     "noise_std_rgb": [med(c) for c in zip(*v["std_rgb"])]}
        if v["x"]:
            res[name] |= {"x_principled": med(v["x"]), "x_range": [min(v["x"]), max(v["x"])],
                          "x_principled_cpu": med(v["x_cpu"]), "x_cpu_range": [min(v["x_cpu"]), max(v["x_cpu"])]}
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--samples", type=int, default=64)
    p.add_argument("--resolution", type=int, default=64)
    p.add_argument("--rounds", type=int, default=5, help="rounds of baseline/configuration pairs (median over rounds)")
    p.add_argument("--repeats", type=int, default=2, help="renders per scene and round (best of)")
    p.add_argument("--only", default="", help="comma-separated sections to run (patch, sphere, skip_unreachable)")
    p.add_argument("--out", default=str(ROOT / "bench" / "results"), help="results folder ('' prints only)")
    args = p.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="structcolor-bench-"))
    egg = tmp / "egg"
    t = build_tables(egg_sac_like(), BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9))
    write_tables(t, egg)
    g190 = tmp / "g190w"
    write_tables(build_tables(sinusoidal_grating(190e-9, 20e-9, size_px=256),
                              BuildParams(period_mean_m=190e-9, period_std_m=10e-9, medium_ior=1.33, resolution=256)), g190)
    out = str(tmp / "r.exr")
    sh = t.manifest["shading"]
    sections = set(filter(None, args.only.split(","))) or {"patch", "sphere", "skip_unreachable"}
    res: dict[str, object] = {"samples": args.samples, "resolution": args.resolution, "rounds": args.rounds,
                              "repeats": args.repeats, "load_average_before": list(os.getloadavg())}
    base = "principled-glossy"

    def glossy(ob):
        ss.principled_glossy(ob, sh["glossy_alpha"], sh["n1"], sh["n2"])

    # 1. Flat patch, back-scatter (coloured), sun.
    def patch(setup):
        def build():
            scene, ob = _patch_scene(args, (60, 0), (60, 0))
            setup(ob)
            return scene
        return build

    configs = {base: patch(glossy)}
    for name, mode, k in (("lobes K=8", "lobes", 8), ("lobes K=4", "lobes", 4), ("lobes K=16", "lobes", 16),
                          ("lobes K=32", "lobes", 32), ("direct", "direct", 8)):
        configs[name] = patch(lambda ob, mode=mode, k=k: scm.apply_material(ob, str(egg), mode=mode, lobes=k, base_alpha=0.0))
    # The direct path's spectral-sum reference mode at the paper's steps (issue 9: the table replaces it).
    for step in (5.0, 10.0, 50.0):
        configs[f"direct spectral {step:g} nm"] = patch(
            lambda ob, step=step: scm.apply_material(ob, str(egg), mode="direct", lobes=8, direct_spectral_step=step, base_alpha=0.0))
    if "patch" in sections:
        res["patch"] = _round_robin(configs, base, args.rounds, args.repeats, out)

    # 2. Fewer lobes on diffuse bounces (sphere over a diffuse floor).
    def sphere(setup):
        def build():
            scene, ob = _sphere_scene(args)
            setup(ob)
            return scene
        return build

    configs = {base: sphere(glossy)}
    for kd in (8, 2, 0):
        configs[f"LobesDiffuse={kd}"] = sphere(lambda ob, kd=kd: scm.apply_material(ob, str(egg), mode="lobes", lobes=8, lobes_diffuse=kd, base_alpha=0.0))
    if "sphere" in sections:
        res["sphere"] = _round_robin(configs, base, args.rounds, args.repeats, out)

    # 3. Unreachable-annulus skip: T = 190 nm in water seen at 20° (no λ reaches the disk).
    def skip_scene(setup):
        def build():
            scene, ob = _patch_scene(args, (25, 0), (20, 180))
            setup(ob)
            return scene
        return build

    def skipping(ob, skip):
        mat = scm.apply_material(ob, str(g190), mode="lobes", lobes=8, base_alpha=0.0)
        scm.script_node(mat).inputs["SkipUnreachable"].default_value = skip

    configs = {base: skip_scene(glossy)}
    for skip in (1, 0):
        configs[f"SkipUnreachable={skip}"] = skip_scene(lambda ob, skip=skip: skipping(ob, skip))
    if "skip_unreachable" in sections:
        res["skip_unreachable"] = _round_robin(configs, base, args.rounds, args.repeats, out)
    res["load_average_after"] = list(os.getloadavg())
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
