# SPDX-License-Identifier: GPL-3.0-or-later
"""Settings of structcolor: the scan, the band-pass, the optics, the quality.

Each structcolor material carries its own :class:`StructcolorSettings`
(``material.structcolor``): the panel edits the active object's active
material when it is a structcolor material (:func:`settings_for`), and the
scene's copy (``scene.structcolor``, the defaults of the next new material)
otherwise.  Lengths carry their unit in the property
name (``period_mean_nm``); :func:`.state.build_params` converts them to the SI
:class:`~..precompute.params.BuildParams` that shapes the tables.  The update
callbacks hand over to :mod:`.state` (re-read the scan, look up cached tables).
"""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from ..precompute.limits import LIMITS
from ..precompute.params import EGG_SAC_IN_WATER, MEDIA, PARAMS, PERIOD_STD_FRACTION
from . import state
from .state import build_params, medium_ior, scan_spec  # noqa: F401  (the settings' conversions live in state)

__all__ = ["StructcolorSettings", "build_params", "scan_spec", "medium_ior", "settings_for", "active_material",
           "is_structcolor", "copy_settings", "classes", "register", "unregister"]

#: Custom property our materials carry (their table folder): marks them as ours.
MATERIAL_MARKER = "structcolor_tables"

SOURCES = (
    ("FILE", "AFM File", "A height scan read from an instrument file"),
    ("EGG_SAC", "Egg-Sac Sample", "The built-in synthetic egg-sac-like scan (μ 230 nm folds on a 72 µm patch)"),
    ("GRATING", "Grating Sample", "A built-in synthetic sinusoidal grating of the period below"),
)
FILTERS = (
    ("ideal", "Ideal", "Sharp band-pass 1/(μ+σ) ≤ |f| ≤ 1/(μ−σ)"),
    ("gaussian", "Gaussian", "Gaussian band-pass centred on 1/μ"),
    ("butterworth", "Butterworth", "Smooth 4th-order band-pass"),
)
MODELS = (
    ("rayleigh-rice", "Rayleigh–Rice", "Small-perturbation theory, exact Fresnel glossy: matches RCWA within 1–7 % on shallow gratings (default)"),
    ("paper", "Paper (Kirchhoff)", "The paper's Kirchhoff/Stam factor and Schlick Fresnel, to reproduce its figures (too bright at grazing)"),
)
TANGENTS = (
    ("UV", "UV Map", "The scan's X axis follows the UV map's U direction"),
    ("X", "Around X", "Around the object's X axis (tangent = X × normal): no UVs needed"),
    ("Y", "Around Y", "Around the object's Y axis (tangent = Y × normal): no UVs needed"),
    ("Z", "Around Z", "Around the object's Z axis (tangent = Z × normal), e.g. a sphere's latitude circles"),
)
MEDIUMS = (
    ("AIR", "Air", f"Surrounding medium air, n₁ = {MEDIA['air']:g}"),
    ("WATER", "Water", f"Surrounding medium water, n₁ = {MEDIA['water']:g}"),
    ("CUSTOM", "Custom", "Surrounding medium of the refractive index below"),
)
SPECTRAL_MODES = (
    ("auto", "Auto", "Chosen from the scene: exact lamps when it has sun/point/spot/area lights, sampled light otherwise"),
    ("lobes", "Sampled Light", "Every light (environment, lamps, bounced) through sampled directions: general, noisier"),
    ("direct", "Exact Lamps", "Only the sun/point/spot/area lights, computed in the shader: sun/point/spot noise-free, "
     "area lights integrated over their shape (little noise); no environment"),
    ("hybrid", "Lamps + Sampled", "Sun/point/spot/area lights in the shader, everything else (environment, bounced) sampled"),
)
UNIT_ITEMS = (
    ("relative", "Paper (Relative)", "The paper's normalisation: the colour's peak just reaches the highlight of the flat "
     "surface, whatever the scan's depth (visible under ordinary light), unless that would reflect more light than "
     "the surface receives: then as bright as energy allows"),
    ("physical", "As Measured", "The scan's own heights (first-order scattering): shallow structures are faint, "
     "as in reality"),
)
RESOLUTIONS = (
    ("256", "256", "256² texel tables: quick previews"),
    ("512", "512", "512² texel tables: the default"),
    ("1024", "1024", "1024² texel tables: fine detail, slower precompute"),
)

