"""Issue 14, headless: visible by default, per-material settings, non-destructive light linking,
honest about devices, the no-OSL fallback, the Normal input, artist wording, Clear Cache."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import structcolor  # noqa: E402
from structcolor.addon import jobs, linking, operators, panels, render_cli  # noqa: E402
from structcolor.addon import material as scm  # noqa: E402
from structcolor.addon import scene_setup as ss  # noqa: E402
from structcolor.addon.properties import settings_for  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


pytestmark = pytest.mark.usefixtures("user_dir")


@pytest.fixture()
def blender():
    bpy.ops.wm.read_homefile(use_factory_startup=True)
    structcolor.register()
    for ob in list(bpy.data.objects):
        if ob.type == "MESH":
            bpy.data.objects.remove(ob)
    yield bpy
    structcolor.unregister()
    bpy.ops.wm.read_homefile(use_factory_startup=True)


def _plane(name: str, x: float = 0.0) -> bpy.types.Object:
    bpy.ops.mesh.primitive_plane_add(size=2.0, location=(x, 0.0, 0.0))
    ob = bpy.context.active_object
    ob.name = name
    return ob


def _select_only(ob: bpy.types.Object) -> None:
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    ob.select_set(True)
    bpy.context.view_layer.objects.active = ob


def _grating(period_nm: float = 1000.0) -> None:
    s = settings_for(bpy.context)
    s.grating_period_nm = period_nm
    assert bpy.ops.structcolor.use_sample(source="GRATING") == {"FINISHED"}
    s.resolution = "256"


@pytest.fixture(scope="module")
def sun_example(tmp_path_factory, afm_dir):
    """The README's sun example on a real scan (Park XEI grooves in air), small: the grooves' second
    harmonic (1.43 µm, ``build --period-mean 1.43um``), whose ring lies outside the highlight."""
    out = tmp_path_factory.mktemp("sun")
    src = afm_dir / "erma0x__topography_in_nanometers.txt"
    tables = out / "tables"
    from structcolor import cli

    assert cli.main(["build", str(src), "--medium", "air", "--period-mean", "1.43um", "-o", str(tables)]) == 0
    exr = out / "sun.exr"
    rc = render_cli.main([str(tables), "-o", str(exr), "--mesh", "sphere", "--sun", "45,180,3", "--medium", "air",
                          "--samples", "4", "--resolution", "96x96", "--cache", str(out / "cache")])
    assert rc == 0
    return render_cli._read_exr_rgb(str(exr))


class TestVisibleByDefault:
    def test_readme_sun_example_shows_a_rainbow_without_clipping(self, sun_example) -> None:
        img = sun_example
        peak = img.max(axis=-1)
        lit = peak > 0.02
        assert lit.sum() > 30, "the sun example renders (almost) black"
        # A rainbow: well-saturated pixels of different dominant hues (red/orange and blue).
        rgb = img[lit]
        chroma = (rgb.max(axis=-1) - rgb.min(axis=-1)) / rgb.max(axis=-1)
        col = rgb[chroma > 0.4]
        assert (col[:, 0] >= col.max(axis=-1)).sum() >= 5  # red-dominant
        assert (col[:, 2] >= col.max(axis=-1)).sum() >= 5  # blue-dominant
        # Under a sun of 3 in air the highlight peaks near 3 (R0 0.048); the colour (energy-capped,
        # issue 12) stays below it: almost none of it clips.
        assert np.mean(col.max(axis=-1) > 1.0) < 0.1

    def test_strength_is_the_diffraction_gain(self, blender, tmp_path) -> None:
        scene = ss.new_scene()
        ss.configure_render(scene, 1, (6, 6))
        ob = ss.add_mesh(scene, "plane")
        ss.add_camera(scene, 60, 0)
        ss.add_sun(scene, 60, 0, 3.0)
        tables = render_cli.prepare_tables(None, "water", str(tmp_path / "cache"))
        mat = scm.apply_material(ob, str(tables), mode="direct", base_alpha=0.0)
        g = scm.group_node(mat)
        sock = g.inputs["Strength"]
        assert sock.default_value == 1.0
        item = next(i for i in g.node_tree.interface.items_tree if i.name == "Strength")
        assert (item.min_value, item.max_value) == (0.0, 20.0) and "paper" in item.description
        means = []
        for strength in (1.0, 2.0, 0.0):
            sock.default_value = strength
            g.inputs["Glossy"].default_value = 0.0
            means.append(np.asarray(render_cli.render_scene(scene, str(tmp_path / "s.exr"))["mean_rgb"]))
        # retro-reflection at 60°: the colour is there at sun 3 (0.0106 in blue: issue 12's energy cap puts
        # the egg sac's relative scale at 0.052 of the peak rule, which gave 0.2)
        assert means[0].max() > 0.005
        np.testing.assert_allclose(means[1], 2 * means[0], rtol=1e-4)
        assert means[2].max() < 1e-6


class TestPerMaterial:
    def test_two_materials_panel_follows_active_and_apply_touches_only_selected(self, blender) -> None:
        a, b = _plane("A", -3.0), _plane("B", 3.0)
        _select_only(a)
        _grating(1000.0)
        assert bpy.ops.structcolor.apply() == {"FINISHED"}
        mat_a = a.active_material
        assert mat_a.structcolor.grating_period_nm == 1000.0 and mat_a.structcolor.tables_ready
        tables_a = scm.script_node(mat_a).inputs["AliasTable"].default_value
        # B: a new material of its own, from the scene's defaults; A is untouched.
        _select_only(b)
        assert settings_for(bpy.context) == bpy.context.scene.structcolor
        _grating(2000.0)
        assert bpy.ops.structcolor.apply() == {"FINISHED"}
        mat_b = b.active_material
        assert mat_b != mat_a and a.active_material == mat_a
        assert scm.script_node(mat_a).inputs["AliasTable"].default_value == tables_a
        assert scm.script_node(mat_b).inputs["AliasTable"].default_value != tables_a
        assert scm.script_node(mat_a).id_data != scm.script_node(mat_b).id_data  # a node group each
        # The panel edits the active object's material.
        _select_only(a)
        assert settings_for(bpy.context) == mat_a.structcolor
        _select_only(b)
        assert settings_for(bpy.context) == mat_b.structcolor and mat_b.structcolor.grating_period_nm == 2000.0
        # Editing B's settings and re-applying updates B only.
        scm.group_node(mat_a).inputs["Strength"].default_value = 3.0
        mat_b.structcolor.material_ior = 1.7
        assert bpy.ops.structcolor.apply() == {"FINISHED"}
        assert b.active_material == mat_b and scm.script_node(mat_b).inputs["MaterialIOR"].default_value == pytest.approx(1.7)
        assert scm.script_node(mat_a).inputs["MaterialIOR"].default_value == pytest.approx(1.56)
        assert scm.group_node(mat_a).inputs["Strength"].default_value == 3.0
        assert len([m for m in bpy.data.materials if m.get(operators.MATERIAL_MARKER)]) == 2

    def test_apply_respects_the_active_slot(self, blender) -> None:
        ob = _plane("Slots")
        red, blue = bpy.data.materials.new("red"), bpy.data.materials.new("blue")
        ob.data.materials.append(red)
        ob.data.materials.append(blue)
        ob.active_material_index = 1
        _select_only(ob)
        _grating()
        assert bpy.ops.structcolor.apply() == {"FINISHED"}
        assert ob.material_slots[0].material == red
        assert scm.group_node(ob.material_slots[1].material) is not None

    def test_reapply_keeps_the_users_links_into_the_group(self, blender) -> None:
        ob = _plane("Bumpy")
        _select_only(ob)
        _grating()
        assert bpy.ops.structcolor.apply() == {"FINISHED"}
        mat = ob.active_material
        nt = mat.node_tree
        bump = nt.nodes.new("ShaderNodeBump")
        nt.links.new(bump.outputs["Normal"], scm.group_node(mat).inputs["Normal"])
        assert bpy.ops.structcolor.apply() == {"FINISHED"}
        assert scm.group_node(mat).inputs["Normal"].is_linked

    def test_operators_are_undoable(self, blender) -> None:
        for op in ("apply", "precompute", "import_scan", "preset_load", "use_sample"):
            cls = getattr(bpy.types, f"STRUCTCOLOR_OT_{op}")
            assert "UNDO" in cls.bl_options, op


class TestLightLinking:
    def _scene(self, tmp_path):
        scene = ss.new_scene()
        ss.configure_render(scene, 1, (6, 6))
        ob = ss.add_mesh(scene, "plane")
        ss.add_camera(scene, 60, 0)
        sun = ss.add_sun(scene, 60, 0, 3.0)
        world = bpy.data.worlds.new("lit")  # → hybrid: the sun must be excluded from the closures
        scene.world = world
        other = bpy.data.objects.new("other", bpy.data.meshes.new("other"))
        scene.collection.objects.link(other)
        mine = bpy.data.collections.new("MyLinks")
        mine.objects.link(other)
        mine.collection_objects[0].light_linking.link_state = "INCLUDE"
        blockers = bpy.data.collections.new("MyBlockers")
        sun.light_linking.receiver_collection = mine
        sun.light_linking.blocker_collection = blockers
        tables = render_cli.prepare_tables(None, "water", str(tmp_path / "cache"))
        return scene, ob, sun, other, mine, blockers, tables

    @staticmethod
    def _snapshot(coll):
        return sorted((o.name, e.light_linking.link_state) for o, e in zip(coll.objects, coll.collection_objects))

    def test_added_to_the_users_set_and_restored_exactly(self, blender, tmp_path) -> None:
        scene, ob, sun, other, mine, blockers, tables = self._scene(tmp_path)
        before = self._snapshot(mine)
        scm.apply_material(ob, str(tables), base_alpha=0.0)
        assert scm.sync_lights(scene)["mode"] == "hybrid"
        assert sun.light_linking.receiver_collection == mine  # the user's set stays
        assert sun.light_linking.blocker_collection == blockers
        assert self._snapshot(mine) == sorted(before + [(ob.name, "EXCLUDE")])
        # The material removed from the object: exactly what was there.
        ob.data.materials.clear()
        scm.sync_lights(scene)
        assert self._snapshot(mine) == before and sun.light_linking.receiver_collection == mine
        assert linking.STATE_KEY not in sun

    def test_an_object_already_in_the_set_gets_its_state_back(self, blender, tmp_path) -> None:
        scene, ob, sun, other, mine, blockers, tables = self._scene(tmp_path)
        mine.objects.link(ob)
        mine.collection_objects[-1].light_linking.link_state = "INCLUDE"
        before = self._snapshot(mine)
        scm.apply_material(ob, str(tables), base_alpha=0.0)
        scm.sync_lights(scene)
        assert (ob.name, "EXCLUDE") in self._snapshot(mine)
        structcolor.unregister()  # extension disabled
        try:
            assert self._snapshot(mine) == before
        finally:
            structcolor.register()

    def test_without_user_linking_ours_is_removed_again(self, blender, tmp_path) -> None:
        scene, ob, sun, other, mine, blockers, tables = self._scene(tmp_path)
        sun.light_linking.receiver_collection = None
        n_coll = len(bpy.data.collections)
        scm.apply_material(ob, str(tables), base_alpha=0.0)
        scm.sync_lights(scene)
        coll = sun.light_linking.receiver_collection
        assert coll is not None and ob.name in coll.objects
        structcolor.unregister()
        try:
            assert sun.light_linking.receiver_collection is None and len(bpy.data.collections) == n_coll
        finally:
            structcolor.register()


class TestDevices:
    def test_apply_never_changes_the_device(self, blender) -> None:
        scene = bpy.context.scene
        scene.render.engine = "CYCLES"
        scene.cycles.device = "GPU"
        ob = _plane("Dev")
        _select_only(ob)
        _grating()
        assert bpy.ops.structcolor.apply() == {"FINISHED"}
        assert scene.cycles.device == "GPU"

    def test_warnings_name_what_the_user_gets(self, blender, monkeypatch, capsys) -> None:
        scene = bpy.context.scene
        scene.render.engine = "CYCLES"
        scene.cycles.shading_system = True
        scene.cycles.device = "CPU"
        assert scm.osl_support(scene) is None
        scene.cycles.device = "GPU"
        for backend in ("CUDA", "HIP", "METAL", "ONEAPI"):
            monkeypatch.setattr(scm, "compute_backend", lambda b=backend: b)
            msg = scm.osl_support(scene)
            assert msg and backend in msg and "CPU" in msg
        monkeypatch.setattr(scm, "compute_backend", lambda: "OPTIX")
        assert "shadows" in scm.osl_support(scene)
        scene.render.engine = "BLENDER_EEVEE"
        assert "Eevee" in scm.osl_support(scene) and "fallback" in scm.osl_support(scene)
        # The panel says it, and a render prints it.
        ob = _plane("Warn")
        _select_only(ob)
        _grating()
        assert bpy.ops.structcolor.apply() == {"FINISHED"}  # reports that it switched to Cycles
        assert scene.render.engine == "CYCLES" and scene.cycles.device == "GPU"
        scene.render.engine = "BLENDER_EEVEE"  # the artist previews in Eevee afterwards
        from test_addon import _FakeLayout

        layout = _FakeLayout([])
        panels.draw_main(layout, bpy.context)
        assert any(e[0] == "label" and "Eevee" in e[1] for e in layout.log)
        assert "Eevee cannot run OSL" in (scm.render_warning(scene) or "")
        scm._render_init(scene)
        assert "structcolor: warning: Eevee" in capsys.readouterr().err


class TestFallback:
    def test_fallback_in_the_same_group_shows_the_colour(self, blender, tmp_path) -> None:
        """The group's Eevee output (no OSL) rendered by Cycles without OSL, against the OSL render."""
        import sys

        sys.path.insert(0, str(ROOT / "bench"))
        import eevee_fallback

        res = eevee_fallback.run((64, 48), 4, eevee=False, cache=str(tmp_path / "cache"))
        fb = res["fallback_svm"]
        assert max(fb["mean_rgb"]) > 0.5 * max(res["cycles_mean_rgb"])  # not black
        assert fb["delta_e2000_median"] < 2.0 and fb["delta_e2000_p90"] < 15.0
        # The demo scene (make demo's light): blue flanks, highlight not blown.
        assert res["cycles_clipped_fraction"] < 0.02
        assert res["cycles_object_blue_p90"] > 0.1

    def test_material_has_an_eevee_output_from_the_group(self, blender, tmp_path) -> None:
        scene = ss.new_scene()
        ob = ss.add_mesh(scene, "plane")
        mat = scm.apply_material(ob, render_cli.prepare_tables(None, "water", str(tmp_path / "cache")).as_posix(), base_alpha=0.0)
        outs = {n.target: n for n in mat.node_tree.nodes if n.type == "OUTPUT_MATERIAL"}
        assert set(outs) == {"CYCLES", "EEVEE"}
        link = outs["EEVEE"].inputs["Surface"].links[0]
        assert link.from_node == scm.group_node(mat) and link.from_socket.name == scm.FALLBACK_OUTPUT
        img = scm.group_node(mat).node_tree.nodes[scm.DIRECT_IMAGE_NODE].image
        assert img is not None and Path(img.filepath).name == "direct.exr" and img.colorspace_settings.name == "Non-Color"
        assert not any(n.type == "SCRIPT" for n in _upstream(outs["EEVEE"]))

    def test_key_light_is_synced_and_headlight_without_one(self, blender, tmp_path) -> None:
        scene = ss.new_scene()
        ob = ss.add_mesh(scene, "plane")
        mat = scm.apply_material(ob, render_cli.prepare_tables(None, "water", str(tmp_path / "cache")).as_posix(), base_alpha=0.0)
        nodes = scm.group_node(mat).node_tree.nodes
        assert nodes[scm.KEY_HEAD_NODE].outputs[0].default_value == 1.0
        sun = ss.add_sun(scene, 40, 90, 5.0)
        scm.sync_lights(scene)
        assert nodes[scm.KEY_SUN_NODE].outputs[0].default_value == 1.0
        assert nodes[scm.KEY_HEAD_NODE].outputs[0].default_value == 0.0
        d = [nodes[scm.KEY_DIR_NODE].inputs[i].default_value for i in range(3)]
        expect = ss.direction(40, 90)
        np.testing.assert_allclose(d, tuple(expect), atol=1e-5)
        assert nodes[scm.KEY_RGB_NODE].inputs[0].default_value == pytest.approx(5.0)
        del sun


