# SPDX-License-Identifier: GPL-3.0-or-later
"""The scene's sun, point, spot and area lights on the shader's direct-light slots.

:func:`sync_lights` decides which light goes into which slot of every
structcolor material (``Light<i>Type``, ``Position``, ``Direction``, ``Color``,
``Spot``, ``Axis``), resolves the ``auto`` light-path mode, keeps the no-OSL preview's
key light and sets up light linking for the hybrid mode (:mod:`.linking`).
:func:`light_params` is the radiometry: what a Cycles light of each type
gives the direct path.

Lights cannot be read from inside an OSL shader, so each slot also gets a
driver on the light object and its light data (:func:`drive_slot`).  The
drivers are plain transform/property variables with *simple expressions*
(arithmetic and ``sin``/``cos``/``max``), which Blender evaluates without
Python, so:

* every frame of an animation sees that frame's lights: the depsgraph
  evaluates the light's animation before the driver (no frame-change handler,
  no one-frame lag);
* a farm node without the add-on and with Python auto-run off
  (Blender's default) renders animated lights right.

The handlers (:func:`register_handlers`) sync on edits, frame changes and
before a render started from the UI; :func:`rendering` syncs once for a
render started from a script and keeps the render-time handler from doing it
again.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator

import bpy

from . import fallback
from .nodes import MODE_PROP, script_node, set_input

__all__ = [
    "sync_lights",
    "light_params",
    "key_light",
    "resolve_mode",
    "rendering",
    "register_handlers",
    "unregister_handlers",
    "drive_slot",
    "clear_slot",
    "slot_driver_light",
    "all_simple",
    "light_edge",
    "MAX_DIRECT_LIGHTS",
    "MODE_INDEX",
    "POINT_INTENSITY_PER_WATT",
    "POINT_INTENSITY_PER_WATT_EXPR",
]

Report = Callable[[str, str], None]

#: Direct-light slots of the shader (``Light0`` … ``Light7``).
MAX_DIRECT_LIGHTS = 8
#: Shader's Mode input per resolved light-path mode.
MODE_INDEX = {"lobes": 0, "direct": 1, "hybrid": 2}
#: Shader's Light<i>Type per Blender light type (0: the slot is unused); area lights by shape
#: (:data:`AREA_SHAPE_INDEX`).
LIGHT_TYPE_INDEX = {"SUN": 1, "POINT": 2, "SPOT": 3}
#: Shader's Light<i>Type of an area light per shape: 4 a rectangle, 5 an ellipse (their square and
#: disk are the equal-sided cases).
AREA_SHAPE_INDEX = {"SQUARE": 4, "RECTANGLE": 4, "DISK": 5, "ELLIPSE": 5}
#: Radiant intensity (W/sr) of a Cycles point/spot light per watt of power: P / (4 pi) (measured: a
#: glossy patch lit by a point light renders the same through the closure and the direct path).
POINT_INTENSITY_PER_WATT = 1.0 / (4.0 * math.pi)
#: The same factor as driver-expression text (tests/test_lights.py holds the two equal).
POINT_INTENSITY_PER_WATT_EXPR = "0.07957747154594767"
#: An area light's radiance per watt and square metre of its (normalised) area: Cycles' Lambertian
#: emitter, P = pi L A (measured: a diffuse patch under an area light renders the same through the
#: closure and the direct path, tests/test_area_lights.py).
AREA_RADIANCE_PER_WATT = 1.0 / math.pi
#: What an unused slot holds: type 0, no colour, no cone.
_EMPTY_SLOT = (0, (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 0.0, 0.0), (-1.0, 1.0, 0.0))

# -Z axis of the world rotation R = Rz(c) Ry(b) Rx(a) (Euler XYZ of the world matrix, whatever the
# object's own rotation mode or parenting): the direction a sun or spot shines in.
_DIRECTION = (
    "-(cos(c)*sin(b)*cos(a) + sin(c)*sin(a))",
    "cos(c)*sin(a) - sin(c)*sin(b)*cos(a)",
    "-cos(b)*cos(a)",
)
# World X axis of the same rotation (its first column): an area light's X edge.
_X_AXIS = ("cos(c)*cos(b)", "sin(c)*cos(b)", "-sin(b)")
_SLOT_SOCKETS = ("Position", "Direction", "Color", "Spot", "Axis")


def _path(sn, name: str) -> str:
    # By name, not index: re-applying the material rebuilds the node, and a shader with more
    # parameters would shift socket indices under index-based driver paths.
    return f'nodes["{sn.name}"].inputs["{name}"].default_value'


def _fcurve(tree, path: str, index: int):
    ad = tree.animation_data
    if ad is None:
        return None
    return ad.drivers.find(path, index=index)


def _transform_var(drv, name: str, ob, transform_type: str) -> None:
    v = drv.variables.new()
    v.name = name
    v.type = "TRANSFORMS"
    t = v.targets[0]
    t.id = ob
    t.transform_type = transform_type
    t.transform_space = "WORLD_SPACE"
    t.rotation_mode = "XYZ"


def _prop_var(drv, name: str, light, data_path: str) -> None:
    v = drv.variables.new()
    v.name = name
    v.type = "SINGLE_PROP"
    t = v.targets[0]
    t.id_type = "LIGHT"
    t.id = light
    t.data_path = data_path


def _new_driver(tree, path: str, index: int, expression: str):
    tree.driver_remove(path, index)
    fc = tree.driver_add(path, index)
    drv = fc.driver
    drv.type = "SCRIPTED"
    drv.expression = expression
    for m in list(fc.modifiers):  # driver_add adds a Generator modifier on some versions
        fc.modifiers.remove(m)
    return drv


def slot_driver_light(sn, i: int):
    """The light object slot ``i``'s position driver reads (None when the slot is not driven)."""
    fc = _fcurve(sn.id_data, _path(sn, f"Light{i}Position"), 0)
    if fc is None or not fc.driver.variables:
        return None
    return fc.driver.variables[0].targets[0].id


