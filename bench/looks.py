"""The looks gallery: presets an artist starts from, each under three ordinary lights.

    .venv/bin/python bench/looks.py [--looks grating,beetle,eggsac] [--lights sun-hdri,area,point-camera]
        [--resolution 400x300] [--samples 64] [--out-dir docs/looks] [--md docs/looks.md]

Looks (tables built here from the repository's own synthetic scans):

* ``grating``: the *Plain Grating* preset (a 1 µm sinusoidal grating in air,
  surface n 1.5) on a sphere: rainbow orders;
* ``beetle``: a beetle-like shell (an ellipsoid) with the egg-sac-like scan in
  air, Period Scale painted from 1.0 to 1.9 by a noise texture (a bigger scale
  pushes the colour from violet towards green) over a dark chitin base layer;
* ``eggsac``: the *Egg Sac in Water* preset (the paper's set-up) on the tube.

Lights (each on a grey floor, Blender's default AgX view, OpenImageDenoise):

* ``sun-hdri``: a sun of 3 W/m² at 50° over the camera's shoulder and Blender's
  bundled forest HDRI;
* ``area``: one 1.5 m square area light of 250 W, 4 m away beside the camera
  (55° from the zenith), and a dim grey world;
* ``point-camera``: a 3 kW point light at the camera (the paper's Fig. 9), black world.

Writes one PNG per look and light to ``--out-dir`` and the gallery page
``--md`` with the command that renders each image; prints a JSON line per
image (render seconds, mean linear RGB of the object).
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import shutil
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
from structcolor.precompute.errors import UserError  # noqa: E402
from structcolor.precompute.params import EGG_SAC_IN_WATER, BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like, sinusoidal_grating  # noqa: E402
from structcolor.precompute.tables import build_tables, load_tables, write_tables  # noqa: E402

FOREST = Path(bpy.utils.system_resource("DATAFILES")) / "studiolights" / "world" / "forest.exr"

#: Look name → (title, mesh, what the artist starts from).
LOOKS = {
    "grating": ("Grating in sunlight", "sphere",
                "*Plain Grating* preset: 1 µm sinusoidal grating in air, surface n 1.5"),
    "beetle": ("Beetle-like shell, painted Period Scale", "sphere",
               "egg-sac-like scan in air, Period Scale 1.0–1.9 from a noise texture, dark chitin base"),
    "eggsac": ("The paper's egg sac in water", "tube",
               "*Egg Sac in Water* preset (μ 230 nm, water n 1.33), Strength 4, the default base layer"),
}
#: What an artist sees in each look (written after looking at the images; kept with the script
#: so that the page it writes says it too).
NOTES: dict[str, str] = {
    "grating": (
        "*Looked at:* a dark grey ball (the default base layer) with small rainbow fringes beside each "
        "highlight, the ±1 orders of the 1 µm grating: under the area light two tinted copies of the "
        "light's square hug its reflection, under the point light two coloured dots flank the highlight, "
        "under the sun they sit in the forest's reflection.  It reads as grey plastic with a faint "
        "holographic fringe, not as holographic foil: the colour covers a few per cent of the ball.  The "
        "grating runs around the vertical axis (axis tangent), so no pinch at the poles."),
    "beetle": (
        "*Looked at:* a dark brown shell with a blue-violet sheen towards the rim and mottled patches where "
        "the painted Period Scale varies; only the largest scales (about 1.8–1.9) turn it yellow-green, and "
        "only under the point light at the camera.  It looks like a dark beetle with an oily rim rather than "
        "a jewel beetle: the colour is weak against the highlight, and the noise texture's blotches read as "
        "stains, not the fine grain of real elytra.  Under the area light the soft highlight and the sheen "
        "are clean, no speckle (the area light on the direct path)."),
    "eggsac": (
        "*Looked at:* a dark grey rod with steel-blue bands along both flanks and a warm highlight line, "
        "under all three lights (Strength 4; at Strength 1 the blue is hard to see beside the base layer). "
        "It reads as blued steel or anodised metal: the real egg sac is a pale, translucent jelly, and "
        "there is no translucency here, so the name promises more than the look gives."),
}
#: Said once, above the looks.
CAVEAT = (
    "On the whole these look like dark glass or grey plastic with a coloured sheen: the structural colour "
    "is small against the highlight in the tables' relative units, so an artist raises Strength (a gain on "
    "the diffraction alone) as the egg sac does.  Rendered on this tree merged with main at a46cdf3 "
    "(the default base layer, air, the axis tangent).")
#: Light rig name → title.
LIGHTS = {"sun-hdri": "sun + forest HDRI", "area": "area light", "point-camera": "point light at the camera"}


def _tables(look: str, cache: Path) -> Path:
    d = cache / look
    if (d / "manifest.json").exists():
        try:
            load_tables(d)
            return d
        except UserError:  # an older table format: build again
            shutil.rmtree(d)
    if look == "grating":
        hf = sinusoidal_grating(1000e-9, 30e-9, size_px=512)
        params = BuildParams(period_mean_m=1000e-9, period_std_m=100e-9, filter="gaussian", layers_sigma_per_um=0.0,
                             medium_ior=1.0, material_ior=1.5)
    elif look == "beetle":
        hf = egg_sac_like()
        params = EGG_SAC_IN_WATER.replace(medium_ior=1.0)
    else:
        hf = egg_sac_like()
        params = EGG_SAC_IN_WATER
    write_tables(build_tables(hf, params), d)
    return d


def _floor(scene: bpy.types.Scene, z: float) -> None:
    me = bpy.data.meshes.new("floor")
    h = 30.0
    me.from_pydata([(-h, -h, z), (h, -h, z), (h, h, z), (-h, h, z)], [], [(0, 1, 2, 3)])
    ob = bpy.data.objects.new("floor", me)
    scene.collection.objects.link(ob)
    mat = bpy.data.materials.new("floor")
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    bsdf.inputs["Base Color"].default_value = (0.18, 0.18, 0.18, 1.0)
    bsdf.inputs["Roughness"].default_value = 0.7
    me.materials.append(mat)


def _grey_world(scene: bpy.types.Scene, level: float) -> None:
    world = bpy.data.worlds.new("grey")
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    bg.inputs["Color"].default_value = (level, level, level, 1.0)
    scene.world = world


def _paint_period_scale(mat: bpy.types.Material, lo: float, hi: float) -> None:
    """Period Scale = lo + (hi − lo)·noise, a Noise Texture over the object's coordinates."""
    nt = mat.node_tree
    group = next(n for n in nt.nodes if n.type == "GROUP")
    tc = nt.nodes.new("ShaderNodeTexCoord")
    noise = nt.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = 2.5
    noise.inputs["Detail"].default_value = 3.0
    ramp = nt.nodes.new("ShaderNodeMapRange")
    ramp.inputs["From Min"].default_value = 0.3
    ramp.inputs["From Max"].default_value = 0.7
    ramp.inputs["To Min"].default_value = lo
    ramp.inputs["To Max"].default_value = hi
    nt.links.new(tc.outputs["Object"], noise.inputs["Vector"])
    nt.links.new(noise.outputs["Fac"], ramp.inputs["Value"])
    nt.links.new(ramp.outputs["Result"], group.inputs["Period Scale"])