def _upstream(node):
    seen, todo = [], [node]
    while todo:
        n = todo.pop()
        for s in n.inputs:
            for link in s.links:
                m = link.from_node
                if m not in seen:
                    seen.append(m)
                    if m.type == "GROUP":
                        gout = next(x for x in m.node_tree.nodes if x.type == "GROUP_OUTPUT")
                        sock = gout.inputs[link.from_socket.name]
                        todo.extend(l.from_node for l in sock.links)
                    else:
                        todo.append(m)
    return seen


class TestNormalInput:
    def test_bump_map_changes_the_render_and_unlinked_is_the_surface_normal(self, blender, tmp_path) -> None:
        scene = ss.new_scene()
        ss.configure_render(scene, 1, (16, 16))
        ob = ss.add_mesh(scene, "plane")
        ss.add_camera(scene, 60, 0)
        ss.add_sun(scene, 60, 0, 3.0)
        mat = scm.apply_material(ob, render_cli.prepare_tables(None, "water", str(tmp_path / "cache")).as_posix(),
                                 mode="direct", base_alpha=0.0)
        flat = render_cli._read_exr_rgb(render_cli.render_scene(scene, str(tmp_path / "a.exr"))["output"])
        nt = mat.node_tree
        geo = nt.nodes.new("ShaderNodeNewGeometry")
        nt.links.new(geo.outputs["Normal"], scm.group_node(mat).inputs["Normal"])
        same = render_cli._read_exr_rgb(render_cli.render_scene(scene, str(tmp_path / "b.exr"))["output"])
        np.testing.assert_allclose(same, flat, rtol=1e-4, atol=1e-6)
        # A normal map that tilts the normal with x, n = normalize((sin 10x, 0, 1)) (up to 45°), as a
        # bump map does, changes the colour pixel by pixel.  (A *constant* vector is folded away by
        # Cycles for a normal input and reads as the surface normal.)
        sep = nt.nodes.new("ShaderNodeSeparateXYZ")
        nt.links.new(geo.outputs["Position"], sep.inputs[0])
        mul = nt.nodes.new("ShaderNodeMath")
        mul.operation, mul.inputs[1].default_value = "MULTIPLY", 10.0
        sine = nt.nodes.new("ShaderNodeMath")
        sine.operation = "SINE"
        nt.links.new(sep.outputs["X"], mul.inputs[0])
        nt.links.new(mul.outputs[0], sine.inputs[0])
        comb = nt.nodes.new("ShaderNodeCombineXYZ")
        comb.inputs["Z"].default_value = 1.0
        nt.links.new(sine.outputs[0], comb.inputs["X"])
        norm = nt.nodes.new("ShaderNodeVectorMath")
        norm.operation = "NORMALIZE"
        nt.links.new(comb.outputs[0], norm.inputs[0])
        nt.links.new(norm.outputs["Vector"], scm.group_node(mat).inputs["Normal"])
        bumpy = render_cli._read_exr_rgb(render_cli.render_scene(scene, str(tmp_path / "c.exr"))["output"])
        assert flat.std(axis=(0, 1)).max() < 1e-6  # a flat patch: every pixel alike
        # Relative to the colour's level (the Rayleigh–Rice default is 1.5× dimmer here than the
        # Kirchhoff factor this threshold was first set against, issue 12).
        assert (bumpy.std(axis=(0, 1)) / bumpy.mean(axis=(0, 1))).max() > 0.25, (bumpy.std(axis=(0, 1)), bumpy.mean(axis=(0, 1)))
        assert np.isfinite(bumpy).all()


