"""Direct-light slots driven by the lights (issue 15): the drivers give what lights.light_params computes.

``light_params`` reads the light's world matrix with mathutils; the drivers
rebuild the same values from world-space transform channels with simple
expressions.  The check compares the *evaluated* node tree (what Cycles
renders) with ``light_params`` after frame changes, for a spot with a
quaternion rotation under a rotated, animated parent, and a point light.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from structcolor.addon import lights  # noqa: E402
from structcolor.addon import material as scm  # noqa: E402
from structcolor.addon import scene_setup as ss  # noqa: E402


@pytest.fixture()
def tables(small_egg_tables):
    return small_egg_tables


def _evaluated(sn):
    return sn.id_data.evaluated_get(bpy.context.evaluated_depsgraph_get()).nodes[sn.name]


def test_drivers_follow_a_parented_quaternion_spot_and_a_point(tables):
    scene = ss.new_scene()
    ob = ss.add_mesh(scene, "plane")
    rig = bpy.data.objects.new("rig", None)
    scene.collection.objects.link(rig)
    rig.rotation_euler = (0.3, -0.2, 0.7)
    for f, z in ((1, 0.0), (5, 2.0)):
        rig.location.z = z
        rig.keyframe_insert("location", index=2, frame=f)
    spot = bpy.data.objects.new("spot", bpy.data.lights.new("spot", "SPOT"))
    scene.collection.objects.link(spot)
    spot.parent = rig
    spot.location = (1.0, 2.0, 3.0)
    spot.rotation_mode = "QUATERNION"
    spot.rotation_quaternion = (0.8, 0.3, -0.2, 0.1)
    spot.data.spot_blend = 0.3
    spot.data.color = (1.0, 0.5, 0.25)
    for f, size, energy in ((1, 0.9, 50.0), (5, 1.4, 80.0)):
        spot.data.spot_size = size
        spot.data.energy = energy
        spot.data.keyframe_insert("spot_size", frame=f)
        spot.data.keyframe_insert("energy", frame=f)
    point = ss.add_point(scene, ss.direction(30, 10) * 3.0, 100.0)
    mat = scm.apply_material(ob, str(tables), mode="direct", base_alpha=0.0)
    sn = scm.script_node(mat)
    assert lights.all_simple(sn.id_data)
    slots = {lights.slot_driver_light(sn, i): i for i in range(2)}
    assert set(slots) == {spot, point}
    for f in (5, 3, 1):
        scene.frame_set(f)
        ev = _evaluated(sn)
        for light, i in slots.items():
            t, pos, axis, col, cone = lights.light_params(light)
            assert ev.inputs[f"Light{i}Type"].default_value == t
            for name, want in (("Position", pos), ("Direction", axis), ("Color", col), ("Spot", cone)):
                got = tuple(ev.inputs[f"Light{i}{name}"].default_value)[:3]
                assert np.allclose(got, want, atol=1e-5), (f, light.name, name, got, want)
    assert math.isclose(_evaluated(sn).inputs[f"Light{slots[spot]}Spot"].default_value[0], math.cos(0.45),
                        rel_tol=1e-6)
    # Idempotent: syncing again rebuilds nothing; removing a light clears its slot's drivers.
    assert not lights.drive_slot(sn, slots[spot], spot)
    n = len(sn.id_data.animation_data.drivers)
    bpy.data.objects.remove(point)
    scm.sync_lights(scene)
    assert lights.slot_driver_light(sn, 1) is None and lights.slot_driver_light(sn, 0) == spot
    assert len(sn.id_data.animation_data.drivers) == n - 9
    assert sn.inputs["Light1Type"].default_value == 0
    # Re-applying rebuilds the script node: the drivers (by socket name) still drive it.
    scm.apply_material(ob, str(tables), mode="direct", base_alpha=0.0)
    sn = scm.script_node(mat)
    drivers = sn.id_data.animation_data.drivers
    assert len(drivers) == n - 9 and all(fc.driver.is_valid for fc in drivers)
    scene.frame_set(2)
    want = lights.light_params(spot)[1]
    assert np.allclose(tuple(_evaluated(sn).inputs["Light0Position"].default_value), want, atol=1e-5)


def test_drivers_follow_an_animated_area_light(tables):
    """An area light under a rotated, moving parent, with animated size, power, exposure, spread and scale:
    the driven slot equals light_params/light_edge on every frame, for each shape and with normalize off."""
    scene = ss.new_scene()
    ob = ss.add_mesh(scene, "plane")
    rig = bpy.data.objects.new("rig", None)
    scene.collection.objects.link(rig)
    rig.rotation_euler = (0.2, 0.4, -0.3)
    rig.scale = (1.5, 1.5, 1.5)  # uniform: a sheared world matrix has no rotation the drivers could read
    for f, z in ((1, 0.0), (5, 1.5)):
        rig.location.z = z
        rig.keyframe_insert("location", index=2, frame=f)
    area = ss.add_area(scene, 30, 40, 3.0, 100.0, shape="RECTANGLE", size=1.0, size_y=0.5, spread_deg=90.0)
    area.parent = rig
    area.scale = (1.0, 2.0, 1.0)
    area.rotation_mode = "QUATERNION"
    area.rotation_quaternion = (0.9, 0.1, -0.3, 0.2)
    light = area.data
    light.color = (1.0, 0.6, 0.3)
    for f, size, sy, energy, expo, spread, sx in ((1, 1.0, 0.5, 100.0, 0.0, 1.5, 1.0), (5, 2.0, 0.8, 300.0, 1.0, 0.6, 1.5)):
        light.size, light.size_y, light.energy, light.exposure, light.spread = size, sy, energy, expo, spread
        area.scale.x = sx
        for prop in ("size", "size_y", "energy", "exposure", "spread"):
            light.keyframe_insert(prop, frame=f)
        area.keyframe_insert("scale", index=0, frame=f)
    mat = scm.apply_material(ob, str(tables), mode="direct")
    sn = scm.script_node(mat)
    assert lights.slot_driver_light(sn, 0) == area
    for shape, normalize in (("RECTANGLE", True), ("ELLIPSE", True), ("SQUARE", False), ("DISK", True)):
        light.shape, light.normalize = shape, normalize
        scm.sync_lights(scene)
        assert lights.all_simple(sn.id_data)
        for f in (5, 3, 1):
            scene.frame_set(f)
            ev = _evaluated(sn)
            t, pos, axis, col, spot = lights.light_params(area)
            assert t == (5 if shape in ("DISK", "ELLIPSE") else 4)
            assert ev.inputs["Light0Type"].default_value == t
            for name, want in (("Position", pos), ("Direction", axis), ("Color", col), ("Spot", spot),
                               ("Axis", lights.light_edge(area))):
                got = tuple(ev.inputs[f"Light0{name}"].default_value)[:3]
                assert np.allclose(got, want, rtol=1e-5, atol=1e-6), (shape, f, name, got, want)
    # Cycles' radiance convention, by hand for the last case (disk, frame 1: 1 across, scale 1.5 x (1, 2)).
    scene.frame_set(1)
    len_u, len_v = 1.0 * 1.5, 1.0 * 3.0
    want = 100.0 / (math.pi * math.pi / 4.0 * len_u * len_v)
    assert lights.light_params(area)[3][0] == pytest.approx(want, rel=1e-5)
    assert np.linalg.norm(lights.light_edge(area)) == pytest.approx(len_u, rel=1e-5)
    assert lights.light_params(area)[4][0] == pytest.approx(len_v, rel=1e-5)


def test_portal_is_not_a_direct_light(tables):
    scene = ss.new_scene()
    ob = ss.add_mesh(scene, "plane")
    portal = ss.add_area(scene, 30, 0, 3.0, 100.0)
    portal.data.cycles.is_portal = True
    mat = scm.apply_material(ob, str(tables), mode="direct")
    assert lights.scene_lights(scene)[0] == []
    assert scm.script_node(mat).inputs["Light0Type"].default_value == 0
    scene.frame_set(1)  # flush the pending updates here, not in the next test's first depsgraph evaluation


def test_sync_lights_runs_once_per_render(tables, tmp_path, monkeypatch):
    """A scripted render syncs the lights once: not in apply_material, the script and render_pre again."""
    from structcolor.addon import render_cli

    calls = []
    real = lights.sync_lights
    monkeypatch.setattr(lights, "sync_lights", lambda *a, **k: calls.append(1) or real(*a, **k))
    scm.register_handlers()  # the UI's handlers too: render_pre must not sync a second time
    try:
        rc = render_cli.main([str(tables), "-o", str(tmp_path / "r.exr"), "--base-alpha", "0", "--sun", "45,0,3", "--mode", "direct",
                              "--samples", "1", "--resolution", "4x4"])
    finally:
        scm.unregister_handlers()
    assert rc == 0
    assert len(calls) == 1


def test_point_intensity_expression_is_the_constant():
    """The drivers' text and the Python factor are one number: 1/(4π) W/sr per W."""
    assert float(lights.POINT_INTENSITY_PER_WATT_EXPR) == pytest.approx(1.0 / (4.0 * math.pi), rel=1e-15)
    assert lights.POINT_INTENSITY_PER_WATT == pytest.approx(1.0 / (4.0 * math.pi), rel=1e-15)