def render_look(look: str, light: str, tables: Path, size: tuple[int, int], samples: int, out: Path) -> dict:
    """Render one look under one light rig to ``out`` (PNG)."""
    _title, mesh, _what = LOOKS[look]
    scene = ss.new_scene()
    ss.configure_render(scene, samples, size)
    scene.cycles.use_denoising = True
    scene.cycles.denoiser = "OPENIMAGEDENOISE"
    scene.view_settings.view_transform = "AgX"
    ob = ss.add_mesh(scene, mesh)
    if look == "beetle":
        ob.scale = (1.0, 0.72, 0.55)
    if mesh == "tube":
        # The tube's axis across the camera's view: its normals then face the camera and the lamps.
        ob.rotation_euler.z = math.radians(-30.0)
    floor_z = -0.5 if mesh == "tube" else -ob.scale.z
    _floor(scene, floor_z)
    cam = ss.add_camera(scene, 62, -30, mesh)
    if light == "sun-hdri":
        ss.add_sun(scene, 50, -45, 3.0)  # over the camera's shoulder
        ss.set_world(scene, str(FOREST))
    elif light == "area":
        ss.add_area(scene, 55, -55, 4.0, 250.0, shape="SQUARE", size=1.5)  # beside the camera
        _grey_world(scene, 0.03)
    else:
        ss.add_point(scene, cam.location.copy(), 3000.0)
        scene.world = None
    kwargs: dict = {}
    if look == "beetle":
        kwargs = dict(period_scale_range=(1.0, 1.9), base_color=(0.02, 0.012, 0.006), base_alpha=0.35)
    if mesh == "sphere" and "tangent" in inspect.signature(scm.apply_material).parameters:
        kwargs["tangent"] = "z"  # grating lines around the vertical axis: no pinch at the UV sphere's poles
    if look == "eggsac":
        # The colour's peak is ~5 % of the highlight in relative units: Strength (a gain on the
        # diffraction alone) brings it up beside the base layer, as an artist would.
        kwargs["strength"] = 4.0
    mat = scm.apply_material(ob, str(tables), **kwargs)
    if look == "beetle":
        _paint_period_scale(mat, 1.0, 1.9)
    t0 = time.perf_counter()
    stats = render_scene(scene, str(out))
    return {"look": look, "light": light, "output": str(out), "seconds": time.perf_counter() - t0,
            "mode": stats.get("mode"), "mean_rgb": stats["mean_rgb"], "nan": stats["nan_count"]}