class TestWording:
    def test_no_jargon_and_units_on_labels(self, blender) -> None:
        from structcolor.addon.properties import StructcolorSettings

        props = StructcolorSettings.bl_rna.properties
        names = {p.identifier: p.name for p in props}
        for jargon in ("Lobes K", "Glossy Exponent", "Layer Blur", "Spectral Mode"):
            assert jargon not in names.values()
        assert "(nm)" in names["pixel_size_nm"] and "(µm)" in names["coherence_um"]
        assert "per µm" in names["layers_sigma_per_um"]
        tip = props["spectral_mode"].description.lower()
        assert "wavelength" not in tip and "light" in tip
        for key, p in ((k, props[k]) for k in names if not props[k].is_hidden):
            assert p.description, key
        # Group sockets carry tooltips too.
        for _name, _t, _d, _target, _lo, _hi, desc in scm._GROUP_INPUTS:
            assert desc and "lobes k" not in desc.lower() and "exponent" not in desc.lower()

    def test_panel_labels_hold_no_raw_numbers(self, blender) -> None:
        from test_addon import _FakeLayout

        _grating()
        s = settings_for(bpy.context)
        assert bpy.ops.structcolor.precompute() == {"FINISHED"}
        layout = _FakeLayout([])
        for draw in (panels.draw_main, panels.draw_scan, panels.draw_band, panels.draw_optics, panels.draw_quality):
            draw(layout, bpy.context)
        labels = " ".join(e[1] for e in layout.log if e[0] == "label")
        assert "prominence" not in labels.lower() and s.scan_loaded