def _described(field: str, **panel: object) -> dict[str, object]:
    """A setting's keywords from :data:`~..precompute.params.PARAMS` (label, tooltip, hard limits in its unit);
    its default is :data:`~..precompute.params.EGG_SAC_IN_WATER`'s.  ``panel`` adds what only the panel has
    (soft limits, precision, the update callback)."""
    d = PARAMS[field]
    kw: dict[str, object] = {"name": d.label, "description": d.description}
    default = getattr(EGG_SAC_IN_WATER, field)
    if d.choices:
        kw["default"] = str(default)
    elif field == "resolution":
        kw["default"] = str(int(default))
    else:
        kw["default"] = d.to_panel(default)
        r = d.limits
        if r is not None:
            kw["min"] = 0.0 if d.off is not None else d.to_panel(r.lo)  # 0 = off
            kw["max"] = d.to_panel(r.hi)
    kw.update(panel)
    return kw


# Enum items built by callbacks must stay referenced from Python (Blender keeps raw pointers).
_channel_items: list[tuple[str, str, str]] = []


def _channels(self: "StructcolorSettings", context: bpy.types.Context | None) -> list[tuple[str, str, str]]:
    """Channels of the current file, as read by :func:`list_channels` at import."""
    _channel_items.clear()
    names = [c for c in self.channels_csv.split("\t") if c]
    for name in names or ["Height"]:
        _channel_items.append((name, name, f"Read the '{name}' channel"))
    return _channel_items


def _params_changed(self: "StructcolorSettings", context: bpy.types.Context | None) -> None:
    """Any table-shaping change: refresh the previews if cached tables already match."""
    state.refresh_from_cache(self)


def _tangent_changed(self: "StructcolorSettings", context: bpy.types.Context | None) -> None:
    """A material's own settings: rewire its Tangent input at once (no rebuild: the tables do not change)."""
    mat = self.id_data
    if isinstance(mat, bpy.types.Material) and is_structcolor(mat):
        from .material import set_tangent

        set_tangent(mat, self.tangent.lower())


def _channel_changed(self: "StructcolorSettings", context: bpy.types.Context | None) -> None:
    """A new channel is a new scan: re-read it (quietly; errors go to the status line)."""
    if state.updates_suspended():
        return
    if self.source == "FILE" and self.filepath:
        state.load_scan_into(self, report=None)