def command(look: str, light: str, args: argparse.Namespace) -> str:
    return (f".venv/bin/python bench/looks.py --looks {look} --lights {light} --resolution {args.resolution} "
            f"--samples {args.samples}")


def write_md(path: Path, out_dir: Path, args: argparse.Namespace, looks: list[str], lights: list[str]) -> None:
    rel = out_dir.relative_to(path.parent) if out_dir.is_relative_to(path.parent) else out_dir
    lines = ["# Looks", "",
             "Presets an artist starts from, each under three ordinary lights: a sun with Blender's bundled forest",
             "HDRI, one area light, a point light at the camera.  Grey floor, Blender's default AgX view,",
             f"{args.samples} samples with OpenImageDenoise, {args.resolution}.  All images: "
             "`.venv/bin/python bench/looks.py` (the command under each image renders it alone).", "",
             CAVEAT, ""]
    for look in looks:
        title, _mesh, what = LOOKS[look]
        lines += [f"## {title}", "", what + ".", ""]
        if look in NOTES:
            lines += [NOTES[look], ""]
        for light in lights:
            lines += [f"**{LIGHTS[light]}**", "", f"![{title}, {LIGHTS[light]}]({rel}/{look}_{light}.png)", "",
                      "```sh", command(look, light, args), "```", ""]
    path.write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> list[dict]:
    p = argparse.ArgumentParser()
    p.add_argument("--looks", default=",".join(LOOKS))
    p.add_argument("--lights", default=",".join(LIGHTS))
    p.add_argument("--resolution", default="400x300")
    p.add_argument("--samples", type=int, default=64)
    p.add_argument("--out-dir", default=str(ROOT / "docs" / "looks"))
    p.add_argument("--md", default=str(ROOT / "docs" / "looks.md"), help="gallery page ('' writes none)")
    p.add_argument("--cache", default="", help="table folder cache (default: a temporary folder)")
    args = p.parse_args(argv)
    looks = [x for x in args.looks.split(",") if x]
    lights = [x for x in args.lights.split(",") if x]
    for x in looks:
        if x not in LOOKS:
            p.error(f"--looks: '{x}' is not one of {', '.join(LOOKS)}")
    for x in lights:
        if x not in LIGHTS:
            p.error(f"--lights: '{x}' is not one of {', '.join(LIGHTS)}")
    w, h = (int(v) for v in args.resolution.lower().split("x"))
    out_dir = Path(args.out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    cache = Path(args.cache) if args.cache else Path(tempfile.mkdtemp(prefix="structcolor-looks-"))
    results = []
    for look in looks:
        tables = _tables(look, cache)
        for light in lights:
            r = render_look(look, light, tables, (w, h), args.samples, out_dir / f"{look}_{light}.png")
            print(json.dumps(r), flush=True)
            results.append(r)
    if args.md and set(looks) == set(LOOKS) and set(lights) == set(LIGHTS):
        write_md(Path(args.md).resolve(), out_dir, args, looks, lights)
    return results


if __name__ == "__main__":
    main()