def _signature(ob) -> str:
    light = ob.data
    if light.type == "AREA":  # the shape and normalisation change the drivers' expressions
        return f"{ob.name}|{light.name}|AREA|{light.shape}|{bool(light.normalize)}"
    return f"{ob.name}|{light.name}|{light.type}"


def _area_extent_y(light) -> str:
    """The light property that sizes an area light along its Y axis (a square and a disk: ``size``)."""
    return "size_y" if light.shape in ("RECTANGLE", "ELLIPSE") else "size"


def _area_color_expression(light) -> str:
    """Driver text of an area light's radiance per channel: c e 2^x / (pi A) (``normalize`` off: / pi).

    Variables: c colour, e power (W), x exposure, s and t the sizes along X and Y, u and v the
    object's world scale along X and Y.  :func:`light_params` computes the same in Python.
    """
    k = f"{AREA_RADIANCE_PER_WATT!r}"
    if not light.normalize:
        return f"c*e*pow(2.0, x)*{k}"
    round_ = " * 0.7853981633974483" if light.shape in ("DISK", "ELLIPSE") else ""
    return f"c*e*pow(2.0, x)*{k}/max(abs(s*u*t*v){round_}, 1e-12)"


def drive_slot(sn, i: int, ob) -> bool:
    """Drive slot ``i`` of script node ``sn`` by light object ``ob``; True if the drivers were (re)built."""
    tree = sn.id_data
    tag = f"structcolor_light{i}"
    if tree.get(tag) == _signature(ob) and slot_driver_light(sn, i) == ob:
        return False
    light = ob.data
    p_pos, p_dir = _path(sn, f"Light{i}Position"), _path(sn, f"Light{i}Direction")
    p_col, p_spot = _path(sn, f"Light{i}Color"), _path(sn, f"Light{i}Spot")
    p_axis = _path(sn, f"Light{i}Axis")
    for k, axis in enumerate("XYZ"):
        drv = _new_driver(tree, p_pos, k, "x")
        _transform_var(drv, "x", ob, f"LOC_{axis}")
    for k in range(3):
        drv = _new_driver(tree, p_dir, k, _DIRECTION[k])
        for name, rot in (("a", "ROT_X"), ("b", "ROT_Y"), ("c", "ROT_Z")):
            _transform_var(drv, name, ob, rot)
    if light.type == "AREA":
        for k in range(3):
            drv = _new_driver(tree, p_col, k, _area_color_expression(light))
            _prop_var(drv, "c", light, f"color[{k}]")
            _prop_var(drv, "e", light, "energy")
            _prop_var(drv, "x", light, "exposure")
            _prop_var(drv, "s", light, "size")
            _prop_var(drv, "t", light, _area_extent_y(light))
            _transform_var(drv, "u", ob, "SCALE_X")
            _transform_var(drv, "v", ob, "SCALE_Y")
    else:
        scale = "" if light.type == "SUN" else f"*{POINT_INTENSITY_PER_WATT_EXPR}"
        for k in range(3):
            drv = _new_driver(tree, p_col, k, f"c*e{scale}")
            _prop_var(drv, "c", light, f"color[{k}]")
            _prop_var(drv, "e", light, "energy")
    for k in range(2):
        tree.driver_remove(p_spot, k)
    for k in range(3):
        tree.driver_remove(p_axis, k)
    if light.type == "SPOT":
        drv = _new_driver(tree, p_spot, 0, "cos(0.5*s)")
        _prop_var(drv, "s", light, "spot_size")
        drv = _new_driver(tree, p_spot, 1, "max((1.0 - cos(0.5*s))*b, 0.000001)")
        _prop_var(drv, "s", light, "spot_size")
        _prop_var(drv, "b", light, "spot_blend")
    if light.type == "AREA":
        drv = _new_driver(tree, p_spot, 0, "abs(t*v)")
        _prop_var(drv, "t", light, _area_extent_y(light))
        _transform_var(drv, "v", ob, "SCALE_Y")
        drv = _new_driver(tree, p_spot, 1, "s")
        _prop_var(drv, "s", light, "spread")
        for k in range(3):
            drv = _new_driver(tree, p_axis, k, f"({_X_AXIS[k]})*abs(s*u)")
            for name, rot in (("b", "ROT_Y"), ("c", "ROT_Z")):
                _transform_var(drv, name, ob, rot)
            _prop_var(drv, "s", light, "size")
            _transform_var(drv, "u", ob, "SCALE_X")
    tree[tag] = _signature(ob)
    return True