def _spot(scene, location, power_w, size_deg, blend, off_axis_deg):
    """A zero-radius spot at ``location`` whose axis is ``off_axis_deg`` away from the world origin."""
    from mathutils import Matrix, Vector

    light = bpy.data.lights.new("spot", "SPOT")
    light.energy = float(power_w)
    light.shadow_soft_size = 0.0
    if hasattr(light, "use_soft_falloff"):
        light.use_soft_falloff = False
    light.spot_size = math.radians(size_deg)
    light.spot_blend = blend
    ob = bpy.data.objects.new("spot", light)
    scene.collection.objects.link(ob)
    ob.location = location
    to_origin = (-Vector(location)).normalized()
    perp = to_origin.cross(Vector((0.0, 1.0, 0.0))).normalized()
    axis = Matrix.Rotation(math.radians(off_axis_deg), 3, perp) @ to_origin
    ob.rotation_euler = axis.to_track_quat("-Z", "Y").to_euler()
    return ob


def _smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def _centre(img):
    return img[3:5, 3:5].reshape(-1, 3).mean(axis=0)


@pytest.mark.parametrize("off_axis_deg", [0.0, 15.0, 40.0])
def test_spot_is_a_point_light_times_blenders_cone(tables, tmp_path, off_axis_deg):
    """Direct path: a spot renders as the point light of its power and place, times the cone of Blender's
    definition (half angle size/2, smoothstep over (1 − cos(size/2))·blend inside the edge), computed here."""
    from structcolor.addon.render_cli import _read_exr_rgb, render_scene

    size_deg, blend = 60.0, 1.0
    out = []
    for kind in ("point", "spot"):
        scene = ss.new_scene()
        ss.configure_render(scene, 4, (8, 8))
        ob = ss.add_mesh(scene, "plane")
        ss.add_camera(scene, 60, 0)
        where = ss.direction(60, 0) * 50.0
        if kind == "point":
            ss.add_point(scene, where, 1000.0)
        else:
            _spot(scene, where, 1000.0, size_deg, blend, off_axis_deg)
        scm.apply_material(ob, str(tables), mode="direct", sync=False, base_alpha=0.0)
        path = str(tmp_path / f"{kind}.exr")
        render_scene(scene, path)
        out.append(_centre(_read_exr_rgb(path)))
    cos_half = math.cos(math.radians(size_deg / 2))
    cone = _smoothstep((math.cos(math.radians(off_axis_deg)) - cos_half) / ((1.0 - cos_half) * blend))
    point, spot = out
    assert point.min() > 0
    # the centre pixels see the light within ±0.2° of the patch centre's direction
    assert np.allclose(spot, cone * point, rtol=0.01, atol=1e-6 * point.max()), (off_axis_deg, cone, spot / point)


