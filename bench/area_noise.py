"""Display-encoded pixel noise of the structcolor material at equal render time, against a Principled glossy.

    .venv/bin/python bench/area_noise.py [--scenes area,hdri] [--runs 3] [--samples 64,256] [--out FILE]

A sphere (the default egg-sac tables, the material's defaults) seen by the
perspective camera of ``render --mesh sphere``, lit by

* ``area``: one disk area light (1.5 m across, 4 m away, 300 W), black world:
  the light on the direct path (``auto`` resolves to ``direct``);
* ``hdri``: Blender's bundled forest HDRI only: the lobes;

and the same sphere with a black Principled BSDF of the same roughness and
relative IOR (``scene_setup.principled_glossy``) in the same scene.

Noise: per material, two renders at each of ``--samples`` with different
seeds; the images are scaled by one gain for both materials (exposure 0: the
converged Principled highlight's peak, the 99.9th percentile of the object's
pixels, at 1; ``--stops`` adds brighter exposures, where the colour shows and
the highlight clips), clipped to [0, 1] and sRGB-encoded, and the noise is
the RMS over the object's pixels and channels of their difference / √2 (one
render's noise, without a reference's own noise in it).  Equal time: from the
two sample counts, time = t0 + c·spp and noise = k/√spp per material; the
Principled glossy's noise is taken at the structcolor render's time at the
highest sample count.  ``ratio`` is the structcolor noise over the Principled
noise at that time (≤ 1: no noisier).
Time is this process's CPU seconds over the render (all render threads), not
wall-clock: on a shared machine the wall time of a render depends on the other
work, its CPU time much less; it includes the OSL compile at render start.
Each run rebuilds the scenes; the ratio is reported per run (the machine may
be shared: the load average is recorded before and after).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import _bootstrap  # noqa: E402

_bootstrap.load()

import bpy  # noqa: E402

from structcolor.addon import material as scm  # noqa: E402
from structcolor.addon import scene_setup as ss  # noqa: E402
from structcolor.addon.render_cli import _read_exr_rgb, render_scene  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like  # noqa: E402
from structcolor.precompute.tables import build_tables, load_tables, write_tables  # noqa: E402

FOREST = Path(bpy.utils.system_resource("DATAFILES")) / "studiolights" / "world" / "forest.exr"


def _srgb(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def _scene(kind: str, material: str, tables: Path, samples: int, res: int, seed: int, shader: dict[str, int]):
    scene = ss.new_scene()
    ss.configure_render(scene, samples, (res, res), seed=seed)
    ob = ss.add_mesh(scene, "sphere")
    ss.add_camera(scene, 60, 0, "sphere")
    if kind == "area":
        ss.add_area(scene, 50, 20, 4.0, 300.0, shape="DISK", size=1.5)
    else:
        ss.set_world(scene, str(FOREST))
    if material == "structcolor":
        mat = scm.apply_material(ob, str(tables))
        for name, value in shader.items():  # script-node inputs (e.g. AreaSamples) set by --shader
            scm.script_node(mat).inputs[name].default_value = value
    else:
        sh = load_tables(tables).manifest["shading"]
        ss.principled_glossy(ob, sh["glossy_alpha"], sh["n1"], sh["n2"])
    return scene


def _render(kind, material, tables, samples, res, seed, out, shader=None) -> tuple[np.ndarray, float, str]:
    """(linear image, CPU seconds of this process over the render (all threads), resolved mode)."""
    scene = _scene(kind, material, tables, samples, res, seed, shader or {})
    c0 = time.process_time()
    stats = render_scene(scene, out)
    cpu = time.process_time() - c0
    return _read_exr_rgb(out), cpu, str(stats.get("mode"))


def _sphere_mask(res: int, tmp: Path) -> np.ndarray:
    """The pixels the sphere covers (more than half): a white emitting sphere on black."""
    scene = ss.new_scene()
    ss.configure_render(scene, 16, (res, res))
    ob = ss.add_mesh(scene, "sphere")
    ss.add_camera(scene, 60, 0, "sphere")
    mat = bpy.data.materials.new("mask")
    nt = mat.node_tree
    for n in list(nt.nodes):
        if n.type != "OUTPUT_MATERIAL":
            nt.nodes.remove(n)
    em = nt.nodes.new("ShaderNodeEmission")
    nt.links.new(em.outputs[0], next(n for n in nt.nodes if n.type == "OUTPUT_MATERIAL").inputs["Surface"])
    ob.data.materials.append(mat)
    out = str(tmp / "mask.exr")
    render_scene(scene, out)
    return _read_exr_rgb(out).mean(axis=-1) > 0.5


def measure(kind: str, tables: Path, samples: list[int], ref_samples: int, res: int, seed0: int, tmp: Path,
            stops: list[float], shader: dict[str, int]) -> dict:
    """One run of one scene: noise and time per material and sample count, and the equal-time ratio per exposure."""
    out = str(tmp / "r.exr")
    mask = _sphere_mask(res, tmp)
    ref, _, mode = _render(kind, "principled", tables, ref_samples, res, 10_000 + seed0, out, shader)
    # Exposure 0: the Principled highlight's peak (99.9th percentile of the object's pixels) at 1.
    gain0 = 1.0 / max(float(np.percentile(ref[mask].max(axis=-1), 99.9)), 1e-12)
    res_: dict = {"object_pixels": int(mask.sum()), "gain_stop0": gain0}
    for mat in ("structcolor", "principled"):
        rows = []
        for i, spp in enumerate(samples):
            a, cpu_a, mode = _render(kind, mat, tables, spp, res, seed0 + 17 * i + 1, out, shader)
            b, cpu_b, _ = _render(kind, mat, tables, spp, res, seed0 + 17 * i + 2, out, shader)
            noise = {str(st): float(np.sqrt(np.mean((_srgb(a * gain0 * 2 ** st)[mask]
                                                     - _srgb(b * gain0 * 2 ** st)[mask]) ** 2) / 2.0))
                     for st in stops}
            rows.append({"samples": spp, "cpu_seconds": min(cpu_a, cpu_b), "noise": noise})
        res_[mat] = rows
        if mat == "structcolor":
            res_["mode"] = mode
    lo, hi = res_["principled"][0], res_["principled"][-1]
    c = (hi["cpu_seconds"] - lo["cpu_seconds"]) / max(hi["samples"] - lo["samples"], 1)
    t0 = hi["cpu_seconds"] - c * hi["samples"]
    target = res_["structcolor"][-1]
    spp_equal = max((target["cpu_seconds"] - t0) / c, 1.0) if c > 0 else float(hi["samples"])
    res_["equal_time"] = {"cpu_seconds": target["cpu_seconds"], "principled_samples": spp_equal, "ratio": {}}
    for st in map(str, stops):
        k = float(np.mean([r["noise"][st] * math.sqrt(r["samples"]) for r in res_["principled"]]))
        res_["equal_time"]["ratio"][st] = target["noise"][st] / (k / math.sqrt(spp_equal))
    return res_


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser()
    p.add_argument("--scenes", default="area,hdri")
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--samples", default="64,256", help="two sample counts (comma-separated)")
    p.add_argument("--reference-samples", type=int, default=1024, help="the Principled render that sets the exposure")
    p.add_argument("--resolution", type=int, default=128)
    p.add_argument("--stops", default="0,3", help="exposures in stops over the Principled highlight's peak at 1")
    p.add_argument("--shader", default="", help="script-node inputs, e.g. AreaSamples=4,AreaGlossySamples=2")
    p.add_argument("--out", default="", help="write the results as JSON to this file")
    args = p.parse_args(argv)
    samples = [int(s) for s in args.samples.split(",")]
    stops = [float(s) for s in args.stops.split(",")]
    shader = {k: int(v) for k, v in (kv.split("=") for kv in args.shader.split(",") if kv)}
    tmp = Path(tempfile.mkdtemp(prefix="structcolor-bench-"))
    egg = tmp / "egg"
    write_tables(build_tables(egg_sac_like(), BuildParams(period_mean_m=230e-9, period_std_m=72e-9)), egg)
    result: dict = {"samples": samples, "reference_samples": args.reference_samples, "resolution": args.resolution,
                    "stops": stops, "shader": shader,
                    "load_average_before": list(os.getloadavg())}
    for kind in args.scenes.split(","):
        runs = [measure(kind, egg, samples, args.reference_samples, args.resolution, 100 * r, tmp, stops, shader)
                for r in range(args.runs)]
        result[kind] = {"ratio": [r["equal_time"]["ratio"] for r in runs], "runs": runs}
        print(json.dumps({kind: result[kind]["ratio"]}), flush=True)
    result["load_average_after"] = list(os.getloadavg())
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    return result


if __name__ == "__main__":
    main()