def clear_slot(sn, i: int) -> None:
    """Remove slot ``i``'s drivers (an unused slot keeps the zeros :func:`sync_lights` writes)."""
    tree = sn.id_data
    tag = f"structcolor_light{i}"
    if tag not in tree.keys() and tree.animation_data is None:
        return
    for name in _SLOT_SOCKETS:
        path = _path(sn, f"Light{i}{name}")
        for k in range(3):
            if _fcurve(tree, path, k) is not None:
                tree.driver_remove(path, k)
    if tag in tree.keys():
        del tree[tag]


def all_simple(tree) -> bool:
    """Every driver of ``tree`` is a simple expression (evaluates with Python auto-run off)."""
    ad = tree.animation_data
    return ad is None or all(fc.driver.is_simple_expression for fc in ad.drivers)


# ----------------------------------------------------------------------------------- radiometry
def light_params(ob: bpy.types.Object) -> tuple[int, tuple, tuple, tuple, tuple]:
    """What light ``ob`` gives a direct-light slot: ``(type, position, axis, colour, spot)``.

    ``type`` is :data:`LIGHT_TYPE_INDEX` (:data:`AREA_SHAPE_INDEX` for an area
    light); ``axis`` the world −Z the light shines along; ``colour`` the sun's
    irradiance (W/m²), the point/spot's radiant intensity (W/sr,
    :data:`POINT_INTENSITY_PER_WATT` per watt) or the area light's radiance
    (W/(m² sr): power × 2^exposure / (π × area), Cycles' convention; without
    ``normalize`` / π only) per channel; ``spot`` ``(cos(size/2), smoothstep
    width, 0)`` of a spot's cone, ``(size along Y, spread, 0)`` of an area light
    (no cone otherwise).  The area light's X edge is :func:`light_edge`.  The
    drivers of :func:`drive_slot` rebuild the same values.
    """
    from mathutils import Vector

    light = ob.data
    mw = ob.matrix_world
    pos = tuple(mw.translation)
    axis = tuple((mw.to_3x3() @ Vector((0.0, 0.0, -1.0))).normalized())
    if light.type == "AREA":
        len_u, len_v = _area_lengths(ob)
        rad = light.energy * 2.0 ** light.exposure * AREA_RADIANCE_PER_WATT
        if light.normalize:
            area = len_u * len_v * (math.pi / 4.0 if light.shape in ("DISK", "ELLIPSE") else 1.0)
            rad /= max(area, 1e-12)
        col = tuple(c * rad for c in light.color)
        return AREA_SHAPE_INDEX[light.shape], pos, axis, col, (len_v, float(light.spread), 0.0)
    scale = light.energy if light.type == "SUN" else light.energy * POINT_INTENSITY_PER_WATT
    col = tuple(c * scale for c in light.color)
    spot = (-1.0, 1.0, 0.0)
    if light.type == "SPOT":
        cos_half = math.cos(0.5 * light.spot_size)
        spot = (cos_half, max((1.0 - cos_half) * light.spot_blend, 1e-6), 0.0)
    return LIGHT_TYPE_INDEX[light.type], pos, axis, col, spot


