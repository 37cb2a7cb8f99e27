"""The render front door (addon/render_cli.py), meshes, modes and light linking."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from structcolor.addon import material as scm  # noqa: E402
from structcolor.addon import render_cli  # noqa: E402
from structcolor.addon import scene_setup as ss  # noqa: E402
from structcolor.precompute.errors import UserError  # noqa: E402


@pytest.fixture(scope="session")
def tables(egg_1536_tables):
    """The default egg-sac tables (conftest: built once per session, shared with test_shader)."""
    return egg_1536_tables


def _cli(capsys, *args):
    rc = render_cli.main(["--base-alpha", "0", *(str(a) for a in args)])  # no base layer: the material alone
    out, err = capsys.readouterr()
    return rc, out, err


def test_cli_json_plane(tables, tmp_path, capsys):
    out_png = tmp_path / "patch.png"
    rc, out, err = _cli(capsys, tables, "-o", out_png, "--sun", "60,0,3", "--camera", "60,0", "--samples", 8,
                        "--resolution", "16x16", "--json")
    assert rc == 0, err
    res = json.loads(out)  # stdout is only the JSON (Blender's log goes to stderr)
    assert set(res) >= {"seconds", "mean_rgb", "nan_count", "inf_count", "output"}
    assert res["nan_count"] == 0 and res["inf_count"] == 0 and res["seconds"] > 0
    assert res["mode"] == "direct"  # only a sun: auto picks the noise-free path
    assert out_png.is_file() and out_png.stat().st_size > 0
    assert res["mean_rgb"][2] > res["mean_rgb"][0] > 0


def test_cli_exr_is_linear(tables, tmp_path, capsys):
    out_exr = tmp_path / "patch.exr"
    rc, out, _ = _cli(capsys, tables, "-o", out_exr, "--sun", "60,0,3", "--camera", "60,0", "--samples", 4,
                      "--resolution", "8x8", "--json", "--mode", "direct")
    assert rc == 0
    img = render_cli._read_exr_rgb(str(out_exr))
    assert np.allclose(img.reshape(-1, 3).mean(axis=0), json.loads(out)["mean_rgb"])


@pytest.mark.parametrize("args", [
    ["--mesh", "sphere", "--sun", "50,0,3", "--camera", "45,0"],
    ["--mesh", "tube", "--medium", "water", "--point-at-camera", "400", "--camera", "55,0"],
])
@pytest.mark.parametrize("material", ["structcolor", "principled-glossy"])
def test_sphere_and_tube_render_clean(tables, tmp_path, capsys, args, material):
    out_exr = tmp_path / "obj.exr"
    rc, out, err = _cli(capsys, tables, "-o", out_exr, *args, "--samples", 8, "--resolution", "40x40", "--json",
                        "--material", material)  # auto: the direct path for these delta lights
    assert rc == 0, err
    res = json.loads(out)
    assert res["nan_count"] == 0 and res["inf_count"] == 0
    img = render_cli._read_exr_rgb(str(out_exr)).reshape(-1, 3)
    if material == "structcolor":
        lit = img[img.sum(axis=1) > 1e-4]
        assert lit.shape[0] > 10
        chroma = (lit.max(axis=1) - lit.min(axis=1)) / lit.max(axis=1)
        assert np.median(chroma) > 0.3  # coloured, not grey


def test_cli_user_errors(tables, tmp_path, capsys):
    rc, _, err = _cli(capsys, tables, "-o", tmp_path / "x.jpg")
    assert rc == 2 and err.strip().count("\n") == 0 and "png or .exr" in err
    rc, _, err = _cli(capsys, tmp_path / "missing.gwy", "-o", tmp_path / "x.png")
    assert rc == 2 and "no such file" in err
    rc, _, err = _cli(capsys, tables, "-o", tmp_path / "x.png", "--camera", "95,0")
    assert rc == 2
    rc, _, err = _cli(capsys, tables, "-o", tmp_path / "x.png", "--medium", "air")
    assert rc == 2 and "n1 = 1.33" in err
    rc, _, err = _cli(capsys, tables, "-o", tmp_path / "x.png", "--mesh", "cube")
    assert rc == 2


def test_no_uv_map_is_a_user_error(tables):
    scene = ss.new_scene()
    ob = ss.add_mesh(scene, "plane", with_uv=False)
    with pytest.raises(UserError, match="no UV map"):
        scm.apply_material(ob, str(tables), base_alpha=0.0)
    with pytest.raises(UserError, match="not a structcolor table folder"):
        scm.apply_material(ss.add_mesh(scene, "plane"), str(tables.parent), base_alpha=0.0)


def test_apply_twice_does_not_duplicate(tables):
    scene = ss.new_scene()
    ob = ss.add_mesh(scene, "plane")
    m1 = scm.apply_material(ob, str(tables), lobes=4, base_alpha=0.0)
    n_mat, n_grp, n_txt = len(bpy.data.materials), len(bpy.data.node_groups), len(bpy.data.texts)
    m2 = scm.apply_material(ob, str(tables), lobes=6, base_alpha=0.0)
    assert m1 == m2 and len(ob.data.materials) == 1
    assert (len(bpy.data.materials), len(bpy.data.node_groups), len(bpy.data.texts)) == (n_mat, n_grp, n_txt)
    g = next(n for n in m2.node_tree.nodes if n.type == "GROUP")
    assert g.inputs["Lobes"].default_value == 6
    sn = scm.script_node(m2)
    assert sn.inputs["AliasTable"].default_value.endswith("alias.exr")
    assert sn.inputs["MediumIOR"].default_value == pytest.approx(1.33)


def test_auto_mode_and_light_linking(tables, tmp_path):
    """Sun only → direct; sun + a lit world → hybrid with the sun excluded from the object's closures."""
    scene = ss.new_scene()
    ss.configure_render(scene, 16, (12, 12))
    ob = ss.add_mesh(scene, "plane")
    ss.add_camera(scene, 60, 0)
    sun = ss.add_sun(scene, 60, 0, 3.0)
    mat = scm.apply_material(ob, str(tables), base_alpha=0.0)
    assert scm.sync_lights(scene)["mode"] == "direct"
    direct = render_cli.render_scene(scene, str(tmp_path / "d.exr"))["mean_rgb"]
    world = bpy.data.worlds.new("dim")  # lit (→ hybrid) but too dark to change the image
    next(n for n in world.node_tree.nodes if n.type == "BACKGROUND").inputs["Color"].default_value = (1e-7, 1e-7, 1e-7, 1)
    scene.world = world
    info = scm.sync_lights(scene)
    assert info["mode"] == "hybrid" and info["direct_lights"] == [sun.name]
    assert scm.script_node(mat).inputs["Mode"].default_value == 2
    coll = sun.light_linking.receiver_collection
    assert coll is not None and ob.name in coll.objects
    assert all(e.light_linking.link_state == "EXCLUDE" for e in coll.collection_objects)
    hybrid = render_cli.render_scene(scene, str(tmp_path / "h.exr"))
    # No double counting: the lobes do not see the sun again (they would add ~1x more, noisily).
    assert np.allclose(hybrid["mean_rgb"], direct, rtol=0.01), (hybrid["mean_rgb"], direct)
    # Back to lobes: linking removed.
    mat[scm._PROP] = "lobes"
    scm.sync_lights(scene)
    assert sun.light_linking.receiver_collection is None


