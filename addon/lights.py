# SPDX-License-Identifier: GPL-3.0-or-later
"""The direct path's light parameters, driven by the lights themselves.

Lights cannot be read from inside an OSL shader, so each direct-light slot
of the script node (``Light<i>Position``, ``Direction``, ``Color``, ``Spot``)
gets a driver on the light object and its light data.  The drivers are plain
transform/property variables with *simple expressions* (arithmetic and
``sin``/``cos``/``max``), which Blender evaluates without Python, so:

* every frame of an animation sees that frame's lights: the depsgraph
  evaluates the light's animation before the driver (no frame-change handler,
  no one-frame lag);
* a farm node without the add-on and with Python auto-run off
  (Blender's default) renders animated lights right.

``material.sync_lights`` decides which light goes into which slot and the
light type (``Light<i>Type``); it calls :func:`drive_slot` /
:func:`clear_slot` here.
"""

from __future__ import annotations

__all__ = ["drive_slot", "clear_slot", "slot_driver_light", "all_simple", "POINT_INTENSITY_PER_WATT_EXPR"]

#: 1/(4 pi): radiant intensity (W/sr) per watt of a point/spot light (material.POINT_INTENSITY_PER_WATT).
POINT_INTENSITY_PER_WATT_EXPR = "0.07957747154594767"

# -Z axis of the world rotation R = Rz(c) Ry(b) Rx(a) (Euler XYZ of the world matrix, whatever the
# object's own rotation mode or parenting): the direction a sun or spot shines in.
_DIRECTION = (
    "-(cos(c)*sin(b)*cos(a) + sin(c)*sin(a))",
    "cos(c)*sin(a) - sin(c)*sin(b)*cos(a)",
    "-cos(b)*cos(a)",
)
_SLOT_SOCKETS = ("Position", "Direction", "Color", "Spot")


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
    return f"{ob.name}|{ob.data.name}|{ob.data.type}"


def drive_slot(sn, i: int, ob) -> bool:
    """Drive slot ``i`` of script node ``sn`` by light object ``ob``; True if the drivers were (re)built."""
    tree = sn.id_data
    tag = f"structcolor_light{i}"
    if tree.get(tag) == _signature(ob) and slot_driver_light(sn, i) == ob:
        return False
    light = ob.data
    p_pos, p_dir = _path(sn, f"Light{i}Position"), _path(sn, f"Light{i}Direction")
    p_col, p_spot = _path(sn, f"Light{i}Color"), _path(sn, f"Light{i}Spot")
    for k, axis in enumerate("XYZ"):
        drv = _new_driver(tree, p_pos, k, "x")
        _transform_var(drv, "x", ob, f"LOC_{axis}")
    for k in range(3):
        drv = _new_driver(tree, p_dir, k, _DIRECTION[k])
        for name, rot in (("a", "ROT_X"), ("b", "ROT_Y"), ("c", "ROT_Z")):
            _transform_var(drv, name, ob, rot)
    scale = "" if light.type == "SUN" else f"*{POINT_INTENSITY_PER_WATT_EXPR}"
    for k in range(3):
        drv = _new_driver(tree, p_col, k, f"c*e{scale}")
        _prop_var(drv, "c", light, f"color[{k}]")
        _prop_var(drv, "e", light, "energy")
    for k in range(2):
        tree.driver_remove(p_spot, k)
    if light.type == "SPOT":
        drv = _new_driver(tree, p_spot, 0, "cos(0.5*s)")
        _prop_var(drv, "s", light, "spot_size")
        drv = _new_driver(tree, p_spot, 1, "max((1.0 - cos(0.5*s))*b, 0.000001)")
        _prop_var(drv, "s", light, "spot_size")
        _prop_var(drv, "b", light, "spot_blend")
    tree[tag] = _signature(ob)
    return True


def clear_slot(sn, i: int) -> None:
    """Remove slot ``i``'s drivers (an unused slot keeps the zeros sync_lights writes)."""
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