def _area_lengths(ob: bpy.types.Object) -> tuple[float, float]:
    """An area light's sizes along its X and Y axes in world units (Cycles: the object's scale times size)."""
    light = ob.data
    m = ob.matrix_world.to_3x3()
    sx, sy = m.col[0].length, m.col[1].length
    return abs(light.size * sx), abs(getattr(light, _area_extent_y(light)) * sy)


def light_edge(ob: bpy.types.Object) -> tuple[float, float, float]:
    """An area light's X edge in world space (the shader's ``Light<i>Axis``); zero for the other lights."""
    if ob.data.type != "AREA":
        return (0.0, 0.0, 0.0)
    x = ob.matrix_world.to_3x3().col[0].normalized()
    return tuple(x * _area_lengths(ob)[0])


def _point_equivalent(ob: bpy.types.Object, params: tuple) -> tuple:
    """An area light's parameters as the point light of its on-axis intensity (L·A): the no-OSL preview's one light."""
    t, pos, axis, col, _spot = params
    if t < AREA_SHAPE_INDEX["SQUARE"]:
        return params
    len_u, len_v = _area_lengths(ob)
    area = len_u * len_v * (math.pi / 4.0 if t == AREA_SHAPE_INDEX["DISK"] else 1.0)
    return LIGHT_TYPE_INDEX["POINT"], pos, axis, tuple(c * area for c in col), _EMPTY_SLOT[4]


def key_light(direct: list[bpy.types.Object]) -> bpy.types.Object | None:
    """The brightest direct light at the world origin (an area light as its on-axis intensity): the no-OSL preview's one light."""
    best, best_e = None, 0.0
    for ob in direct:
        light = ob.data
        if light.type == "SUN":
            e = light.energy
        elif light.type == "AREA":
            d2 = max(ob.matrix_world.translation.length_squared, 1e-6)
            e = light.energy * AREA_RADIANCE_PER_WATT / d2  # on-axis irradiance of its intensity P/π
        else:
            d2 = max(ob.matrix_world.translation.length_squared, 1e-6)
            e = light.energy * POINT_INTENSITY_PER_WATT / d2  # irradiance: intensity per d²
        e *= max(light.color)
        if e > best_e:
            best, best_e = ob, e
    return best