class TestClearCache:
    def test_clear_cache_shows_size_and_keeps_tables_in_use(self, blender, tmp_path, monkeypatch) -> None:
        monkeypatch.setenv(jobs.ENV_USER_DIR, str(tmp_path / "u"))
        ob = _plane("Keep")
        _select_only(ob)
        _grating(1000.0)
        assert bpy.ops.structcolor.apply() == {"FINISHED"}
        kept = Path(ob.active_material[operators.MATERIAL_MARKER])
        _grating(1500.0)
        assert bpy.ops.structcolor.precompute() == {"FINISHED"}
        size, count = jobs.cache_size()
        assert count == 2 and size > 100_000
        panels._cache_size[0] = -1e9
        label = panels._cache_label()
        assert "MB" in label and "2 sets" in label
        assert bpy.ops.structcolor.clear_cache() == {"FINISHED"}
        assert kept.is_dir() and jobs.cache_size()[1] == 1


class TestPresets:
    @pytest.mark.parametrize("preset, coloured", [("Egg Sac in Water", True), ("Egg Sac in Air", False),
                                                  ("Plain Grating", True)])
    def test_presets_show_colour_without_a_blown_highlight(self, blender, tmp_path, preset, coloured) -> None:
        """Each built-in preset on the demo's tube, lamp at the camera exposed for the colour's peak (0.3).

        Relative units are capped by energy (issue 12): the colour's peak is peak_over_planar (0.05–0.35)
        of the flat surface's highlight, so exposing for the colour lets the thin highlight clip; the
        test holds that to < 10 % of the object's pixels (measured ≤ 6.8 %).
        """
        scene = bpy.context.scene
        for ob in list(bpy.data.objects):
            bpy.data.objects.remove(ob)
        assert bpy.ops.structcolor.preset_load(name=preset) == {"FINISHED"}
        settings_for(bpy.context).resolution = "256"
        ss.configure_render(scene, 4, (64, 48))
        scene.world = None
        tube = ss.add_mesh(scene, "tube")
        cam = ss.add_camera(scene, 30.0, 180.0, "tube")
        lamp = ss.add_point(scene, cam.location.copy(), 3000.0)
        _select_only(tube)
        assert bpy.ops.structcolor.apply() == {"FINISHED"}
        # The structure alone: exposed for the colour's peak (up to 100x an ordinary light in water),
        # any diffuse base layer would outshine it.
        scm.group_node(tube.active_material).inputs["Base Alpha"].default_value = 0.0
        manifest = json.loads(Path(tube.active_material[operators.MATERIAL_MARKER], "manifest.json").read_text())
        rel = manifest["normalisation"]["relative_peak"]
        # Exposed for the colour: its peak (peak_over_planar × the flat surface's specular peak, issue 12's
        # energy cap) at 0.3; before the cap the colour's peak was the highlight's.
        lamp.data.energy = 0.3 / (rel["planar_peak_per_sr"] * rel.get("peak_over_planar", 1.0)) * 4.0 * math.pi * cam.location.length_squared
        img = render_cli._read_exr_rgb(render_cli.render_scene(scene, str(tmp_path / "p.exr"))["output"])
        peak = img.max(axis=-1)
        obj = peak > 1e-3
        assert obj.sum() > 50
        # the highlight clips where the colour is exposed at 0.3 (it is 3-20x the colour's peak): < 10 %
        assert np.mean(peak[obj] > 1.0) < 0.10, "blown"
        rgb = img[obj]
        chroma = (rgb.max(axis=-1) - rgb.min(axis=-1)) / rgb.max(axis=-1)
        vivid = np.sum((chroma > 0.5) & (rgb.max(axis=-1) > 0.05))
        if coloured:
            assert vivid > 0.1 * obj.sum(), (preset, vivid, obj.sum())


