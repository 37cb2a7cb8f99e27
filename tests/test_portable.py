"""Portable .blend files (issue 7): the tables travel with the file; farm nodes render it without the add-on.

A "farm node" is a fresh Python process that imports only ``bpy`` (not the
add-on, not this repository), has its own empty Blender user folders, and
opens the .blend with scripts allowed (``use_scripts=True``, what
``blender -b file.blend -y`` does), so the ``structcolor_resolve.py`` text
module inside the file is the only structcolor code that runs there.

Images are compared as float32 EXR pixel arrays.  Direct mode has no
stochastic light sampling and the seed is fixed (not animated), so the same
scene renders bit-identically in any process: the tolerance is 1e-6 absolute
(float rounding only, e.g. another CPU kernel), against pixel values up to ~0.08.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from structcolor.addon import material as scm  # noqa: E402
from structcolor.addon import portable  # noqa: E402
from structcolor.addon import resolver  # noqa: E402
from structcolor.addon import render_cli  # noqa: E402
from structcolor.addon import scene_setup as ss  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like  # noqa: E402
from structcolor.precompute.tables import build_tables, write_tables  # noqa: E402

TOL = 1e-6

WORKER = r'''
import json, sys
import bpy

args = json.loads(sys.argv[1])
if args.get("addon"):  # a node with the add-on installed
    sys.path.insert(0, args["addon"])
    import _bootstrap
    _bootstrap.load()
    import structcolor.addon
    structcolor.addon.register()
bpy.ops.wm.open_mainfile(filepath=args["blend"], use_scripts=args["autoexec"])
scene = bpy.context.scene
paths = {}
for m in bpy.data.materials:
    if m.node_tree is None:
        continue
    for n in m.node_tree.nodes:
        if n.type == "GROUP" and n.node_tree is not None and "structcolor_osl" in n.node_tree.nodes:
            paths[m.name] = n.node_tree.nodes["structcolor_osl"].inputs["AliasTable"].default_value
st = scene.render.image_settings
st.file_format, st.color_depth, st.exr_codec = "OPEN_EXR", "32", "ZIP"
if args.get("still"):
    scene.render.filepath = args["still"]
    bpy.ops.render.render(write_still=True)
if args.get("frames"):
    scene.frame_start, scene.frame_end = args["frames"]
    scene.render.filepath = args["anim_dir"] + "/frame_####"
    bpy.ops.render.render(animation=True)
print("RESULT " + json.dumps({"paths": paths, "modules": sorted(m for m in sys.modules if "structcolor" in m),
                             "autoexec_fail": bool(bpy.app.autoexec_fail),
                             "camera": scene.camera.name if scene.camera else None,
                             "guard": "structcolor_guard" in scene.keys(), "texts": [t.name for t in bpy.data.texts]}))
'''


@pytest.fixture(scope="session")
def built_tables(tmp_path_factory) -> Path:
    """Small egg-sac tables (64² spectrum, 64² direct table): built once, copied per test."""
    d = tmp_path_factory.mktemp("portable_src") / "tables"
    hf = egg_sac_like(size_px=256, extent_m=20e-6)
    write_tables(build_tables(hf, BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9, resolution=64,
                                              direct_resolution=64)), d)
    return d


@pytest.fixture
def cache(built_tables, tmp_path) -> Path:
    """A private copy of the tables standing in for the add-on's cache folder (deleted by the tests)."""
    d = tmp_path / "cache" / "tables"
    shutil.copytree(built_tables, d)
    return d


@pytest.fixture
def handlers():
    portable.register_handlers()
    for cls in portable.classes:
        bpy.utils.register_class(cls)
    yield
    for cls in reversed(portable.classes):
        bpy.utils.unregister_class(cls)
    portable.unregister_handlers()


def _scene(tables: Path, turntable: bool = False):
    scene = ss.new_scene()
    ss.configure_render(scene, 16, (32, 32) if not turntable else (24, 24), seed=7)
    kind = "sphere" if turntable else "tube"
    ob = ss.add_mesh(scene, kind)
    ss.add_camera(scene, 50, 0, kind)
    ss.add_sun(scene, 50, 0, 3.0)
    mat = scm.apply_material(ob, str(tables), mode="direct", base_alpha=0.0)
    if turntable:  # a sphere with its pole tilted 60°, one turn in 8 frames: 45° a frame about the vertical axis
        scene.frame_start, scene.frame_end = 1, 8
        ob.rotation_euler.x = math.radians(60)
        for f, z in ((1, 0.0), (9, 2 * math.pi)):
            ob.rotation_euler.z = z
            ob.keyframe_insert("rotation_euler", index=2, frame=f)
        fc = ob.animation_data.action
        for curve in _fcurves(fc):
            for kp in curve.keyframe_points:
                kp.interpolation = "LINEAR"
    return scene, mat