# ----------------------------------------------------------------------------------- which lights
def _world_has_light(scene: bpy.types.Scene) -> bool:
    world = scene.world
    if world is None:
        return False
    if world.node_tree is None:
        return any(c > 0 for c in world.color)
    for node in world.node_tree.nodes:
        if node.type == "BACKGROUND":
            strength = node.inputs["Strength"]
            col = node.inputs["Color"]
            if strength.is_linked or col.is_linked:
                return True
            if strength.default_value > 0 and any(c > 0 for c in col.default_value[:3]):
                return True
    return False


def _is_portal(light) -> bool:
    """A Cycles light portal: it guides the world's sampling and emits nothing itself."""
    return light.type == "AREA" and bool(getattr(light.cycles, "is_portal", False))


def scene_lights(scene: bpy.types.Scene) -> tuple[list[bpy.types.Object], list[bpy.types.Object]]:
    """The scene's rendered lights: (those the direct path takes, the others); portals are neither."""
    direct, other = [], []
    for ob in scene.objects:
        if ob.type != "LIGHT" or ob.hide_render or _is_portal(ob.data):
            continue
        is_direct = ob.data.type in LIGHT_TYPE_INDEX or ob.data.shape in AREA_SHAPE_INDEX
        (direct if is_direct else other).append(ob)
    return direct, other


def resolve_mode(scene: bpy.types.Scene, mode: str) -> str:
    """'auto' → 'direct' (only sun/point/spot/area lights), 'lobes' (none of them) or 'hybrid' (also a lit world)."""
    if mode != "auto":
        return mode
    direct, other = scene_lights(scene)
    env = _world_has_light(scene) or bool(other)
    if not direct:
        return "lobes"
    return "hybrid" if env else "direct"


def _report(report: Report | None, level: str, msg: str) -> None:
    if report is not None:
        report(level, msg)