def test_fallback_image_follows_moved_tables(blender, tmp_path) -> None:
    import shutil

    scene = ss.new_scene()
    ob = ss.add_mesh(scene, "plane")
    src = render_cli.prepare_tables(None, "water", str(tmp_path / "cache"))
    mat = scm.apply_material(ob, str(src), base_alpha=0.0)
    moved = tmp_path / "moved"
    shutil.copytree(src, moved)
    sn = scm.script_node(mat)
    sn.inputs["DirectTable"].default_value = str(moved / "direct.exr")  # as portable.py re-points tables
    scm.sync_lights(scene)
    img = scm.group_node(mat).node_tree.nodes[scm.DIRECT_IMAGE_NODE].image
    assert Path(img.filepath) == moved / "direct.exr"


def test_physical_units_one_switch_away_in_the_panel(blender) -> None:
    _grating()
    s = settings_for(bpy.context)
    assert s.units == "relative"
    assert bpy.ops.structcolor.precompute() == {"FINISHED"}
    rel = json.loads(Path(s.table_dir, "manifest.json").read_text())
    s.units = "physical"
    assert bpy.ops.structcolor.precompute() == {"FINISHED"}
    phys = json.loads(Path(s.table_dir, "manifest.json").read_text())
    assert rel["normalisation"]["units_used"] == "relative" and phys["normalisation"]["units_used"] == "physical"
    assert rel["cache_key"] != phys["cache_key"]
    assert phys["normalisation"]["psd_scale_m4"] == pytest.approx(rel["normalisation"]["psd_scale_m4"])