def test_sync_follows_animated_light(tables, tmp_path):
    scene = ss.new_scene()
    ss.configure_render(scene, 4, (8, 8))
    ob = ss.add_mesh(scene, "plane")
    ss.add_camera(scene, 60, 0)
    sun = ss.add_sun(scene, 60, 0, 3.0)
    mat = scm.apply_material(ob, str(tables), mode="direct", base_alpha=0.0)
    sun.data.energy = 6.0
    scm.register_handlers()
    try:
        a = render_cli.render_scene(scene, str(tmp_path / "a.exr"))["mean_rgb"]
        sun.data.energy = 3.0
        scene.frame_set(2)  # frame_change_post handler syncs (drivers carry the value into the render)
        assert scm.script_node(mat).inputs["Light0Color"].default_value[0] == pytest.approx(3.0)
    finally:
        scm.unregister_handlers()
    b = render_cli.render_scene(scene, str(tmp_path / "b.exr"))["mean_rgb"]
    assert np.allclose(np.asarray(a), 2 * np.asarray(b), rtol=1e-4)


def test_default_scan_renders(tmp_path, capsys, monkeypatch):
    """No source: the embedded egg-sac scan in water, built once into the cache."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    rc, out, err = _cli(capsys, "-o", tmp_path / "d.exr", "--sun", "60,0,3", "--camera", "60,0", "--samples", 2,
                        "--resolution", "8x8", "--json")
    assert rc == 0, err
    res = json.loads(out)
    assert (tmp_path / "cache" / "structcolor" / "tables").is_dir()
    manifest = json.loads((render_cli.Path(res["tables"]) / "manifest.json").read_text())
    assert manifest["shading"]["n1"] == pytest.approx(1.33)
    assert manifest["band"]["period_mean_m"] == pytest.approx(230e-9)
    assert res["mean_rgb"][2] > 0


def test_light_sync_handlers_survive_opening_a_file():
    """Light sync keeps working after the user opens another file (persistent handlers)."""
    import bpy

    from structcolor.addon import material

    material.register_handlers()
    try:
        bpy.ops.wm.read_homefile(use_factory_startup=True)
        assert material._handler in bpy.app.handlers.render_pre
        assert material._handler in bpy.app.handlers.frame_change_post
    finally:
        material.unregister_handlers()
    assert material._handler not in bpy.app.handlers.render_pre


def test_denoise_and_lobe_roughness_flags(tmp_path):
    """--denoise (OpenImageDenoise) brings a noisy lobe render closer to a converged one."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    import run as bench_run

    from structcolor.addon import render_cli
    from structcolor.precompute.metrics import relative_rmse

    # A smooth, moderately bright sky (no firefly-making sun): noise the denoiser can remove.
    sky = bench_run.write_sky(tmp_path / "sky.exr", 64, sun_strength=0.0, sky_level=10.0)
    base = ["--mesh", "sphere", "--hdri", str(sky), "--resolution", "32x32", "--mode", "lobes"]

    def render(*extra: str) -> np.ndarray:
        out = tmp_path / f"r{len(list(tmp_path.iterdir()))}.exr"
        assert render_cli.main([*base, *extra, "-o", str(out)]) == 0
        return render_cli._read_exr_rgb(str(out))

    ref = render("--samples", "256")
    raw = render("--samples", "4")
    den = render("--samples", "4", "--denoise")
    assert relative_rmse(ref, den) < relative_rmse(ref, raw)
    narrow = render("--samples", "4", "--lobe-roughness", "0.02")
    assert np.all(np.isfinite(narrow)) and not np.array_equal(narrow, raw)
    assert render_cli.main([*base, "--samples", "1", "--lobe-roughness", "2", "-o", str(tmp_path / "x.exr")]) == 2
