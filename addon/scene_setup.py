# SPDX-License-Identifier: GPL-3.0-or-later
"""Headless test scenes: a flat patch, a sphere or a tube, a camera, lights, a world.

Angles are in degrees: θ from the surface normal (+Z), φ from the tangent X.
``--mesh plane`` is a UV-mapped patch (tangent +X) much larger than the view
of an orthographic camera, so every pixel sees the same (ωi, ωo) pair.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import bmesh
import bpy
from mathutils import Vector

from ..precompute.errors import UserError
from .material import ensure_cycles_osl

__all__ = [
    "new_scene",
    "direction",
    "add_mesh",
    "add_camera",
    "add_sun",
    "add_point",
    "add_area",
    "set_world",
    "configure_render",
    "principled_glossy",
    "MESHES",
]

MESHES = ("plane", "sphere", "tube")


def direction(theta_deg: float, phi_deg: float) -> Vector:
    t, p = math.radians(theta_deg), math.radians(phi_deg)
    return Vector((math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)))


def new_scene() -> bpy.types.Scene:
    """Factory-empty file, Cycles + OSL on the CPU, no world light."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    ensure_cycles_osl(scene)
    scene.world = None
    return scene


def _link(scene: bpy.types.Scene, ob: bpy.types.Object) -> bpy.types.Object:
    scene.collection.objects.link(ob)
    return ob


def _plane(size: float) -> bpy.types.Mesh:
    me = bpy.data.meshes.new("patch")
    h = size / 2
    me.from_pydata([(-h, -h, 0), (h, -h, 0), (h, h, 0), (-h, h, 0)], [], [(0, 1, 2, 3)])
    uv = me.uv_layers.new(name="UVMap")
    for loop, (u, v) in zip(me.loops, ((0, 0), (1, 0), (1, 1), (0, 1))):
        uv.data[loop.index].uv = (u, v)
    me.update()
    return me


def _bm_mesh(name: str, build) -> bpy.types.Mesh:
    bm = bmesh.new()
    bm.loops.layers.uv.new("UVMap")
    build(bm)
    me = bpy.data.meshes.new(name)
    bm.to_mesh(me)
    bm.free()
    for p in me.polygons:
        p.use_smooth = True
    me.update()
    return me


def add_mesh(scene: bpy.types.Scene, kind: str = "plane", with_uv: bool = True) -> bpy.types.Object:
    """The test object: ``plane`` (200 × 200, tangent +X), ``sphere`` (r 1) or ``tube`` (r 0.5, along Y)."""
    if kind == "plane":
        me = _plane(200.0)
    elif kind == "sphere":
        me = _bm_mesh("sphere", lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=64, v_segments=32, radius=1.0, calc_uvs=True))
    elif kind == "tube":

        def build(bm):
            bmesh.ops.create_cone(
                bm, cap_ends=False, segments=64, radius1=0.5, radius2=0.5, depth=3.0, calc_uvs=True,
                matrix=__import__("mathutils").Matrix.Rotation(math.radians(90), 4, "X"),
            )

        me = _bm_mesh("tube", build)
    else:
        raise UserError(f"mesh: '{kind}' is not one of {', '.join(MESHES)}")
    if not with_uv:
        while me.uv_layers:
            me.uv_layers.remove(me.uv_layers[0])
    return _link(scene, bpy.data.objects.new(kind, me))


def _aim(ob: bpy.types.Object, forward: Vector) -> None:
    up = "Y" if abs(forward.normalized().y) < 0.999 else "X"
    ob.rotation_euler = forward.to_track_quat("-Z", up).to_euler()


def add_camera(scene: bpy.types.Scene, theta_deg: float, phi_deg: float, mesh: str = "plane") -> bpy.types.Object:
    cam = bpy.data.cameras.new("camera")
    d = direction(theta_deg, phi_deg)
    if mesh == "plane":
        cam.type = "ORTHO"
        cam.ortho_scale = 1.0
        # The film is 1 × 1 about the view axis: at grazing θ its lower edge dips below the
        # plane (height dist·cosθ − ½·sinθ) unless the camera is far enough away.
        dist = max(10.0, math.tan(math.radians(min(theta_deg, 89.9))))
    else:
        cam.lens = 50.0
        dist = 6.0 if mesh == "sphere" else 7.0
    cam.clip_start = 0.01
    cam.clip_end = 1000.0
    ob = _link(scene, bpy.data.objects.new("camera", cam))
    ob.location = d * dist
    _aim(ob, -d)
    scene.camera = ob
    return ob