def _fcurves(action):
    if hasattr(action, "fcurves"):
        return list(action.fcurves)
    out = []  # layered actions (Blender 4.4+)
    for layer in action.layers:
        for strip in layer.strips:
            for bag in strip.channelbags:
                out += list(bag.fcurves)
    return out


def _farm(tmp_path: Path, blend: Path, *, autoexec: bool = True, rc: int = 0, addon: bool = False,
          **kw) -> tuple[dict, str]:
    """Render ``blend`` in a fresh process that has never seen the add-on (a farm node).

    ``autoexec``: Python auto-run allowed (``blender -y``); Blender's default is off.
    ``addon``: the node has the add-on installed.  ``rc``: the exit status expected.
    """
    node = tmp_path / f"node{len(list(tmp_path.glob('node*')))}"
    env = dict(os.environ)
    for var in ("BLENDER_USER_CONFIG", "BLENDER_USER_SCRIPTS", "BLENDER_USER_RESOURCES", "BLENDER_USER_DATAFILES"):
        env[var] = str(node / var.lower())
    env.pop("PYTHONPATH", None)
    env.pop("STRUCTCOLOR_USER_DIR", None)
    env[portable.ENV_UNPACK_DIR] = str(tmp_path / "unpacked")
    env["TMPDIR"] = str(node / "tmp")
    (node / "tmp").mkdir(parents=True)
    script = node / "worker.py"
    script.write_text(WORKER)
    args = {"blend": str(blend), "autoexec": autoexec, **kw}
    if addon:
        args["addon"] = str(Path(__file__).resolve().parents[1])
    p = subprocess.run([sys.executable, str(script), json.dumps(args)], cwd=node, env=env,
                       capture_output=True, text=True, timeout=180)
    assert p.returncode == rc, (p.returncode, p.stderr[-3000:])
    line = next((ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")), None)
    return (json.loads(line[7:]) if line else {}), p.stderr + p.stdout


def _img(path) -> np.ndarray:
    return render_cli._read_exr_rgb(str(path))


def _coloured(img: np.ndarray) -> None:
    """The diffraction rendered (the tables were found): many strongly coloured pixels.

    (Counted, not a median over all lit pixels: with the Rayleigh–Rice default the tube's
    flanks are dimmer than the grey glossy band, issue 12; lit from 1e-6: relative units are
    capped by energy, the egg sac's colour 0.052 of issue 14's peak rule.)"""
    lit = img.reshape(-1, 3)
    lit = lit[lit.sum(axis=1) > 1e-6]
    chroma = (lit.max(axis=1) - lit.min(axis=1)) / lit.max(axis=1)
    # most lit pixels coloured (a 16² render lights ~53 tube pixels, 45 of them coloured; glossy-only: none)
    assert np.sum(chroma > 0.3) > max(20, 0.5 * lit.shape[0]), (lit.shape[0], np.sum(chroma > 0.3))


def _save(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


def test_folder_next_to_blend_renders_the_same_on_a_farm_node(cache, tmp_path, handlers):
    scene, mat = _scene(cache)
    key16 = mat[portable.PROP_KEY][:16]
    _save(tmp_path / "first" / "scene.blend")
    a = tmp_path / "A" / "scene.blend"
    _save(a)  # Save As elsewhere: the // paths held, the folder is copied from the first place
    shutil.rmtree(tmp_path / "first")
    shipped = a.parent / portable.FOLDER / key16
    assert (shipped / "manifest.json").is_file() and (shipped / "direct.exr").is_file()
    assert scm.script_node(mat).inputs["DirectTable"].default_value == f"//{portable.FOLDER}/{key16}/direct.exr"
    assert mat[portable.PROP_REL] == f"//{portable.FOLDER}/{key16}"
    text = bpy.data.texts[portable.TEXT_NAME]
    assert text.use_module and text.as_string() == Path(resolver.__file__).read_text()
    img1 = _img(render_cli.render_scene(scene, str(tmp_path / "img1.exr"))["output"])
    _coloured(img1)
    # Another machine: the .blend and its folder elsewhere; the cache and the original place gone.
    b = tmp_path / "B"
    shutil.copytree(a.parent, b)
    shutil.rmtree(cache.parent)
    a.parent.rename(tmp_path / "A_gone")
    res, log = _farm(tmp_path, b / "scene.blend", still=str(tmp_path / "img2.exr"))
    assert res["modules"] == []  # the add-on never ran there
    assert res["paths"][mat.name] == f"//{portable.FOLDER}/{key16}/alias.exr"  # Cycles resolves it
    assert "WARNING" not in log
    img2 = _img(tmp_path / "img2.exr")
    print("max |img2 - img1|", float(np.abs(img2 - img1).max()), "of max", float(img1.max()))
    assert np.abs(img2 - img1).max() <= TOL


def test_packed_tables_render_the_same_on_a_farm_node(cache, tmp_path, handlers):
    scene, mat = _scene(cache)
    key16 = mat[portable.PROP_KEY][:16]
    assert bpy.ops.structcolor.pack_tables() == {"FINISHED"}
    a = tmp_path / "A" / "scene.blend"
    _save(a)
    assert not (a.parent / portable.FOLDER).exists()  # packed: nothing next to the file
    assert {i.name for i in bpy.data.images if i.packed_file} >= {f"{portable.IMG_PREFIX}{key16}/alias.exr"}
    img1 = _img(render_cli.render_scene(scene, str(tmp_path / "img1.exr"))["output"])
    b = tmp_path / "B"
    b.mkdir()
    shutil.copy2(a, b / "scene.blend")
    # Unpack in this session: a folder next to the .blend, the packed copies dropped.
    assert bpy.ops.structcolor.unpack_tables() == {"FINISHED"}
    assert (a.parent / portable.FOLDER / key16 / "alias.exr").is_file()
    assert not [i for i in bpy.data.images if i.name.startswith(portable.IMG_PREFIX)]
    assert not mat[portable.PROP_PACK]
    shutil.rmtree(cache.parent)
    shutil.rmtree(a.parent)
    res, log = _farm(tmp_path, b / "scene.blend", still=str(tmp_path / "img2.exr"))
    assert res["modules"] == []
    assert res["paths"][mat.name] == str(tmp_path / "unpacked" / key16 / "alias.exr")
    assert "WARNING" not in log
    img2 = _img(tmp_path / "img2.exr")
    print("max |img2 - img1|", float(np.abs(img2 - img1).max()), "of max", float(img1.max()))
    assert np.abs(img2 - img1).max() <= TOL


def test_missing_tables_warn_with_the_rebuild_command(built_tables, cache, tmp_path, handlers):
    scene, mat = _scene(cache)
    key16 = mat[portable.PROP_KEY][:16]
    a = tmp_path / "A" / "scene.blend"
    _save(a)
    b = tmp_path / "B"
    b.mkdir()
    shutil.copy2(a, b / "scene.blend")  # the .blend without its folder
    shutil.rmtree(cache.parent)
    shutil.rmtree(a.parent)
    messages: list[str] = []
    assert portable.resolve_all(report=messages.append) == {mat.name: None}  # in-process: captured, no raise
    assert len(messages) == 1
    missing = portable.missing_tables(scene)
    assert len(missing) == 1 and missing[0].startswith(f"structcolor: ERROR: material '{mat.name}': table //")
    # Scripts allowed (the text module resolves): the render stops with status 2 and says how to fix it.
    res, log = _farm(tmp_path, b / "scene.blend", still=str(tmp_path / "img2.exr"), rc=2)
    for text in (messages[0], log):
        assert f"structcolor: WARNING: material '{mat.name}': diffraction tables {key16} not found" in text
        assert "structcolor build" in text and "--period-mean 230nm --period-std 72nm" in text
        assert "sha256 " in text and "--medium 1.33" in text
        # the line the add-on recorded from params.PARAMS, every option spelled (not the resolver's fallback)
        assert "--model rayleigh-rice" in text and "--period-scale-max 2" in text
    errors = [ln for ln in log.splitlines() if ln.startswith("structcolor: ERROR:")]
    assert len(errors) == 1 and f"material '{mat.name}'" in errors[0], log[-2000:]
    assert f"ship the .blend with its {portable.FOLDER} folder" in errors[0] and "structcolor build" in errors[0]
    assert not (tmp_path / "img2.exr").exists()
    # The fix the warning names: rebuilt tables, then relocate_tables(directory=...) points the material there.
    rebuilt = tmp_path / "rebuilt"
    shutil.copytree(built_tables, rebuilt / key16)
    assert bpy.ops.structcolor.relocate_tables(directory=str(rebuilt)) == {"FINISHED"}
    assert scm.script_node(mat).inputs["DirectTable"].default_value == str(rebuilt / key16 / "direct.exr")


def test_embedded_module_is_only_the_load_time_code():
    """The text every .blend carries is :mod:`resolver`: ``bpy`` and the standard library only, no
    operators, no packing or copying (those stay in the add-on, :mod:`portable`)."""
    import ast

    tree = ast.parse(Path(resolver.__file__).read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"relative import in the embedded module: line {node.lineno}"
            imported.add(str(node.module).split(".")[0])
    assert imported - {"__future__"} <= set(sys.stdlib_module_names) | {"bpy"}, imported
    defined = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    assert not {"pack", "unpack", "collect", "ensure_resolver_text", "prepare_for_save"} & defined
    assert not [n for n in tree.body if isinstance(n, ast.ClassDef)]  # no operators
    assert {"resolve_all", "check_render", "lift_guard", "apply_guard", "extract_packed"} <= defined


def _means(imgs) -> np.ndarray:
    return np.array([img.reshape(-1, 3).mean(axis=0) for img in imgs])


def _rel_diff(a: np.ndarray, b: np.ndarray) -> float:
    """Largest relative difference of mean colours (per frame, per channel), against ``a``."""
    return float((np.abs(b - a) / np.maximum(np.abs(a), 1e-12)).max())


def _animate_lights(scene, sun) -> bpy.types.Object:
    """Sun turning and brightening over frames 1-4; a point light moving and changing colour."""
    point = bpy.data.objects.new("point", bpy.data.lights.new("point", "POINT"))
    scene.collection.objects.link(point)
    point.data.shadow_soft_size = 0.0
    for f, rx, rz, energy, loc, col in ((1, 0.0, 0.0, 3.0, (1.5, -2.0, 2.0), (1.0, 1.0, 1.0)),
                                        (4, 0.5, 1.0, 5.0, (-1.5, -1.0, 2.5), (1.0, 0.4, 0.2))):
        sun.rotation_euler.x += rx
        sun.rotation_euler.z = rz
        sun.keyframe_insert("rotation_euler", frame=f)
        sun.data.energy = energy
        sun.data.keyframe_insert("energy", frame=f)
        point.location = loc
        point.keyframe_insert("location", frame=f)
        point.data.energy = 400.0
        point.data.color = col
        point.data.keyframe_insert("color", frame=f)
    scene.frame_start, scene.frame_end = 1, 4
    return point


def test_moved_folder_and_animated_lights_render_without_addon_or_autorun(cache, tmp_path, handlers):
    """Blender's default security (auto-run off), no add-on: the moved .blend + folder renders every frame right.

    The table paths are ``//`` paths Cycles resolves itself; the light parameters are
    simple-expression drivers the depsgraph evaluates without Python.
    """
    scene, mat = _scene(cache)
    scene.render.resolution_x = scene.render.resolution_y = 16
    sun = scene.objects["sun"]
    point = _animate_lights(scene, sun)
    scm.register_handlers()
    try:
        scm.sync_lights(scene)
        sn = scm.script_node(mat)
        drivers = sn.id_data.animation_data.drivers
        assert len(drivers) == 2 * 9 and all(fc.driver.is_simple_expression for fc in drivers)
        # No lag with the add-on: after a frame change the evaluated parameters are that frame's lights.
        for f in (4, 2, 3, 1):
            scene.frame_set(f)
            ev = sn.id_data.evaluated_get(bpy.context.evaluated_depsgraph_get()).nodes[sn.name]
            for i, ob in enumerate((sun, point)):
                _t, pos, axis, col, _spot = scm._light_params(ob)
                for name, want in (("Position", pos), ("Direction", axis), ("Color", col)):
                    got = tuple(ev.inputs[f"Light{i}{name}"].default_value)[:3]
                    assert np.allclose(got, want, atol=1e-5), (f, ob.name, name, got, want)
            assert tuple(sn.inputs["Light0Direction"].default_value) == pytest.approx(scm._light_params(sun)[2], abs=1e-6)
        a = tmp_path / "A" / "scene.blend"
        _save(a)
        assert sn.inputs["DirectTable"].default_value.startswith(f"//{portable.FOLDER}/")
        ref = []
        for f in range(1, 5):
            scene.frame_set(f)
            ref.append(_img(render_cli.render_scene(scene, str(tmp_path / f"ref{f}.exr"))["output"]))
    finally:
        scm.unregister_handlers()
    ref_means = _means(ref)
    print("original mean RGB per frame", ref_means.tolist())
    assert _rel_diff(ref_means[0], ref_means[3]) > 0.1  # the lights do change the picture
    # Another machine: the .blend and its folder moved, the cache and the original place gone.
    b = tmp_path / "B"
    shutil.copytree(a.parent, b)
    shutil.rmtree(cache.parent)
    a.parent.rename(tmp_path / "A_gone")
    res, log = _farm(tmp_path, b / "scene.blend", autoexec=False, frames=[1, 4], anim_dir=str(tmp_path / "farm"))
    assert res["modules"] == []  # neither the add-on nor the resolver text ran
    assert f"skipping '{portable.TEXT_NAME}'" in log and res["autoexec_fail"]  # auto-run really was off
    assert "structcolor: cannot read" not in log
    farm = [_img(tmp_path / "farm" / f"frame_{f:04d}.exr") for f in range(1, 5)]
    rel = _rel_diff(ref_means, _means(farm))
    print("farm mean RGB per frame", _means(farm).tolist(), "largest relative difference", rel,
          "max |farm - original|", max(float(np.abs(x - y).max()) for x, y in zip(farm, ref)))
    assert rel <= 0.02


def test_packed_tables_fail_loudly_without_python_and_render_with_it(cache, tmp_path, handlers):
    """Packed tables: OSL reads files only, so a node with neither the add-on nor auto-run cannot use them.

    The saved file carries the guard (its scene saved without a camera), so that node's render stops
    with an error and writes nothing, and Blender's "skipping" line names the fix; the user's live
    session keeps its camera.  With the add-on (auto-run still off) or with auto-run on, the same file
    renders like the original (issue 15)."""
    scene, mat = _scene(cache)
    scene.render.resolution_x = scene.render.resolution_y = 16
    cam = scene.camera
    assert bpy.ops.structcolor.pack_tables() == {"FINISHED"}
    a = tmp_path / "A" / "scene.blend"
    _save(a)
    # The live session never sees the guard: save_post gave the camera back.
    assert scene.camera == cam and portable.PROP_GUARD not in scene.keys()
    assert portable.GUARD_TEXT not in bpy.data.texts and len(portable.GUARD_TEXT.encode()) <= 255
    ref = _img(render_cli.render_scene(scene, str(tmp_path / "ref.exr"))["output"])
    _coloured(ref)
    b = tmp_path / "B"
    b.mkdir()
    shutil.copy2(a, b / "scene.blend")
    shutil.rmtree(cache.parent)
    shutil.rmtree(a.parent)
    shutil.rmtree(Path(portable.unpack_root()), ignore_errors=True)
    # Bare node, auto-run off: the render fails (non-zero exit), nothing is written, the log names the fix.
    for kw in ({"still": str(tmp_path / "bare.exr")}, {"frames": [1, 2], "anim_dir": str(tmp_path / "bare_anim")}):
        _res, log = _farm(tmp_path, b / "scene.blend", autoexec=False, rc=1, **kw)
        said = [ln for ln in log.splitlines() if f"skipping '{portable.GUARD_TEXT}'" in ln]
        print("bare node says:", said, [ln for ln in log.splitlines() if "camera" in ln])
        assert len(said) == 1 and "structcolor add-on" in said[0] and "blender -b -y" in said[0], log[-2000:]
        assert "Cannot render, no camera" in log, log[-2000:]
        assert "structcolor: cannot read" not in log  # no magenta render was even started
    assert not (tmp_path / "bare.exr").exists() and not list((tmp_path).glob("bare_anim/*"))
    # With the add-on (auto-run still off: its load_post lifts the guard), with auto-run on and no add-on
    # (the text module lifts it as the file loads), and with both: the camera is back, the render matches.
    rel = {}
    for name, kw in (("add-on", {"autoexec": False, "addon": True}), ("auto-run", {"autoexec": True}),
                     ("both", {"autoexec": True, "addon": True})):
        out = tmp_path / f"{name}.exr"
        res, log = _farm(tmp_path, b / "scene.blend", still=str(out), **kw)
        assert res["autoexec_fail"] == (not kw["autoexec"]) and (res["modules"] == []) == (not kw.get("addon"))
        assert res["camera"] == cam.name and not res["guard"] and portable.GUARD_TEXT not in res["texts"], res
        assert "WARNING" not in log and "Traceback" not in log, log[-2000:]
        rel[name] = _rel_diff(_means([ref])[0], _means([_img(out)])[0])
    print("packed, relative difference of the mean colour against the original render:", rel)
    assert max(rel.values()) <= 0.02


def test_failed_save_gives_the_camera_back(cache, tmp_path, handlers):
    """A save that fails after save_pre (here: the target folder is a file) still leaves the session unguarded."""
    scene, mat = _scene(cache)
    cam = scene.camera
    assert bpy.ops.structcolor.pack_tables() == {"FINISHED"}
    (tmp_path / "a_file").write_text("")
    with pytest.raises(RuntimeError):
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "a_file" / "scene.blend"))
    assert scene.camera == cam and portable.PROP_GUARD not in scene.keys()
    assert portable.GUARD_TEXT not in bpy.data.texts


def test_guard_takes_and_gives_back_cameras_and_markers(cache, handlers):
    """The guard records the scene camera and camera-bound markers and restores them exactly; only
    scenes that use packed tables are guarded; a camera the user set meanwhile is kept."""
    scene, mat = _scene(cache)
    cam = scene.camera
    cam2 = bpy.data.objects.new("cam2", bpy.data.cameras.new("cam2"))
    scene.collection.objects.link(cam2)
    other = bpy.data.scenes.new("other")
    other.camera = cam
    try:
        assert portable.apply_guard() == []  # folder layout: nothing to guard
        mat[portable.PROP_PACK] = 1
        assert portable.apply_guard() == [scene.name]
        assert scene.camera is None and other.camera == cam  # the other scene does not use the material
        assert bpy.data.texts[portable.GUARD_TEXT].use_module
        assert portable.apply_guard() == [scene.name]  # idempotent: the record is not overwritten
        assert portable.lift_guard() == [scene.name]
        assert scene.camera == cam and portable.PROP_GUARD not in scene.keys()
        assert portable.GUARD_TEXT not in bpy.data.texts
        portable.apply_guard()
        scene.camera = cam2  # the user chose another camera meanwhile
        portable.lift_guard()
        assert scene.camera == cam2
        # Camera markers would set the camera again at render time: they are taken too, and given back.
        m1, m2 = scene.timeline_markers.new("a", frame=5), scene.timeline_markers.new("b", frame=3)
        m1.camera, m2.camera = cam, None
        assert scene.camera == cam  # (Blender switched it)
        portable.apply_guard()
        assert scene.camera is None and m1.camera is None and m2.camera is None
        portable.lift_guard()
        assert scene.camera == cam and m1.camera == cam and m2.camera is None
    finally:
        bpy.data.scenes.remove(other)


def test_turntable_split_over_two_nodes_equals_one_node(cache, tmp_path, handlers):
    scene, mat = _scene(cache, turntable=True)
    a = tmp_path / "A" / "turntable.blend"
    _save(a)
    b = tmp_path / "B"
    shutil.copytree(a.parent, b)
    shutil.rmtree(cache.parent)
    blend = b / "turntable.blend"
    _farm(tmp_path, blend, frames=[1, 8], anim_dir=str(tmp_path / "one"))
    _farm(tmp_path, blend, frames=[1, 4], anim_dir=str(tmp_path / "split"))
    _farm(tmp_path, blend, frames=[5, 8], anim_dir=str(tmp_path / "split"))
    one = [_img(tmp_path / "one" / f"frame_{f:04d}.exr") for f in range(1, 9)]
    split = [_img(tmp_path / "split" / f"frame_{f:04d}.exr") for f in range(1, 9)]
    diffs = [float(np.abs(x - y).max()) for x, y in zip(one, split)]
    print("max |split - one| per frame", diffs)
    assert max(diffs) <= TOL, diffs
    steps = [float(np.abs(one[i + 1] - one[i]).max()) for i in range(7)]
    lit = [int((x.sum(axis=-1) > 1e-3).sum()) for x in one]
    print("frame-to-frame max change", steps, "lit pixels", lit)
    assert min(steps) > 1e-3 and min(lit) >= 3  # it does turn, and every frame shows colour
