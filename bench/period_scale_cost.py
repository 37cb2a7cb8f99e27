"""Issue 17: render cost of a linked Period Scale / Orientation against constant sockets (same run).

    .venv/bin/python bench/period_scale_cost.py [--samples 32] [--resolution 48] [--repeats 5] [--quick]

Flat patch under a sun (back-scatter, coloured), egg-sac-like tables, both light
paths.  Configurations: the sockets left constant (c = 1, ψ = 0: the baseline of
its path), a constant c = 1.2, c from an image texture (a painted 1.0–1.2 map, 64²
float, UV), c from a procedural noise texture, c and ψ both from textures.  A
second scene measures the per-point unreachable skip under a linked scale
(T = 190 nm in water, camera at 10°: nothing reaches at c = 1, colour at c = 1.6):
SkipUnreachable on/off with c constant and with c from a texture.  Writes
``bench/results/period_scale_cost.json`` and ``period_scale_cost.png`` (time
ratio to the constant sockets of the same path, best of ``repeats``; the
baseline is rendered again last, so the spread between its two timings shows
the noise of the shared machine).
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
from structcolor.addon.render_cli import render_scene  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like, sinusoidal_grating  # noqa: E402
from structcolor.precompute.tables import build_tables, write_tables  # noqa: E402

from shader_cost import _patch_scene  # noqa: E402  (bench/ is on sys.path: the script's own folder)


def _group(mat):
    return next(n for n in mat.node_tree.nodes if n.type == "GROUP")


def painted_image(lo: float, hi: float, size: int = 64) -> bpy.types.Image:
    """A float image (Non-Color) ramping lo → hi along u: a painted Period Scale map."""
    import numpy as np

    img = bpy.data.images.new("period_scale_map", size, size, float_buffer=True, alpha=False)
    img.colorspace_settings.name = "Non-Color"
    u = (np.arange(size) + 0.5) / size
    val = np.broadcast_to(lo + (hi - lo) * u[None, :], (size, size))
    px = np.ones((size, size, 4), dtype=np.float32)
    px[..., :3] = val[..., None]
    img.pixels.foreach_set(px.ravel())
    return img


def link_image(mat, socket: str, lo: float, hi: float) -> None:
    nt = mat.node_tree
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = painted_image(lo, hi)
    tex.interpolation = "Linear"
    nt.links.new(tex.outputs["Color"], _group(mat).inputs[socket])


def link_noise(mat, socket: str, lo: float, hi: float) -> None:
    nt = mat.node_tree
    noise = nt.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = 5.0
    rng = nt.nodes.new("ShaderNodeMapRange")
    rng.inputs["To Min"].default_value = lo
    rng.inputs["To Max"].default_value = hi
    nt.links.new(noise.outputs["Fac"], rng.inputs["Value"])
    nt.links.new(rng.outputs["Result"], _group(mat).inputs[socket])


CONFIGS = (
    ("constant c=1, psi=0", None),
    ("constant c=1.2", "const"),
    ("c from image texture", "image"),
    ("c from noise texture", "noise"),
    ("c and psi from textures", "both"),
    ("constant c=1, psi=0 (again: noise)", None),
)


def _apply(ob, tables, mode, kind):
    mat = scm.apply_material(ob, str(tables), mode=mode, lobes=8, period_scale=1.2 if kind == "const" else 1.0, base_alpha=0.0)
    if kind == "image":
        link_image(mat, "Period Scale", 1.0, 1.2)
    elif kind == "noise":
        link_noise(mat, "Period Scale", 1.0, 1.2)
    elif kind == "both":
        link_image(mat, "Period Scale", 1.0, 1.2)
        link_noise(mat, "Orientation", -20.0, 20.0)
    return mat


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser()
    p.add_argument("--samples", type=int, default=32)
    p.add_argument("--resolution", type=int, default=96)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--quick", action="store_true", help="CI smoke run: 8 px, 2 spp, one repeat")
    p.add_argument("--out", default=str(ROOT / "bench" / "results"), help="results folder")
    args = p.parse_args(argv)
    if args.quick:
        args.samples, args.resolution, args.repeats = 2, 8, 1
    tmp = Path(tempfile.mkdtemp(prefix="structcolor-bench17-"))
    egg = tmp / "egg"
    write_tables(build_tables(egg_sac_like(size_px=512 if args.quick else 1536, extent_m=24e-6 if args.quick else 72e-6),
                              BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9)), egg)
    g190 = tmp / "g190w"
    write_tables(build_tables(sinusoidal_grating(190e-9, 20e-9, size_px=256),
                              BuildParams(period_mean_m=190e-9, period_std_m=10e-9, medium_ior=1.33, resolution=256)), g190)
    out = str(tmp / "r.exr")
    res: dict[str, object] = {"samples": args.samples, "resolution": args.resolution, "repeats": args.repeats, "rows": []}

    def patch_scene(mode, kind):
        scene, ob = _patch_scene(args, (60, 0), (60, 0))
        _apply(ob, egg, mode, kind)
        return scene

    def skip_scene(kind, skip):
        scene, ob = _patch_scene(args, (70, 180), (10, 180))
        mat = scm.apply_material(ob, str(g190), mode="lobes", lobes=8, base_alpha=0.0)
        scm.script_node(mat).inputs["SkipUnreachable"].default_value = skip
        if kind == "image":
            link_image(mat, "Period Scale", 1.0, 1.6)
        return scene

    jobs = [("patch 60/60", mode, name, (lambda m=mode, k=kind: patch_scene(m, k))) for mode in ("lobes", "direct") for name, kind in CONFIGS]
    jobs += [("unreachable 190 nm water", "lobes", name, (lambda k=kind, sk=skip: skip_scene(k, sk)))
             for name, kind, skip in (("constant c=1, skip on", None, 1), ("constant c=1, skip off", None, 0),
                                      ("c 1.0-1.6 from image, skip on", "image", 1), ("c 1.0-1.6 from image, skip off", "image", 0),
                                      ("constant c=1, skip on (again: noise)", None, 1))]
    # Round-robin over the configurations, best of the repeats: each one sees the shared
    # machine's load changes alike.
    best: dict[int, float] = {}
    last: dict[int, dict] = {}
    for _ in range(args.repeats):
        for i, (_scene, _mode, _name, build) in enumerate(jobs):
            scene = build()
            r = render_scene(scene, out)
            best[i] = min(best.get(i, float("inf")), r["seconds"])
            last[i] = r
    base: dict[str, float] = {}
    for i, (scene_name, mode, name, _build) in enumerate(jobs):
        key = f"{scene_name}/{mode}"
        base.setdefault(key, best[i])
        row = {"scene": scene_name, "mode": mode, "config": name, "seconds": best[i], "ratio": best[i] / base[key],
               "nan_count": last[i]["nan_count"], "mean_rgb": last[i]["mean_rgb"]}
        res["rows"].append(row)
        print(json.dumps(row), flush=True)
    res["threads"] = bpy.context.scene.render.threads
    res["machine"] = {"machine": platform.machine(), "cores": os.cpu_count(), "python": platform.python_version()}
    outdir = Path(args.out)
    outdir.mkdir(parents=True, exist_ok=True)
    (outdir / "period_scale_cost.json").write_text(json.dumps(res, indent=1) + "\n")
    _figure(res, outdir / "period_scale_cost.png")
    return res


def _figure(res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = [("lobes", "patch 60/60"), ("direct", "patch 60/60"), ("lobes", "unreachable 190 nm water")]
    fig, axes = plt.subplots(1, 3, figsize=(15.5, 3.8), sharex=False)
    for ax, (mode, scene) in zip(axes, groups):
        rows = [r for r in res["rows"] if r["mode"] == mode and r["scene"] == scene]
        ax.barh([r["config"] for r in rows][::-1], [r["ratio"] for r in rows][::-1], color="#4a7fb5")
        for i, r in enumerate(rows[::-1]):
            ax.text(r["ratio"], i, f" {r['ratio']:.2f}x ({r['seconds']:.2f} s)", va="center", fontsize=8)
        ax.axvline(1.0, color="k", lw=0.8)
        ax.set_xlim(0, max(r["ratio"] for r in rows) * 1.75)
        ax.set_title(f"{mode}: {scene}", fontsize=9)
        ax.tick_params(labelsize=8)
        ax.set_xlabel("render time / first row (same run)", fontsize=8)
    fig.suptitle(f"Period Scale / Orientation: linked texture vs constant ({res['resolution']}² px, {res['samples']} spp, "
                 f"best of {res['repeats']}, {res['machine']['cores']} cores)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