def add_sun(scene: bpy.types.Scene, theta_deg: float, phi_deg: float, strength: float) -> bpy.types.Object:
    """A delta sun (angle 0) shining from direction (θ, φ) with irradiance ``strength``."""
    light = bpy.data.lights.new("sun", "SUN")
    light.energy = float(strength)
    light.angle = 0.0
    ob = _link(scene, bpy.data.objects.new("sun", light))
    d = direction(theta_deg, phi_deg)
    ob.location = d * 20.0
    _aim(ob, -d)
    return ob


def add_point(scene: bpy.types.Scene, location: Vector, power_w: float) -> bpy.types.Object:
    """A point light of zero radius (a true point: the direct path treats it so)."""
    light = bpy.data.lights.new("point", "POINT")
    light.energy = float(power_w)
    light.shadow_soft_size = 0.0
    if hasattr(light, "use_soft_falloff"):
        light.use_soft_falloff = False
    ob = _link(scene, bpy.data.objects.new("point", light))
    ob.location = location
    return ob


def add_area(scene: bpy.types.Scene, theta_deg: float, phi_deg: float, distance: float, power_w: float,
             shape: str = "SQUARE", size: float = 1.0, size_y: float | None = None,
             spread_deg: float = 180.0, target: Vector | None = None) -> bpy.types.Object:
    """An area light at ``distance`` from ``target`` (the origin) in direction (θ, φ), facing it.

    ``shape`` is Blender's (SQUARE, RECTANGLE, DISK, ELLIPSE); ``size`` the width along the light's
    X (a diameter for DISK/ELLIPSE), ``size_y`` along Y (RECTANGLE/ELLIPSE); ``power_w`` Blender's
    power in watts; ``spread_deg`` Blender's spread.
    """
    light = bpy.data.lights.new("area", "AREA")
    light.energy = float(power_w)
    light.shape = shape
    light.size = float(size)
    light.size_y = float(size if size_y is None else size_y)
    light.spread = math.radians(spread_deg)
    ob = _link(scene, bpy.data.objects.new("area", light))
    d = direction(theta_deg, phi_deg)
    centre = Vector((0.0, 0.0, 0.0)) if target is None else Vector(target)
    ob.location = centre + d * distance
    _aim(ob, -d)
    return ob


def load_image(path: str, what: str = "image") -> bpy.types.Image:
    """An image Blender can read, with pixels (else one-line :class:`UserError`); Blender's log is captured."""
    from ..precompute.errors import native_output_captured

    p = Path(path)
    if not p.is_file():
        raise UserError(f"{what}: '{path}': no such file" if not p.exists() else f"{what}: '{path}' is not a file")
    if not os.access(p, os.R_OK):
        raise UserError(f"{what}: '{path}': permission denied")
    try:
        with native_output_captured():
            img = bpy.data.images.load(str(p.resolve()), check_existing=True)
            size = tuple(img.size)
    except RuntimeError as exc:
        raise UserError(f"{what}: '{path}': cannot load ({exc})") from exc
    if size[0] == 0 or size[1] == 0:
        bpy.data.images.remove(img)
        raise UserError(f"{what}: '{path}' is not an image Blender can read")
    return img


def set_world(scene: bpy.types.Scene, hdri: str | None = None, strength: float = 1.0) -> None:
    """No world (black) without ``hdri``; else an equirectangular environment."""
    if hdri is None:
        scene.world = None
        return
    image = load_image(hdri, "hdri")
    world = bpy.data.worlds.new("world")
    nt = world.node_tree
    bg = next(n for n in nt.nodes if n.type == "BACKGROUND")
    env = nt.nodes.new("ShaderNodeTexEnvironment")
    env.image = image
    nt.links.new(env.outputs["Color"], bg.inputs["Color"])
    bg.inputs["Strength"].default_value = strength
    scene.world = world


def configure_render(scene: bpy.types.Scene, samples: int, resolution: tuple[int, int], seed: int = 0) -> None:
    scene.cycles.samples = int(samples)
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = False
    scene.cycles.seed = int(seed)
    scene.cycles.max_bounces = 4
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.view_settings.view_transform = "Standard"


def principled_glossy(obj: bpy.types.Object, glossy_alpha: float, n1: float, n2: float) -> bpy.types.Material:
    """Baseline: a black Principled BSDF with the same roughness (α = r²) and relative IOR, no diffraction."""
    mat = bpy.data.materials.new("principled-glossy")
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    bsdf.inputs["Base Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    bsdf.inputs["Roughness"].default_value = math.sqrt(glossy_alpha)
    bsdf.inputs["IOR"].default_value = n2 / n1
    obj.data.materials.clear()
    obj.data.materials.append(mat)
    return mat