def test_spot_cone_matches_cycles_own(tables, tmp_path):
    """The direct path's cone equals Cycles' spot light on the glossy closure, with the cone's edge across the patch."""
    from structcolor.addon.render_cli import _read_exr_rgb, render_scene

    means = []
    for mode in ("lobes", "direct"):
        scene = ss.new_scene()
        ss.configure_render(scene, 16, (16, 16))
        ob = ss.add_mesh(scene, "plane")
        ss.add_camera(scene, 30, 180)
        _spot(scene, ss.direction(32, 0) * 3.0, 100.0, 30.0, 0.6, 12.0)  # half angle 15°: the edge crosses the patch
        mat = scm.apply_material(ob, str(tables), mode=mode, sync=False, base_alpha=0.0)
        next(n for n in mat.node_tree.nodes if n.type == "GROUP").inputs["Strength"].default_value = 0.0
        path = str(tmp_path / f"{mode}.exr")
        render_scene(scene, path)
        img = _read_exr_rgb(path)
        means.append(img.reshape(-1, 3).mean(axis=0))
        if mode == "direct":
            lit = img.reshape(-1, 3).max(axis=1)
            assert (lit > 0).any() and (lit < 0.5 * lit.max()).mean() > 0.1  # part of the patch is out of the cone
    assert np.allclose(means[0], means[1], rtol=5e-3), means