class StructcolorSettings(bpy.types.PropertyGroup):
    """What structcolor builds its tables from: per material (and the scene's defaults for new ones)."""

    # -- the scan -----------------------------------------------------------
    source: EnumProperty(name="Source", items=SOURCES, default="FILE", update=_params_changed,
                         description="Where the height-field comes from")  # type: ignore[valid-type]
    filepath: StringProperty(name="Scan File", subtype="FILE_PATH", default="",
                             description="AFM height scan (Gwyddion, Nanoscope, JPK, Igor, NID, MI, TIFF, NumPy, text …)")  # type: ignore[valid-type]
    channels_csv: StringProperty(name="Channels", default="", options={"HIDDEN"},
                                 description="Tab-separated channel names of the file (internal)")  # type: ignore[valid-type]
    channel: EnumProperty(name="Channel", items=_channels, update=_channel_changed,
                          description="Which channel of the file holds the heights")  # type: ignore[valid-type]
    pixel_size_nm: FloatProperty(name="Pixel Size (nm)", default=0.0, min=0.0, soft_max=1000.0, precision=2,
                                 description="Size of one scan pixel in nanometres, for files that do not store it "
                                 "(NumPy, plain text); 0 = read it from the file")  # type: ignore[valid-type]
    grating_period_nm: FloatProperty(name="Grating Period", default=1000.0, min=50.0, soft_max=10000.0,
                                     update=_params_changed,
                                     description="Ridge spacing of the built-in grating sample, in nanometres")  # type: ignore[valid-type]

    # -- what was read (filled by the import operator) -----------------------
    scan_loaded: BoolProperty(name="Scan Loaded", default=False, options={"HIDDEN"})  # type: ignore[valid-type]
    scan_hash: StringProperty(name="Scan Hash", default="", options={"HIDDEN"})  # type: ignore[valid-type]
    scan_rows: IntProperty(name="Rows", default=0, options={"HIDDEN"})  # type: ignore[valid-type]
    scan_cols: IntProperty(name="Columns", default=0, options={"HIDDEN"})  # type: ignore[valid-type]
    scan_pixel_y_nm: FloatProperty(name="Pixel Y", default=0.0, options={"HIDDEN"})  # type: ignore[valid-type]
    scan_pixel_x_nm: FloatProperty(name="Pixel X", default=0.0, options={"HIDDEN"})  # type: ignore[valid-type]
    scan_format: StringProperty(name="Format", default="", options={"HIDDEN"})  # type: ignore[valid-type]
    detected_period_nm: FloatProperty(name="Detected Period", default=0.0, options={"HIDDEN"})  # type: ignore[valid-type]
    detected_orientation_deg: FloatProperty(name="Detected Orientation", default=0.0, options={"HIDDEN"})  # type: ignore[valid-type]
    detected_prominence: FloatProperty(name="Peak Prominence", default=0.0, options={"HIDDEN"})  # type: ignore[valid-type]
    detected_confidence: FloatProperty(name="Period Confidence", default=0.0, options={"HIDDEN"})  # type: ignore[valid-type]
    detected_reason: StringProperty(name="No-Period Reason", default="", options={"HIDDEN"})  # type: ignore[valid-type]

    # -- band-pass ------------------------------------------------------------
    use_detected_period: BoolProperty(name="Use Detected Period", default=True, update=_params_changed,
                                      description="Centre the band-pass on the period detected in the scan "
                                      f"(σ = {PERIOD_STD_FRACTION * 100:g} % of it)")  # type: ignore[valid-type]
    period_mean_nm: FloatProperty(**_described("period_mean_m", soft_max=20000.0, precision=1,
                                               update=_params_changed))  # type: ignore[valid-type]
    period_std_nm: FloatProperty(**_described("period_std_m", soft_max=10000.0, precision=1,
                                              update=_params_changed))  # type: ignore[valid-type]
    filter: EnumProperty(items=FILTERS, **_described("filter", update=_params_changed))  # type: ignore[valid-type]
    coherence_um: FloatProperty(**_described("coherence_fwhm_m", soft_max=500.0, precision=1,
                                             update=_params_changed))  # type: ignore[valid-type]
    layers_sigma_per_um: FloatProperty(**_described("layers_sigma_per_um", soft_max=5.0, precision=2,
                                                    update=_params_changed))  # type: ignore[valid-type]

    # -- optics -----------------------------------------------------------------
    medium: EnumProperty(name="Medium", items=MEDIUMS, default="AIR", update=_params_changed,
                         description="What surrounds the surface (sets n₁)")  # type: ignore[valid-type]
    medium_ior_custom: FloatProperty(name="Medium IOR", default=1.0, min=1.0, max=4.0, precision=3,
                                     update=_params_changed,
                                     description="Refractive index n₁ of a custom medium")  # type: ignore[valid-type]
    material_ior: FloatProperty(**_described("material_ior", precision=3,
                                             update=_params_changed))  # type: ignore[valid-type]
    model: EnumProperty(items=MODELS, **_described("model", update=_params_changed))  # type: ignore[valid-type]
    units: EnumProperty(items=UNIT_ITEMS, **_described("units", update=_params_changed))  # type: ignore[valid-type]
    glossy_exponent: FloatProperty(**_described("glossy_exponent", soft_min=1.0, soft_max=5000.0,
                                                update=_params_changed))  # type: ignore[valid-type]

    # -- quality ----------------------------------------------------------------
    lobes: IntProperty(name="Colour Samples", default=8, min=0, max=int(LIMITS["lobes"].hi),
                       description="Directions sampled per shading point for environment and bounced light: more = less "
                       "noise, slower (8 is a good start; exact lamps need none)")  # type: ignore[valid-type]
    lobes_diffuse: IntProperty(name="Bounce Samples", default=2, min=0, max=int(LIMITS["lobes"].hi),
                               description="As Colour Samples, for light bounced off other surfaces (cheaper, less visible)")  # type: ignore[valid-type]
    tangent: EnumProperty(name="Grating Direction", items=TANGENTS, default="UV", update=_tangent_changed,
                          description="Which way the scan's X axis runs on the surface: along the UV map, or around "
                          "an object axis (spheres and tubes need no careful UVs)")  # type: ignore[valid-type]
    spectral_mode: EnumProperty(name="Light Paths", items=SPECTRAL_MODES, default="auto",
                                description="Which lights the structural colour is computed for, and how: exactly "
                                "for sun/point/spot/area lights, by sampling for environment and bounced light")  # type: ignore[valid-type]
    direct_step_nm: FloatProperty(name="Reference Step (nm)", default=0.0, min=0.0, max=100.0, unit="NONE",
                                  description="Direct path: 0 (or below 0.5) reads the precomputed spectral integral L(s) (fast); "
                                  "0.5–100 nm sums the spectrum at that fixed step, as the paper's pixel shader "
                                  "(reference, slower: 5 nm costs 4–7× the table)")  # type: ignore[valid-type]
    resolution: EnumProperty(items=RESOLUTIONS, **_described("resolution", update=_params_changed))  # type: ignore[valid-type]

    # -- state of the last build ------------------------------------------------
    table_dir: StringProperty(name="Tables", subtype="DIR_PATH", default="", options={"HIDDEN"},
                              description="Folder of the tables built last")  # type: ignore[valid-type]
    table_key: StringProperty(name="Table Key", default="", options={"HIDDEN"})  # type: ignore[valid-type]
    tables_ready: BoolProperty(name="Tables Ready", default=False, options={"HIDDEN"})  # type: ignore[valid-type]
    diffraction_visible: BoolProperty(name="Diffraction Visible", default=True, options={"HIDDEN"})  # type: ignore[valid-type]
    band_text: StringProperty(name="Band", default="", options={"HIDDEN"})  # type: ignore[valid-type]
    reach_text: StringProperty(name="Reach", default="", options={"HIDDEN"},
                               description="What the medium limits (empty when every visible λ diffracts)")  # type: ignore[valid-type]
    first_order_text: StringProperty(name="First Order", default="", options={"HIDDEN"},
                                     description="Why first-order theory or the albedo bound does not hold for the tables "
                                     "(empty when both do)")  # type: ignore[valid-type]
    status: StringProperty(name="Status", default="", options={"HIDDEN"})  # type: ignore[valid-type]
    slice_theta_deg: FloatProperty(name="Slice θᵢ", default=30.0, min=0.0, max=89.0, update=_params_changed,
                                   description="Incidence angle of the BRDF-slice preview, degrees")  # type: ignore[valid-type]
    preset: StringProperty(name="Preset", default="", description="Name of the preset applied last")  # type: ignore[valid-type]


