# SPDX-License-Identifier: GPL-3.0-or-later
"""The structcolor panel, in Material Properties and the Shader Editor's sidebar.

One set of ``draw_*`` functions; :func:`_make_panels` builds the panel
classes for each space (a main panel and sub-panels: Scan, Band-Pass,
Optics, Quality, Previews).
"""

from __future__ import annotations

from pathlib import Path

import bpy

from . import previews

__all__ = ["classes"]


def _settings(context: bpy.types.Context):
    from .properties import settings_for

    return settings_for(context)


def _group_node(context: bpy.types.Context):
    from .material import group_node
    from .properties import active_material, is_structcolor

    mat = active_material(context)
    return (mat, group_node(mat)) if is_structcolor(mat) else (mat, None)


_cache_size: list = [0.0, ""]


def _cache_label() -> str:
    """'Clear Cache (3.8 MB)', re-measured at most every 2 s (draw runs on every redraw)."""
    import time

    from . import jobs

    now = time.monotonic()
    if now - _cache_size[0] > 2.0:
        try:
            size, count = jobs.cache_size()
            _cache_size[1] = f"Clear Cache ({jobs.human_size(size)}, {count} set{'s' if count != 1 else ''})"
        except OSError:
            _cache_size[1] = "Clear Cache"
        _cache_size[0] = now
    return _cache_size[1]


def draw_main(layout: bpy.types.UILayout, context: bpy.types.Context) -> None:
    """Presets, the Apply button and the status line."""
    s = _settings(context)
    row = layout.row(align=True)
    row.operator_menu_enum("structcolor.preset_load", "name", text=s.preset or "Presets", icon="PRESET")
    row.operator("structcolor.preset_save", text="", icon="ADD")
    col = layout.column(align=True)
    col.scale_y = 1.3
    mat, gnode = _group_node(context)
    col.operator("structcolor.apply", icon="MATERIAL",
                 text=f"Update '{mat.name}'" if gnode is not None else "Apply to Selected")
    col.operator("structcolor.precompute", icon="FILE_REFRESH")
    layout.label(text=f"Editing material '{mat.name}'" if gnode is not None else
                 "Settings for a new material", icon="MATERIAL_DATA" if gnode is not None else "ADD")
    if gnode is not None:
        col = layout.column(align=True)
        col.use_property_split = True
        for name in ("Strength", "Glossy", "Base Color", "Base Alpha"):
            sock = gnode.inputs.get(name)
            if sock is not None and not sock.is_linked:
                col.prop(sock, "default_value", text=name)
        col.label(text="Base: diffuse pigment under the clear surface", icon="INFO")
        col.label(text="Strength above one: brighter colour, no longer energy-conserving")
    layout.prop(s, "tangent")
    from .material import osl_support

    scene = context.scene
    warn = osl_support(scene)
    if warn:
        _wrapped_box(layout, warn, "ERROR")
    if s.scan_loaded and s.tables_ready and s.first_order_text:
        # precompute.first_order: outside first order, or the albedo bound does not hold
        _wrapped_box(layout, s.first_order_text, "ERROR")
    if s.scan_loaded and s.tables_ready and s.reach_text:
        # What the medium lets through (precompute.tables.reach_summary), one clause a line.
        box = layout.box()
        icon = "INFO" if s.diffraction_visible else "ERROR"
        for clause in s.reach_text.replace(": ", ";").split(";"):
            box.label(text=clause.strip(), icon=icon)
            icon = "NONE"
    if s.status:
        layout.label(text=s.status, icon="NONE")


def _wrapped_box(layout: bpy.types.UILayout, text: str, icon: str) -> None:
    """``text`` in a box, wrapped at 48 characters (labels do not wrap), ``icon`` on the first line."""
    box = layout.box()
    line = ""
    for w in text.split(" "):
        if line and len(line) + len(w) > 48:
            box.label(text=line, icon=icon)
            line, icon = "", "NONE"
        line = f"{line} {w}".strip()
    box.label(text=line, icon=icon)


