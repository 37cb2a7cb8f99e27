"""Area lights on the direct path against Cycles' own area light.

The direct path integrates a square, rectangle, disk or ellipse light inside the
shader (addon/lights.py passes its radiance, shape and spread).  Every check here
renders the same scene twice: once on the direct path (the light as parameters,
``mode="direct"`` or ``"hybrid"``), once with the light seen by the material's
closures (``mode="lobes"``: Cycles samples the lamp, its radiance, spread and
one-sidedness by its own code).  The closures are independent of the direct
path's formulas: the diffuse base layer (``diffuse()``), the glossy highlight
(``dielectric_bsdf``) and the diffraction lobes.  Tolerances come from the sample
count: the standard error of the pixel mean of the difference of the two images
(paired: the patch's slow variation across the view cancels) or, on the sphere,
of two lobe renders with different seeds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import shader_helpers  # noqa: E402
from structcolor.addon import material as scm  # noqa: E402
from structcolor.addon import scene_setup as ss  # noqa: E402

#: Relative allowance of the direct path against the lobes' converged render (issue criterion).
MEAN_TOL = 0.03
#: Relative allowance against Cycles' diffuse and glossy closures (they converge fast).
CLOSURE_TOL = 0.01


@pytest.fixture(scope="module")
def egg_tables(egg_1536_tables):
    return egg_1536_tables


def _render(tmp_path, tables, *, mesh="plane", mode, camera=(50, 0), light=None, samples=64, res=24, seed=0,
            strength=None, base=None, glossy=None, world=None, setup=None, name="r.exr"):
    scene = ss.new_scene()
    ss.configure_render(scene, samples, (res, res), seed=seed)
    ob = ss.add_mesh(scene, mesh)
    ss.add_camera(scene, *camera, mesh)
    lamp = ss.add_area(scene, **(light or {}))
    if world is not None:
        w = bpy.data.worlds.new("world")
        next(n for n in w.node_tree.nodes if n.type == "BACKGROUND").inputs["Color"].default_value = (*world, 1.0)
        scene.world = w
    if setup is not None:
        setup(scene, lamp)
    mat = scm.apply_material(ob, str(tables), mode=mode)
    g = shader_helpers.group(mat)
    if strength is not None:
        g.inputs["Strength"].default_value = strength
    if glossy is not None:
        g.inputs["Glossy"].default_value = glossy
    if base is not None:
        g.inputs["Base Color"].default_value = (1.0, 1.0, 1.0, 1.0)
        g.inputs["Base Alpha"].default_value = base
    stats, img = shader_helpers.render(scene, tmp_path, name)
    shader_helpers.finite(stats, img)
    return img.reshape(-1, 3), stats


def _paired(direct, lobes, rel_tol):
    """Means equal within 5 standard errors of the paired difference + ``rel_tol``; returns the ratio."""
    diff = direct - lobes
    se = diff.std(axis=0, ddof=1) / math.sqrt(len(diff))
    ref = lobes.mean(axis=0)
    tol = 5.0 * se + rel_tol * np.abs(ref) + 1e-9
    assert np.all(np.abs(diff.mean(axis=0)) <= tol), f"direct {direct.mean(axis=0)} lobes {ref} tol {tol}"
    return direct.mean(axis=0) / ref


_SHAPES = [
    # (shape, size, size_y, spread°): square, rectangle, disk, ellipse; Blender's spread on two of them
    ("SQUARE", 1.0, None, 180.0),
    ("RECTANGLE", 1.6, 0.5, 180.0),
    ("DISK", 1.2, None, 180.0),
    ("ELLIPSE", 1.5, 0.6, 60.0),
    ("RECTANGLE", 1.0, 0.7, 25.0),
]


@pytest.mark.parametrize("shape,size,size_y,spread", _SHAPES)
def test_radiance_matches_cycles_diffuse(egg_tables, tmp_path, shape, size, size_y, spread):
    """Power → radiance (P/(πA)), the shape's area, its spread: the base layer as Cycles' diffuse closure sees the lamp."""
    light = dict(theta_deg=35.0, phi_deg=160.0, distance=2.5, power_w=150.0, shape=shape, size=size, size_y=size_y,
                 spread_deg=spread)
    d, st = _render(tmp_path, egg_tables, mode="direct", light=light, base=1.0, samples=16)
    assert st["mode"] == "direct"
    lo, _ = _render(tmp_path, egg_tables, mode="lobes", light=light, base=1.0, samples=128)
    assert lo.mean() > 1e-3
    _paired(d, lo, CLOSURE_TOL)


@pytest.mark.parametrize("shape,size,size_y,spread", _SHAPES[:4])
def test_glossy_matches_cycles_dielectric(egg_tables, tmp_path, shape, size, size_y, spread):
    """The highlight of the light (Strength 0): the direct path's glossy = Cycles' dielectric_bsdf under the lamp."""
    light = dict(theta_deg=50.0, phi_deg=180.0, distance=3.0, power_w=200.0, shape=shape, size=size, size_y=size_y,
                 spread_deg=spread)
    d, _ = _render(tmp_path, egg_tables, mode="direct", light=light, strength=0.0, samples=16)
    lo, _ = _render(tmp_path, egg_tables, mode="lobes", light=light, strength=0.0, samples=256)
    assert lo.mean() > 1e-3
    _paired(d, lo, CLOSURE_TOL)


def test_points_behind_the_light_plane_get_nothing(egg_tables, tmp_path):
    """A light whose plane cuts the patch: the part behind it is dark, the rest lit as Cycles lights it."""
    def tilt(scene, lamp):
        # Straight above the patch's centre but tilted 80°: its plane passes through the seen part.
        lamp.location = (0.0, 0.0, 0.12)
        lamp.rotation_euler = (0.0, math.radians(80.0), 0.0)

    light = dict(theta_deg=0.0, phi_deg=0.0, distance=1.0, power_w=20.0, size=0.2)
    d, _ = _render(tmp_path, egg_tables, mode="direct", camera=(0, 0), light=light, base=1.0, samples=16,
                   setup=tilt)
    lo, _ = _render(tmp_path, egg_tables, mode="lobes", camera=(0, 0), light=light, base=1.0, samples=256,
                    setup=tilt)
    dark = d.max(axis=1) == 0.0
    assert 0.2 < dark.mean() < 0.8  # the plane cuts the view
    assert lo[dark].mean() < 1e-3 * lo.mean()  # Cycles' lamp is one-sided too
    _paired(d, lo, CLOSURE_TOL)


def test_patch_diffraction_matches_converged_lobes(egg_tables, tmp_path):
    """Back-scatter from a flat patch under a disk light: the direct path's mean = the lobes' within 3 % + 3 SE."""
    light = dict(theta_deg=60.0, phi_deg=0.0, distance=3.0, power_w=400.0, shape="DISK", size=1.0)
    # No base layer: the diffraction alone is compared.
    d, _ = _render(tmp_path, egg_tables, mode="direct", camera=(60, 0), light=light, samples=16, res=48, base=0.0)
    lo, _ = _render(tmp_path, egg_tables, mode="lobes", camera=(60, 0), light=light, samples=2048, res=48,
                    base=0.0)
    ref = lo.mean(axis=0)
    se = (d - lo).std(axis=0, ddof=1) / math.sqrt(len(d))  # paired: the lobes' noise, the view's variation cancels
    assert np.all(se < 0.015 * ref), se / ref  # the comparison is meaningful at 3 %
    assert np.all(np.abs(d.mean(axis=0) - ref) <= MEAN_TOL * ref + 3.0 * se), (d.mean(axis=0), ref, se)
    assert d.mean(axis=0)[2] > 1.5 * d.mean(axis=0)[0]  # the blue back-scatter


def test_sphere_matches_converged_lobes(egg_tables, tmp_path):
    """A sphere under a disk light (glossy + diffraction): the direct path's mean = the lobes' within 3 % + 3 SE."""
    light = dict(theta_deg=50.0, phi_deg=20.0, distance=4.0, power_w=300.0, shape="DISK", size=1.5)
    kw = dict(mesh="sphere", camera=(60, 0), light=light, res=64, base=0.0)  # glossy + diffraction, no base layer
    d, _ = _render(tmp_path, egg_tables, mode="direct", samples=16, **kw)
    a, _ = _render(tmp_path, egg_tables, mode="lobes", samples=1024, seed=1, **kw)
    b, _ = _render(tmp_path, egg_tables, mode="lobes", samples=1024, seed=2, **kw)
    lobes = 0.5 * (a.mean(axis=0) + b.mean(axis=0))
    se = np.sqrt(((a - b) ** 2 / 2.0).sum(axis=0)) / len(a) / math.sqrt(2.0)  # of the two renders' mean
    assert np.all(se < 0.02 * lobes), se / lobes  # the comparison is meaningful at 3 %
    assert np.all(np.abs(d.mean(axis=0) - lobes) <= MEAN_TOL * lobes + 3.0 * se), (d.mean(axis=0), lobes, se)
    # The diffraction alone (the glossy off): the colour, not the highlight, is held.  The lobes'
    # sparkle is heavy-tailed here: 4096 spp for a standard error of 1-2 %.
    d, _ = _render(tmp_path, egg_tables, mode="direct", samples=16, glossy=0.0, **kw)
    a, _ = _render(tmp_path, egg_tables, mode="lobes", samples=4096, seed=1, glossy=0.0, **kw)
    b, _ = _render(tmp_path, egg_tables, mode="lobes", samples=4096, seed=2, glossy=0.0, **kw)
    lobes = 0.5 * (a.mean(axis=0) + b.mean(axis=0))
    se = np.sqrt(((a - b) ** 2 / 2.0).sum(axis=0)) / len(a) / math.sqrt(2.0)
    assert np.all(se < 0.03 * lobes), se / lobes
    assert np.all(np.abs(d.mean(axis=0) - lobes) <= MEAN_TOL * lobes + 3.0 * se), (d.mean(axis=0), lobes, se)


def test_hybrid_counts_the_area_light_once(egg_tables, tmp_path):
    """World + area light: the light on the direct path, excluded from the closures by light linking."""
    light = dict(theta_deg=30.0, phi_deg=180.0, distance=2.5, power_w=100.0, size=1.0)
    h, st = _render(tmp_path, egg_tables, mode="auto", light=light, base=1.0, world=(0.05, 0.05, 0.05), samples=64)
    assert st["mode"] == "hybrid"
    lamp = bpy.data.objects["area"]
    assert lamp.light_linking.receiver_collection is not None
    lo, _ = _render(tmp_path, egg_tables, mode="lobes", light=light, base=1.0, world=(0.05, 0.05, 0.05), samples=256)
    _paired(h, lo, CLOSURE_TOL)


def test_occluder_half_over_the_light(egg_tables, tmp_path):
    """A blocker hiding part of the light from part of the patch: shadowed mean = Cycles' (the penumbra's ratio)."""
    def blocker(scene, lamp):
        me = bpy.data.meshes.new("blocker")
        me.from_pydata([(-2, -2, 0), (0.05, -2, 0), (0.05, 2, 0), (-2, 2, 0)], [], [(0, 1, 2, 3)])
        ob = bpy.data.objects.new("blocker", me)
        ob.location.z = 0.6
        ob.visible_camera = False  # the camera looks through it at the shadow
        scene.collection.objects.link(ob)

    light = dict(theta_deg=0.0, phi_deg=0.0, distance=1.5, power_w=60.0, size=0.8)
    d, _ = _render(tmp_path, egg_tables, mode="direct", camera=(0, 0), light=light, base=1.0, samples=32,
                   setup=blocker)
    lo, _ = _render(tmp_path, egg_tables, mode="lobes", camera=(0, 0), light=light, base=1.0, samples=256,
                    setup=blocker)
    lit = d.max(axis=1)
    assert (lit < 0.5 * lit.max()).mean() > 0.2  # part of the patch is in shadow
    _paired(d, lo, MEAN_TOL)


@pytest.mark.parametrize("case", ["zero size", "zero power", "zero spread", "in the surface plane", "tiny"])
def test_degenerate_area_lights_are_finite(egg_tables, tmp_path, case):
    def setup(scene, lamp):
        if case == "zero size":
            lamp.data.size = 0.0
        elif case == "zero power":
            lamp.data.energy = 0.0
        elif case == "zero spread":
            lamp.data.spread = 0.0
        elif case == "in the surface plane":
            lamp.location = (0.3, 0.0, 0.0)
            lamp.rotation_euler = (0.0, math.radians(90.0), 0.0)
        else:
            lamp.data.size = 1e-7

    light = dict(theta_deg=40.0, phi_deg=180.0, distance=2.0, power_w=100.0, size=1.0)
    img, _ = _render(tmp_path, egg_tables, mode="direct", light=light, samples=4, res=8, setup=setup)
    assert np.all(np.isfinite(img)) and img.min() >= 0.0
