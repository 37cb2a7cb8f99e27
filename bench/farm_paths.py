"""What Cycles' OSL reads with no Python running (issue 15): which table paths survive a move.

Each case saves a tiny .blend whose OSL script node emits one texel of a
2×2 float EXR (0.25, 0.5, 0.75), moves the .blend (and its ``tables/``
folder where the case has one), then renders it in a fresh process with
Python auto-run off (``open_mainfile(use_scripts=False)``), from another
working directory.  A case "reads" when the pixel is the texel's colour
(after the view transform), not Cycles' magenta for a missing texture.

    .venv/bin/python bench/farm_paths.py        # prints a table, writes bench/results/farm_paths.json

Measured on bpy 5.3.0 (2026-12-16):

    absolute path of the old place         magenta (file gone)
    //tables/t.exr                         reads  (Cycles makes string inputs absolute relative to the .blend)
    tables/t.exr (no //)                   magenta (relative to the process' working directory)
    packed image, node string = its //path magenta (OSL reads files only, never packed bytes)
    packed image, node string = its name   magenta
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

WORKER = r'''
import json, os, sys
import bpy
import numpy as np

mode, blend = sys.argv[1], sys.argv[2]
OSL = """
shader probe(string Path = "", output closure color BSDF = 0) {
  color c = (color)texture(Path, 0.5, 0.5, "interp", "closest", "width", 0.0, "wrap", "clamp");
  BSDF = c * emission();
}
"""
if mode == "make":
    cases = json.loads(sys.argv[3])
    folder = os.path.dirname(blend)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.utils.expose_bundled_modules()
    sc = bpy.context.scene
    sc.render.engine = "CYCLES"
    sc.cycles.shading_system = True
    sc.cycles.device = "CPU"
    sc.cycles.samples = 1
    sc.render.resolution_x = sc.render.resolution_y = 4
    sc.world = None
    os.makedirs(folder + "/tables", exist_ok=True)
    img = bpy.data.images.new("tex", 2, 2, float_buffer=True)
    img.colorspace_settings.name = "Non-Color"
    img.pixels = [0.25, 0.5, 0.75, 1.0] * 4
    img.filepath_raw = folder + "/tables/t.exr"
    img.file_format = "OPEN_EXR"
    img.save()
    bpy.data.images.remove(img)
    packed = bpy.data.images.load(folder + "/tables/t.exr")
    packed.name = "packed_t"
    packed.pack()
    packed.filepath = "//tables/t.exr"
    packed.use_fake_user = True
    me = bpy.data.meshes.new("p")
    me.from_pydata([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], [], [(0, 1, 2, 3)])
    ob = bpy.data.objects.new("p", me)
    sc.collection.objects.link(ob)
    cam = bpy.data.objects.new("c", bpy.data.cameras.new("c"))
    cam.location = (0, 0, 3)
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 0.5
    sc.collection.objects.link(cam)
    sc.camera = cam
    text = bpy.data.texts.new("probe.osl")
    text.from_string(OSL)
    import cycles.osl
    for name, path in cases.items():
        m = bpy.data.materials.new(name)
        nt = m.node_tree
        nt.nodes.clear()
        out = nt.nodes.new("ShaderNodeOutputMaterial")
        s = nt.nodes.new("ShaderNodeScript")
        s.mode = "INTERNAL"
        s.script = text
        cycles.osl.update_script_node(s, lambda *a: None)
        s.inputs["Path"].default_value = path.replace("{abs}", folder)
        nt.links.new(s.outputs["BSDF"], out.inputs["Surface"])
        m.use_fake_user = True
    bpy.ops.wm.save_as_mainfile(filepath=blend)
else:
    bpy.ops.wm.open_mainfile(filepath=blend, use_scripts=False)
    sc = bpy.context.scene
    ob = sc.objects["p"]
    st = sc.render.image_settings
    st.file_format, st.color_depth = "OPEN_EXR", "32"
    res = {}
    for m in bpy.data.materials:
        ob.data.materials.clear()
        ob.data.materials.append(m)
        sc.render.filepath = os.path.join(os.getcwd(), m.name + ".exr")
        bpy.ops.render.render(write_still=True)
        im = bpy.data.images.load(sc.render.filepath)
        px = np.array(im.pixels[:]).reshape(-1, 4)[:, :3].mean(axis=0)
        bpy.data.images.remove(im)
        res[m.name] = [round(float(v), 4) for v in px]
    print("RESULT " + json.dumps(res))
'''

CASES = {
    "absolute path of the old place": "{abs}/tables/t.exr",
    "//tables/t.exr": "//tables/t.exr",
    "tables/t.exr (no //)": "tables/t.exr",
    "packed image, node string = its //path": "//tables/t.exr",  # rendered after the folder is deleted
    "packed image, node string = its name": "packed_t",
}


def _run(*args: str, cwd: str) -> str:
    p = subprocess.run([sys.executable, "-c", WORKER, *args], cwd=cwd, capture_output=True, text=True,
                       timeout=300)
    if p.returncode != 0:
        raise RuntimeError(p.stderr[-2000:])
    return p.stdout


def main() -> int:
    work = Path(tempfile.mkdtemp(prefix="farm_paths-"))
    try:
        files = {k: v for k, v in CASES.items() if not k.startswith("packed")}
        packed = {k: v for k, v in CASES.items() if k.startswith("packed")}
        results = {}
        for group, with_folder in ((files, True), (packed, False)):
            a = work / "A"
            shutil.rmtree(a, ignore_errors=True)
            a.mkdir()
            _run("make", str(a / "probe.blend"), json.dumps(group), cwd=str(work))
            b = work / "B"
            shutil.rmtree(b, ignore_errors=True)
            b.mkdir()
            shutil.copy2(a / "probe.blend", b / "probe.blend")
            if with_folder:
                shutil.copytree(a / "tables", b / "tables")
            shutil.rmtree(a)
            elsewhere = work / "cwd"
            elsewhere.mkdir(exist_ok=True)
            out = _run("render", str(b / "probe.blend"), cwd=str(elsewhere))
            results.update(json.loads(next(ln for ln in out.splitlines() if ln.startswith("RESULT "))[7:]))
        texel = results["//tables/t.exr"]
        table = {}
        for name, rgb in results.items():
            reads = max(abs(x - y) for x, y in zip(rgb, texel)) < 1e-3
            table[name] = {"mean_rgb": rgb, "reads": reads}
            print(f"{name:42s} {'reads  ' if reads else 'magenta'} {rgb}")
        import bpy

        info = {"bpy": bpy.app.version_string, "cases": table}
        (ROOT / "bench" / "results").mkdir(exist_ok=True)
        (ROOT / "bench" / "results" / "farm_paths.json").write_text(json.dumps(info, indent=2) + "\n")
        return 0
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