def draw_scan(layout: bpy.types.UILayout, context: bpy.types.Context) -> None:
    """Source, file, channel and what was read."""
    s = _settings(context)
    layout.prop(s, "source")
    if s.source == "FILE":
        row = layout.row(align=True)
        row.prop(s, "filepath", text="")
        row.operator("structcolor.import_scan", text="", icon="FILEBROWSER")
        if s.channels_csv.count("\t") >= 1:
            layout.prop(s, "channel")
        layout.prop(s, "pixel_size_nm")
    elif s.source == "GRATING":
        layout.prop(s, "grating_period_nm")
    if s.source != "FILE" and not s.scan_loaded:
        layout.operator("structcolor.use_sample", text="Load Sample").source = s.source
    if not s.scan_loaded:
        layout.label(text="No scan read yet", icon="INFO")
        return
    col = layout.column(align=True)
    col.label(text=f"{s.scan_format}: {s.scan_cols} × {s.scan_rows} px")
    col.label(text=f"Pixel {s.scan_pixel_x_nm:.2f} × {s.scan_pixel_y_nm:.2f} nm, "
              f"{s.scan_cols * s.scan_pixel_x_nm / 1000:.1f} × {s.scan_rows * s.scan_pixel_y_nm / 1000:.1f} µm")
    if s.detected_period_nm > 0:
        col.label(text=f"Detected period {s.detected_period_nm:.0f} nm, ridges at {s.detected_orientation_deg:.0f}°"
                  f" (confidence {s.detected_confidence:.2f})")
    else:
        col.label(text="No clear period in the scan: the preset's band is kept", icon="INFO")
        if s.detected_reason:
            col.label(text=s.detected_reason.split(" (")[0])
    icon = previews.icon_id("height")
    if icon:
        layout.template_icon(icon_value=icon, scale=8.0)


def draw_band(layout: bpy.types.UILayout, context: bpy.types.Context) -> None:
    """Band-pass filter: period mean/spread, filter, coherence, layers."""
    s = _settings(context)
    layout.use_property_split = True
    layout.prop(s, "use_detected_period")
    col = layout.column(align=True)
    col.enabled = not s.use_detected_period
    col.prop(s, "period_mean_nm")
    col.prop(s, "period_std_nm")
    layout.prop(s, "filter")
    layout.prop(s, "coherence_um")
    layout.prop(s, "layers_sigma_per_um")
    if s.band_text:
        layout.label(text=s.band_text)


def draw_optics(layout: bpy.types.UILayout, context: bpy.types.Context) -> None:
    """Medium, material IOR and glossiness."""
    s = _settings(context)
    layout.use_property_split = True
    layout.prop(s, "medium")
    if s.medium == "CUSTOM":
        layout.prop(s, "medium_ior_custom")
    layout.prop(s, "material_ior")
    layout.prop(s, "model")
    layout.prop(s, "glossy_exponent")
    layout.prop(s, "units")


def draw_quality(layout: bpy.types.UILayout, context: bpy.types.Context) -> None:
    """Lobes, spectral mode, table resolution."""
    s = _settings(context)
    layout.use_property_split = True
    _mat, gnode = _group_node(context)
    if gnode is not None:  # the material's own values (the node group's inputs)
        layout.prop(gnode.inputs["Lobes"], "default_value", text="Colour Samples")
        layout.prop(gnode.inputs["Lobes Diffuse"], "default_value", text="Bounce Samples")
    else:
        layout.prop(s, "lobes")
        layout.prop(s, "lobes_diffuse")
    layout.prop(s, "spectral_mode")
    layout.prop(s, "resolution")
    if s.table_dir:
        layout.label(text=f"Tables: {Path(s.table_dir).name}", icon="FILE_CACHE")
    layout.operator("structcolor.clear_cache", text=_cache_label(), icon="TRASH")
    from . import lights

    active = lights.resolve_mode(context.scene, s.spectral_mode)
    if active in ("direct", "hybrid"):
        layout.prop(s, "direct_step_nm")
    layout.label(text=f"Now: {_PATH_NAME[active]} — {_PATH_WHY[active]}", icon="LIGHT")


