# SPDX-License-Identifier: GPL-3.0-or-later
"""Handles on a structcolor material's nodes, shared by the wiring and the light sync.

:mod:`.material` builds the node group; :mod:`.lights` writes the lights into
it.  Both find the OSL script node and write its sockets through here, so
neither imports the other's internals.
"""

from __future__ import annotations

import bpy

__all__ = ["SCRIPT_NODE", "MODE_PROP", "script_node", "group_node", "set_input"]

#: Name of the OSL script node inside the material's node group.
SCRIPT_NODE = "structcolor_osl"
#: Custom property of a structcolor material: its light-path mode (``auto`` | ``lobes`` | ``direct`` | ``hybrid``).
MODE_PROP = "structcolor_mode"


def script_node(mat: bpy.types.Material | None) -> bpy.types.Node | None:
    """The OSL script node of a structcolor material (inside its node group)."""
    if mat is None or mat.node_tree is None:
        return None
    for node in mat.node_tree.nodes:
        if node.type == "GROUP" and node.node_tree is not None:
            sn = node.node_tree.nodes.get(SCRIPT_NODE)
            if sn is not None:
                return sn
    return None


def group_node(mat: bpy.types.Material | None) -> bpy.types.Node | None:
    """The structcolor group node of a material (its per-material parameters), or None."""
    if mat is None or mat.node_tree is None:
        return None
    for node in mat.node_tree.nodes:
        if node.type == "GROUP" and node.node_tree is not None and SCRIPT_NODE in node.node_tree.nodes:
            return node
    return None


def set_input(node: bpy.types.Node, name: str, value: object) -> None:
    """Write socket ``name`` of ``node`` only when the value differs (a depsgraph handler must not loop)."""
    sock = node.inputs.get(name)
    if sock is None:
        raise RuntimeError(f"structcolor shader has no input '{name}' (OSL compile failed?)")
    if sock.type == "INT":
        value = int(value)
    elif sock.type == "VALUE":
        value = float(value)
    elif sock.type == "RGBA" and len(value) == 3:
        value = (*value, 1.0)
    cur = sock.default_value
    try:
        same = tuple(cur) == tuple(value)  # vectors, colours
    except TypeError:
        same = cur == value
    if not same:
        sock.default_value = value
