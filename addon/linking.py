# SPDX-License-Identifier: GPL-3.0-or-later
"""Non-destructive light linking: exclude structcolor objects from the lights the direct path handles.

The direct path evaluates sun/point/spot/area lights inside the shader, so those
lights must not light the same objects a second time through the closures
(DESIGN.md §3).  That needs the objects excluded in the light's *receiver*
collection.  A light that already has one (the user's own light linking) keeps
it: our objects are added to it with link state EXCLUDE, and what we added or
changed is recorded on the light (custom property ``structcolor_linking``) so
that :func:`restore` puts back exactly what was there.  A light without a
receiver collection gets a collection of ours, removed again on restore.
Blocker (shadow) collections are never touched.
"""

from __future__ import annotations

import json
from collections.abc import Iterable

import bpy

__all__ = ["exclude", "restore", "restore_all", "STATE_KEY"]

#: Custom property on a light object: JSON of what :func:`exclude` changed.
STATE_KEY = "structcolor_linking"
_OWN_PREFIX = "structcolor receivers"


def _state(light: bpy.types.Object) -> dict | None:
    raw = light.get(STATE_KEY)
    if not raw:
        return None
    try:
        return json.loads(raw)
    except (TypeError, ValueError):
        return None


def _save(light: bpy.types.Object, state: dict | None) -> None:
    if state is None:
        if STATE_KEY in light:
            del light[STATE_KEY]
    else:
        text = json.dumps(state, sort_keys=True)
        if light.get(STATE_KEY) != text:
            light[STATE_KEY] = text


def _entries(coll: bpy.types.Collection) -> dict[str, bpy.types.CollectionObject]:
    """Object name → its collection entry (``collection_objects`` runs parallel to ``objects``)."""
    return {ob.name: entry for ob, entry in zip(coll.objects, coll.collection_objects)}


def exclude(light: bpy.types.Object, objects: Iterable[bpy.types.Object]) -> bpy.types.Collection:
    """Exclude ``objects`` (and only them, of ours) from ``light``; keep the user's linking.

    Idempotent: only what changed is written (safe from a depsgraph handler).
    Objects excluded by an earlier call but not in ``objects`` now get back
    what they had.
    """
    wanted = {ob.name: ob for ob in objects}
    if not wanted:
        restore(light)
        return light.light_linking.receiver_collection
    ll = light.light_linking
    state = _state(light)
    coll = ll.receiver_collection
    if state is not None and (coll is None or coll.name != state["collection"]):
        # The user re-linked the light meanwhile: their collection wins; forget ours.
        if state.get("created"):
            old = bpy.data.collections.get(state["collection"])
            if old is not None and old.users == 0:
                bpy.data.collections.remove(old)
        state = None
    if coll is None:
        coll = bpy.data.collections.new(f"{_OWN_PREFIX} ({light.name})")
        ll.receiver_collection = coll
        state = {"collection": coll.name, "created": True, "added": [], "changed": {}}
    elif state is None:
        state = {"collection": coll.name, "created": False, "added": [], "changed": {}}
    # Give back what objects no longer ours had.
    for name in [n for n in state["added"] if n not in wanted]:
        ob = bpy.data.objects.get(name)
        if ob is not None and ob.name in coll.objects:
            coll.objects.unlink(ob)
        state["added"].remove(name)
    entries = _entries(coll)
    for name in [n for n in state["changed"] if n not in wanted]:
        if name in entries:
            entries[name].light_linking.link_state = state["changed"][name]
        del state["changed"][name]
    for name, ob in wanted.items():
        if name not in coll.objects:
            coll.objects.link(ob)
            state["added"].append(name)
        entry = _entries(coll)[name]
        if entry.light_linking.link_state != "EXCLUDE":
            if name not in state["added"] and name not in state["changed"]:
                state["changed"][name] = entry.light_linking.link_state
            entry.light_linking.link_state = "EXCLUDE"
    _save(light, state)
    return coll


def restore(light: bpy.types.Object) -> bool:
    """Undo everything :func:`exclude` did to ``light``; True if there was something to undo."""
    state = _state(light)
    if state is None:
        return False
    coll = bpy.data.collections.get(state["collection"])
    if coll is not None:
        for name in state["added"]:
            ob = bpy.data.objects.get(name)
            if ob is not None and ob.name in coll.objects:
                coll.objects.unlink(ob)
        entries = _entries(coll)
        for name, link_state in state["changed"].items():
            if name in entries:
                entries[name].light_linking.link_state = link_state
        if state.get("created"):
            if light.light_linking.receiver_collection == coll:
                light.light_linking.receiver_collection = None
            if not coll.objects and not coll.children and coll.users == 0:
                bpy.data.collections.remove(coll)
    _save(light, None)
    return True


def restore_all() -> int:
    """:func:`restore` every light of the file (extension disabled); returns how many changed."""
    return sum(restore(ob) for ob in bpy.data.objects if ob.type == "LIGHT")