# ----------------------------------------------------------------------------------- the sync
def sync_lights(scene: bpy.types.Scene | None = None, report: Report | None = None) -> dict[str, object]:
    """Pass the scene's direct lights to every structcolor material; set light linking.

    Returns ``{"mode": resolved mode, "direct_lights": [names]}`` (of the last
    material synced).  Only values that changed are written, so calling it
    from a depsgraph handler does not loop.
    """
    global _in_handler
    scene = scene or bpy.context.scene
    if not _in_handler:
        _in_handler = True  # the update fires depsgraph_update_post: its handler must not sync again
        try:
            for vl in scene.view_layers:
                vl.update()  # matrix_world of lights moved since the last depsgraph evaluation
        finally:
            _in_handler = False
    direct, _other = scene_lights(scene)
    info: dict[str, object] = {"mode": None, "direct_lights": []}
    mats = [m for m in bpy.data.materials if MODE_PROP in m.keys()]
    excluded: dict[str, list[bpy.types.Object]] = {}  # light name -> objects it must not light twice
    key = key_light(direct)
    key_params = _point_equivalent(key, light_params(key)) if key is not None else None
    for mat in mats:
        sn = script_node(mat)
        if sn is None:
            continue
        mode = resolve_mode(scene, str(mat[MODE_PROP]))
        # A script node compiled from an older shader text (a file saved before area lights) has no
        # Axis sockets: its area lights stay with the lobes until the material is applied again.
        takes = direct if "Light0Axis" in sn.inputs else [o for o in direct if o.data.type != "AREA"]
        if mode == "direct" and len(takes) < len(direct) and str(mat[MODE_PROP]) == "auto":
            mode = "hybrid" if takes else "lobes"
        set_input(sn, "Mode", MODE_INDEX[mode])
        used = takes[:MAX_DIRECT_LIGHTS] if mode in ("direct", "hybrid") else []
        if mode in ("direct", "hybrid") and len(takes) > MAX_DIRECT_LIGHTS:
            _report(report, "WARNING", f"{len(takes)} lights; the direct path takes {MAX_DIRECT_LIGHTS}, the rest light the lobes")
        for i in range(MAX_DIRECT_LIGHTS):
            if i < len(used):
                t, pos, axis, col, spot = light_params(used[i])
                edge = light_edge(used[i])
                drive_slot(sn, i, used[i])  # drivers: every frame, no Python needed at render
            else:
                t, pos, axis, col, spot = _EMPTY_SLOT
                edge = (0.0, 0.0, 0.0)
                clear_slot(sn, i)
            set_input(sn, f"Light{i}Type", t)
            set_input(sn, f"Light{i}Position", pos)
            set_input(sn, f"Light{i}Direction", axis)
            set_input(sn, f"Light{i}Color", col)
            set_input(sn, f"Light{i}Spot", spot)
            if f"Light{i}Axis" in sn.inputs:
                set_input(sn, f"Light{i}Axis", edge)
        fallback.sync_key(sn.id_data, key_params)
        fallback.sync_image(sn)
        if mode == "hybrid" and used:
            # Only the hybrid path needs it: its closures must not see the lamps the direct
            # path already adds (the direct path has no closures; Eevee keeps the lamps).
            users = [ob for ob in scene.objects
                     if ob.type == "MESH" and any(s.material == mat for s in ob.material_slots)]
            for light in used if users else ():
                excluded.setdefault(light.name, [])
                excluded[light.name] += [o for o in users if o not in excluded[light.name]]
        info = {"mode": mode, "direct_lights": [o.name for o in used]}
    # Light linking: direct-handled lights do not light structcolor objects through closures.
    # Added to the user's own receiver collections and given back exactly (addon/linking.py).
    from . import linking

    for ob in scene.objects:
        if ob.type != "LIGHT":
            continue
        if ob.name in excluded:
            linking.exclude(ob, excluded[ob.name])
        else:
            linking.restore(ob)
    return info


# True while a handler syncs (its own writes fire depsgraph_update_post again) or while
# :func:`rendering` has synced already for the render under way.
_in_handler = False


@bpy.app.handlers.persistent  # keep syncing lights after the user opens another file
def _handler(scene: bpy.types.Scene, *_args: object) -> None:
    global _in_handler
    if _in_handler:
        return
    _in_handler = True
    try:
        sync_lights(scene)
    finally:
        _in_handler = False


@contextlib.contextmanager
def rendering(scene: bpy.types.Scene, report: Report | None = None) -> Iterator[dict[str, object]]:
    """Sync the lights once for a render started inside the block; the render-time handler skips it.

    Yields :func:`sync_lights`' summary.  Without it a scripted render syncs
    twice (the script, then ``render_pre``).
    """
    global _in_handler
    info = sync_lights(scene, report=report)
    outer, _in_handler = _in_handler, True
    try:
        yield info
    finally:
        _in_handler = outer


_SYNC_HANDLERS = ("render_pre", "frame_change_post", "depsgraph_update_post")


def register_handlers() -> None:
    """Keep the shader's light parameters in sync (render, frame change, edits)."""
    for name in _SYNC_HANDLERS:
        lst = getattr(bpy.app.handlers, name)
        if _handler not in lst:
            lst.append(_handler)


def unregister_handlers() -> None:
    """Undo :func:`register_handlers`."""
    for name in _SYNC_HANDLERS:
        lst = getattr(bpy.app.handlers, name)
        while _handler in lst:
            lst.remove(_handler)