_PATH_NAME = {"direct": "exact lamps", "lobes": "sampled light", "hybrid": "lamps + sampled"}
#: Why each light path runs (the scene decides, unless the user forces one).
_PATH_WHY = {
    "direct": "only point/spot/sun/area lights: evaluated in the shader, (almost) no noise",
    "lobes": "no point/spot/sun/area light: sampled lobes for HDRI/indirect",
    "hybrid": "lamps in the shader, the rest through sampled lobes",
}


def draw_farm(layout: bpy.types.UILayout, context: bpy.types.Context) -> None:
    """Tables travel with the .blend: beside it (saved automatically) or packed inside."""
    col = layout.column(align=True)
    col.operator("structcolor.pack_tables", icon="PACKAGE")
    col.operator("structcolor.unpack_tables", icon="UGLYPACKAGE")
    col.operator("structcolor.relocate_tables", icon="FILE_FOLDER")
    packed = any(m.get("structcolor_pack") for m in bpy.data.materials)  # portable.PROP_PACK
    layout.label(text="Farm: packed tables need the add-on or blender -b -y" if packed
                 else "Farm: ship the .blend with its structcolor_tables folder", icon="INFO")


def draw_previews(layout: bpy.types.UILayout, context: bpy.types.Context) -> None:
    """Filtered spectrum and BRDF slice."""
    s = _settings(context)
    if not s.tables_ready:
        layout.label(text="Parameters changed: Build Tables to update", icon="INFO")
    row = layout.row()
    for name, label in (("spectrum", "Filtered spectrum (log)"), ("slice", "BRDF slice")):
        col = row.column()
        col.label(text=label)
        icon = previews.icon_id(name)
        if icon:
            col.template_icon(icon_value=icon, scale=6.0)
        else:
            col.label(text="—")
    layout.prop(s, "slice_theta_deg")


_SECTIONS = (
    ("scan", "Scan", draw_scan, False),
    ("band", "Band-Pass", draw_band, False),
    ("optics", "Optics", draw_optics, True),
    ("quality", "Quality", draw_quality, True),
    ("previews", "Previews", draw_previews, False),
    ("farm", "Render Farm", draw_farm, True),
)


def _make_panels(space: str) -> list[type]:
    """The main panel and its sub-panels for ``space`` ("MATERIAL" or "NODE")."""
    if space == "MATERIAL":
        base = {"bl_space_type": "PROPERTIES", "bl_region_type": "WINDOW", "bl_context": "material"}
    else:
        base = {"bl_space_type": "NODE_EDITOR", "bl_region_type": "UI", "bl_category": "structcolor"}

    def poll(cls, context: bpy.types.Context) -> bool:
        if getattr(context.scene, "structcolor", None) is None:
            return False
        if space == "NODE":
            sd = context.space_data
            return sd is not None and getattr(sd, "tree_type", "") == "ShaderNodeTree"
        return True

    main_id = f"STRUCTCOLOR_PT_{space.lower()}"
    out: list[type] = [
        type(main_id, (bpy.types.Panel,), {
            **base,
            "bl_idname": main_id,
            "bl_label": "Structural Colour",
            "__doc__": "Structural colour from an AFM scan (structcolor)",
            "poll": classmethod(poll),
            "draw": lambda self, context: draw_main(self.layout, context),
        })
    ]
    for key, label, draw, closed in _SECTIONS:
        idname = f"{main_id}_{key}"
        out.append(type(idname, (bpy.types.Panel,), {
            **base,
            "bl_idname": idname,
            "bl_label": label,
            "bl_parent_id": main_id,
            "bl_options": {"DEFAULT_CLOSED"} if closed else set(),
            "__doc__": f"structcolor: {label}",
            "draw": (lambda d: lambda self, context: d(self.layout, context))(draw),
        }))
    return out


classes = tuple(_make_panels("MATERIAL") + _make_panels("NODE"))