def active_material(context: bpy.types.Context) -> bpy.types.Material | None:
    """The active object's active material (None without one)."""
    ob = getattr(context, "object", None) or getattr(context, "active_object", None)
    return getattr(ob, "active_material", None) if ob is not None else None


def is_structcolor(mat: bpy.types.Material | None) -> bool:
    """Whether ``mat`` was made by structcolor."""
    return mat is not None and MATERIAL_MARKER in mat


def settings_for(context: bpy.types.Context) -> StructcolorSettings:
    """The settings the panel edits: the active structcolor material's, else the scene's (new-material defaults)."""
    mat = active_material(context)
    own = getattr(mat, "structcolor", None) if is_structcolor(mat) else None
    # A material from before per-material settings has none of its own yet: edit the scene's
    # (its old source) until the next Apply copies them into the material.
    if own is not None and (own.table_dir or own.scan_loaded):
        return own
    return context.scene.structcolor


def copy_settings(src: StructcolorSettings, dst: StructcolorSettings) -> None:
    """Every property of ``src`` into ``dst`` (the channel list before the channel)."""
    if src == dst:
        return
    names = [p.identifier for p in src.bl_rna.properties if p.identifier != "rna_type" and not p.is_readonly]
    names.sort(key=lambda n: n == "channel")
    with state.suspended():
        for name in names:
            try:
                setattr(dst, name, getattr(src, name))
            except (TypeError, ValueError):
                pass


classes = (StructcolorSettings,)


def register() -> None:
    """Register the settings and attach them to every scene."""
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.structcolor = bpy.props.PointerProperty(type=StructcolorSettings, name="structcolor")
    bpy.types.Material.structcolor = bpy.props.PointerProperty(type=StructcolorSettings, name="structcolor")


def unregister() -> None:
    """Detach the settings from materials and scenes and unregister them."""
    del bpy.types.Material.structcolor
    del bpy.types.Scene.structcolor
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
