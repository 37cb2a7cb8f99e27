"""Issue 14: how close the no-OSL preview fallback (Eevee, Material Preview) is to the Cycles OSL render.

The demo scene (the egg-sac-like scan on a tube in water, a point light at the
camera, ``make demo``'s 18 kW) is rendered three ways:

* ``cycles``: Cycles with OSL, the full shader (the direct path for the lamp);
* ``fallback_svm``: the same material's *Eevee* output (plain nodes, no OSL)
  rendered by Cycles without OSL — the fallback's formula without Eevee's own
  approximations;
* ``eevee``: Eevee itself (``--eevee``; on a machine without a GPU it runs on
  software OpenGL and takes minutes).

CIEDE2000 per pixel (:func:`precompute.metrics.delta_e2000`, both images at the
Cycles render's 99th-percentile exposure) over the pixels where either image
shows the object.  Usage::

    .venv/bin/python bench/eevee_fallback.py [--eevee] [--resolution 240x180] [--out bench/results]
        [--png docs/eevee_fallback.png]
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


def _render_fallback_through(mat, scene) -> None:
    """Point the Cycles output at the group's Eevee output and switch OSL off."""
    from structcolor.addon import material as scm

    nt = mat.node_tree
    g = scm.group_node(mat)
    out = nt.nodes["Output (Cycles)"]
    nt.links.new(g.outputs[scm.FALLBACK_OUTPUT], out.inputs["Surface"])
    scene.cycles.shading_system = False


def run(resolution: tuple[int, int] = (240, 180), samples: int = 16, eevee: bool = False,
        png: str | None = None, cache: str | None = None) -> dict[str, object]:
    import bpy

    from structcolor.addon import render_cli
    from structcolor.addon import scene_setup as ss
    from structcolor.addon.lights import sync_lights
    from structcolor.addon.material import apply_material
    from structcolor.precompute.metrics import delta_e2000

    table_dir = render_cli.prepare_tables(None, "water", cache)
    images: dict[str, np.ndarray] = {}
    seconds: dict[str, float] = {}
    import tempfile

    tmp = Path(tempfile.mkdtemp(prefix="structcolor-eevee-bench-"))
    for kind in ("cycles", "fallback_svm") + (("eevee",) if eevee else ()):
        scene = ss.new_scene()
        ss.configure_render(scene, samples, resolution, 0)
        obj = ss.add_mesh(scene, "tube")
        cam = ss.add_camera(scene, 30.0, 180.0, "tube")
        ss.add_point(scene, cam.location.copy(), 18000.0)
        mat = apply_material(obj, str(table_dir), base_alpha=0.0)
        sync_lights(scene)
        if kind == "fallback_svm":
            _render_fallback_through(mat, scene)
        elif kind == "eevee":
            scene.render.engine = "BLENDER_EEVEE"
            if hasattr(scene, "eevee"):
                scene.eevee.taa_render_samples = samples
        t0 = time.perf_counter()
        if kind == "eevee":
            scene.render.image_settings.file_format = "OPEN_EXR"
            scene.render.image_settings.color_depth = "32"
            scene.render.filepath = str(tmp / "eevee.exr")
            bpy.ops.render.render(write_still=True)
            images[kind] = render_cli._read_exr_rgb(str(tmp / "eevee.exr"))
        else:
            render_cli.render_scene(scene, str(tmp / f"{kind}.exr"))
            images[kind] = render_cli._read_exr_rgb(str(tmp / f"{kind}.exr"))
        seconds[kind] = time.perf_counter() - t0
    ref = images["cycles"]
    result: dict[str, object] = {"resolution": list(resolution), "samples": samples, "seconds": seconds,
                                 "scene": "egg-sac-like tube in water, 18 kW point light at the camera (make demo)"}
    for kind, img in images.items():
        if kind == "cycles":
            continue
        mask = (ref.max(axis=-1) > 1e-3) | (img.max(axis=-1) > 1e-3)
        de = delta_e2000(ref, img)[mask]
        result[kind] = {
            "delta_e2000_median": float(np.median(de)),
            "delta_e2000_mean": float(np.mean(de)),
            "delta_e2000_p90": float(np.percentile(de, 90)),
            "mean_rgb": [float(x) for x in img.reshape(-1, 3).mean(axis=0)],
            "pixels": int(mask.sum()),
        }
    result["cycles_mean_rgb"] = [float(x) for x in ref.reshape(-1, 3).mean(axis=0)]
    obj = ref.max(axis=-1) > 1e-3
    result["cycles_clipped_fraction"] = float(np.mean(ref[obj].max(axis=-1) > 1.0)) if obj.any() else 0.0
    result["cycles_object_blue_p90"] = float(np.percentile(ref[obj][:, 2], 90)) if obj.any() else 0.0
    if png:
        _side_by_side(images, Path(png))
        result["png"] = str(png)
    return result


def _side_by_side(images: dict[str, np.ndarray], path: Path) -> None:
    """Cycles | fallback (| Eevee) as one sRGB PNG (Standard view, no exposure change)."""
    import bpy

    order = [k for k in ("cycles", "eevee", "fallback_svm") if k in images]
    row = np.concatenate([images[k] for k in order], axis=1)
    h, w, _ = row.shape
    img = bpy.data.images.new("side_by_side", w, h, float_buffer=True)
    rgba = np.concatenate([row[::-1], np.ones((h, w, 1))], axis=-1)  # Blender images start at the bottom row
    img.pixels.foreach_set(rgba.astype(np.float32).ravel())
    path.parent.mkdir(parents=True, exist_ok=True)
    img.filepath_raw = str(path)
    img.file_format = "PNG"
    img.save()
    bpy.data.images.remove(img)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--eevee", action="store_true", help="also render with Eevee (slow without a GPU)")
    ap.add_argument("--resolution", default="240x180")
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--png", help="write Cycles | Eevee | fallback side by side here")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results"), help="folder of eevee_fallback.json")
    args = ap.parse_args(argv)
    w, h = (int(x) for x in args.resolution.split("x"))
    res = run((w, h), args.samples, args.eevee, args.png)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "eevee_fallback.json").write_text(json.dumps(res, indent=2))
    print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
