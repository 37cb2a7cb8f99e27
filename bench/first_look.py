"""A first render as an artist makes it: a scan with the defaults on a sphere under sun + HDRI.

The bipm grating (``SciFiDatasets__GwiddionReader_bipm.gwy``, tables built
with the defaults: air, detected period) on a UV sphere, a sun of 3 at
45° from the camera's side plus Blender's bundled forest HDRI, 32 spp.
Renders the structcolor material at Strength 1 and 3 and a Principled
glossy of the same roughness, IOR and base layer, and prints:

* ``added_colour_share``: the share of the object's pixels where what the
  diffraction adds to the Principled glossy (the linear difference of the
  two renders) is visible colour, linear luminance ≥ 0.03 and chroma
  ``(max − min)/max`` ≥ 0.25 (:func:`visible_colour`);
* the highlight's mean colour at Strength 1 and 3 (the brightest pixels of
  the Principled render) and their chromaticity difference.

Writes ``docs/first_look.png`` (Principled | Strength 1 | Strength 3).

Usage: ``.venv/bin/python bench/first_look.py [--samples 32] [--size 96] [-o docs/first_look.png]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import _bootstrap  # noqa: E402

_bootstrap.load()

AFM_DIR = Path(os.environ.get("STRUCTCOLOR_AFM_DIR", ROOT.parent / "shared" / "afm"))
SCAN = AFM_DIR / "SciFiDatasets__GwiddionReader_bipm.gwy"
#: Linear Rec.709 luminance weights.
LUMA = np.array([0.2126, 0.7152, 0.0722])
#: What counts as visible colour: linear luminance and chroma (max − min)/max at least these.
MIN_LUMINANCE = 0.03
MIN_CHROMA = 0.25
#: The sun (θ, φ, strength) and the camera (θ, φ), degrees: the README's sun example's.
SUN = (45.0, 180.0, 3.0)
CAMERA = (30.0, 180.0)


def forest_hdri() -> Path:
    """Blender's bundled forest HDRI (the bpy package's studiolights/world folder)."""
    import bpy

    return Path(bpy.utils.system_resource("DATAFILES", path="studiolights/world")) / "forest.exr"


def visible_colour(rgb: np.ndarray) -> np.ndarray:
    """Mask of pixels whose linear RGB is visible colour (luminance and chroma thresholds above)."""
    rgb = np.asarray(rgb, dtype=np.float64)
    mx, mn = rgb.max(axis=-1), rgb.min(axis=-1)
    chroma = np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-30), 0.0)
    return (rgb @ LUMA >= MIN_LUMINANCE) & (chroma >= MIN_CHROMA)


def build_default_tables(cache: Path) -> Path:
    """The bipm grating's tables with the build defaults (``structcolor build FILE``)."""
    from structcolor.addon.render_cli import prepare_tables

    return prepare_tables(str(SCAN), None, str(cache))


def render_look(tables: Path, out: Path, material: str, strength: float = 1.0, samples: int = 32,
                size: int = 96, sun: tuple[float, float, float] = SUN,
                camera: tuple[float, float] = CAMERA) -> tuple[np.ndarray, np.ndarray]:
    """One render of the scene: (linear RGB, object coverage in [0, 1]).

    ``material``: ``structcolor`` (the defaults of ``apply_material``, at ``strength``) or
    ``principled`` (a Principled BSDF of the tables' roughness and IOR over the same base layer).
    """
    import bpy

    from structcolor.addon import scene_setup as ss
    from structcolor.addon.material import apply_material, group_node
    from structcolor.addon.render_cli import _read_exr_rgb, render_scene
    from structcolor.precompute.tables import verify_tables

    scene = ss.new_scene()
    ss.configure_render(scene, samples, (size, size))
    scene.render.film_transparent = True  # alpha: the object's coverage (the HDRI still lights it)
    ob = ss.add_mesh(scene, "sphere")
    ss.add_camera(scene, *camera, "sphere")
    ss.add_sun(scene, *sun)
    ss.set_world(scene, str(forest_hdri()))
    if material == "structcolor":
        mat = apply_material(ob, str(tables), sync=False)
        group_node(mat).inputs["Strength"].default_value = float(strength)
    else:
        sh = verify_tables(tables)["shading"]
        mat = ss.principled_glossy(ob, sh["glossy_alpha"], sh["n1"], sh["n2"])
        from structcolor.addon.material import DEFAULT_BASE_ALPHA, DEFAULT_BASE_COLOR

        bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
        bsdf.inputs["Base Color"].default_value = (*(DEFAULT_BASE_ALPHA * c for c in DEFAULT_BASE_COLOR), 1.0)
    render_scene(scene, str(out))
    import OpenEXR

    with OpenEXR.File(str(out)) as f:
        ch = f.channels()
        px = np.asarray(ch["RGBA"].pixels, dtype=np.float64) if "RGBA" in ch else None
    alpha = px[..., 3] if px is not None else np.ones(_read_exr_rgb(str(out)).shape[:2])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return _read_exr_rgb(str(out)), alpha


def measure(struct1: np.ndarray, struct3: np.ndarray, glossy: np.ndarray, coverage: np.ndarray) -> dict[str, object]:
    """The figures the module docstring names, from the three renders and the object's coverage."""
    obj = coverage > 0.99
    added = visible_colour(struct1 - glossy) & obj
    lum = glossy @ LUMA
    hl = obj & (lum >= 0.5 * lum[obj].max())
    c1, c3 = struct1[hl].mean(axis=0), struct3[hl].mean(axis=0)
    return {
        "object_pixels": int(obj.sum()),
        "added_colour_pixels": int(added.sum()),
        "added_colour_share": float(added.sum() / max(obj.sum(), 1)),
        "highlight_pixels": int(hl.sum()),
        "highlight_rgb_strength1": c1.tolist(),
        "highlight_rgb_strength3": c3.tolist(),
        "highlight_chromaticity_difference": float(np.abs(c1 / c1.sum() - c3 / c3.sum()).max()),
    }


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=32)
    ap.add_argument("--size", type=int, default=96)
    ap.add_argument("-o", "--output", default=str(ROOT / "docs" / "first_look.png"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        tables = build_default_tables(tmp / "cache")
        s1, cov = render_look(tables, tmp / "s1.exr", "structcolor", 1.0, args.samples, args.size)
        s3, _ = render_look(tables, tmp / "s3.exr", "structcolor", 3.0, args.samples, args.size)
        pg, _ = render_look(tables, tmp / "pg.exr", "principled", 1.0, args.samples, args.size)
    res = measure(s1, s3, pg, cov)
    print(json.dumps(res))
    from PIL import Image

    def srgb(x: np.ndarray) -> np.ndarray:
        x = np.clip(x, 0.0, 1.0)
        return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)

    row = np.concatenate([srgb(pg), srgb(s1), srgb(s3)], axis=1)
    Image.fromarray((row * 255 + 0.5).astype(np.uint8)).resize((row.shape[1] * 2, row.shape[0] * 2),
                                                                Image.NEAREST).save(args.output)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