def test_two_structural_colours_render_in_one_scene(blender, tmp_path) -> None:
    """Two gratings (700 nm, 1000 nm in air) on two patches under one sun: green and red, side by side."""
    from mathutils import Vector

    from structcolor.precompute.params import BuildParams
    from structcolor.precompute.synthetic import sinusoidal_grating
    from structcolor.precompute.tables import build_tables, write_tables

    scene = ss.new_scene()
    ss.configure_render(scene, 1, (32, 16))
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    cam.data.type, cam.data.ortho_scale = "ORTHO", 2.4
    cam.location = Vector((0.0, 0.0, 10.0))
    scene.collection.objects.link(cam)
    scene.camera = cam
    ss.add_sun(scene, 50.0, 180.0, 3.0)
    mats = []
    for x, period in ((-0.6, 700e-9), (0.6, 1000e-9)):
        bpy.ops.mesh.primitive_plane_add(size=1.2, location=(x, 0.0, 0.0))
        ob = bpy.context.active_object
        d = tmp_path / f"t{period * 1e9:.0f}"
        params = BuildParams(medium_ior=1.0, period_mean_m=period, period_std_m=0.2 * period, resolution=256,
                             filter="gaussian", layers_sigma_per_um=0.0)
        write_tables(build_tables(sinusoidal_grating(period, 50e-9, size_px=512), params), d)
        mats.append(scm.apply_material(ob, str(d), name=f"grating {period * 1e9:.0f}", mode="direct", base_alpha=0.0))
        scm.group_node(mats[-1]).inputs["Glossy"].default_value = 0.0
    assert mats[0] != mats[1]
    img = render_cli._read_exr_rgb(render_cli.render_scene(scene, str(tmp_path / "two.exr"))["output"])
    left, right = img[4:12, 2:14].reshape(-1, 3).mean(0), img[4:12, 18:30].reshape(-1, 3).mean(0)
    assert left.max() > 0.02 and right.max() > 0.02, (left, right)
    # 700 nm: λ = T sin 50° = 536 nm (green); 1000 nm: 766 nm (deep red).
    assert np.argmax(left) == 1 and np.argmax(right) == 0, (left, right)
