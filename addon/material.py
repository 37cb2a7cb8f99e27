# SPDX-License-Identifier: GPL-3.0-or-later
"""Material wiring: the structcolor OSL shader in a node group, usable headless.

``apply_material(obj, table_dir)`` loads ``osl/structcolor.osl`` (its headers
inlined, :func:`shader_source`) into a text
datablock (Internal script mode: the .blend carries the shader, nothing is
compiled into the extension folder), wraps the script node in a node group
with labelled sockets, links a UV Tangent node into its tangent input, sets
the table paths and the constants of ``manifest.json`` and assigns the
material, then hands the scene's lights to :func:`.lights.sync_lights` (the
direct-light slots, driven by the lights, and light linking).  The group's
second output is the no-OSL preview (``fallback.py``); :func:`osl_support`
says what a device or engine that cannot run OSL gives.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import bpy

from ..precompute.errors import UserError
from ..precompute.limits import LIMITS
from . import fallback, lights
from .lights import (  # noqa: F401  (re-exported: the light sync's public names, as before it moved)
    MAX_DIRECT_LIGHTS, POINT_INTENSITY_PER_WATT, resolve_mode, sync_lights,
)
from .lights import _handler, light_params as _light_params  # noqa: F401  (re-exported for the tests)
from .nodes import MODE_PROP as _PROP, SCRIPT_NODE, group_node, script_node, set_input as _set_input  # noqa: F401
from .fallback import (  # noqa: F401  (re-exported: the group's fallback output and its nodes)
    DIRECT_IMAGE_NODE, FALLBACK_OUTPUT, KEY_DIR_NODE, KEY_HEAD_NODE, KEY_POINT_NODE, KEY_POS_NODE, KEY_RGB_NODE, KEY_SUN_NODE,
)

__all__ = [
    "apply_material",
    "set_tangent",
    "TANGENT_MODES",
    "ensure_cycles_osl",
    "sync_lights",
    "resolve_mode",
    "script_node",
    "register_handlers",
    "unregister_handlers",
    "MODES",
    "MAX_DIRECT_LIGHTS",
    "POINT_INTENSITY_PER_WATT",
    "SHADER_PATH",
    "shader_source",
]

Report = Callable[[str, str], None]

SHADER_PATH = Path(__file__).resolve().parent.parent / "osl" / "structcolor.osl"
TEXT_NAME = "structcolor.osl"
MODES = ("auto", "lobes", "direct", "hybrid")
#: Fixed Δλ of the direct path's spectral-sum reference mode (nm); 0 means the table L(s).
DIRECT_STEP_RANGE_NM = (0.5, 100.0)


def check_direct_spectral_step(step_nm: float, name: str = "direct_spectral_step") -> float:
    """``step_nm`` if it is 0 (the table) or in :data:`DIRECT_STEP_RANGE_NM`, else a UserError naming ``name``."""
    lo, hi = DIRECT_STEP_RANGE_NM
    if not (step_nm == 0.0 or lo <= step_nm <= hi):
        raise UserError(f"{name}: {step_nm:g} nm is neither 0 (the table) nor in {lo:g}..{hi:g}")
    return float(step_nm)

#: The base layer a new material starts with: a diffuse neutral under the structure (the pigment
#: light reaches through the transparent surface), mixed in at a small share, so a first render reads
#: as a surface with structural colour on it, not as black glass.  Its albedo is their product, 0.02,
#: a dark pigment (the melanin under a beetle's or a butterfly's structure is darker still); 0.9 of the
#: structural colour and the highlight is kept.
DEFAULT_BASE_COLOR = (0.2, 0.2, 0.2)
DEFAULT_BASE_ALPHA = 0.1

# Group sockets: (name, socket type, default, script input, min, max, description)
_GROUP_INPUTS = (
    ("Strength", "NodeSocketFloat", 1.0, "Diffraction", 0.0, 20.0,
     "Gain on the structural colour: 1 = the paper's normalisation (its peak just reaches the highlight of "
     "the flat surface, or as far as energy allows). Below 1 the relief is made shallower and the highlight takes "
     "back what the colour gives up (energy conserved); above 1 it brightens the colour alone, the highlight stays "
     "as at 1, so the surface reflects more than it receives (an artistic gain, not energy-conserving); 0 turns it off"),
    ("Glossy", "NodeSocketFloat", 1.0, "Glossy", 0.0, 1.0, "Weight of the glossy highlight (1 = physical)"),
    ("Base Color", "NodeSocketColor", (*DEFAULT_BASE_COLOR, 1.0), "BaseColor", None, None,
     "The base layer: a diffuse colour under the structure, the pigment light reaches through the "
     "transparent surface (default a dark neutral, so the body reads as a surface, not black glass)"),
    ("Base Alpha", "NodeSocketFloat", DEFAULT_BASE_ALPHA, "BaseAlpha", 0.0, 1.0,
     "Share of the base layer: the diffuse base takes this share of the reflection from the structural "
     "colour and the highlight (energy conserved); 0 structural colour only, 1 base colour only"),
    ("Normal", "NodeSocketVector", None, "Normal", None, None,
     "Shading normal: link a Bump or Normal Map node here (unlinked: the surface normal)"),
    ("Tangent", "NodeSocketVector", None, "Tangent", None, None,
     "Direction of the scan's X axis on the surface: the UV tangent, or around an object axis "
     "(the panel's Grating Direction)"),
    ("Lobes", "NodeSocketInt", 8, "Lobes", 0, int(LIMITS["lobes"].hi),
     "Noise vs speed under environment and bounced light: directions sampled per shading point"),
    ("Lobes Diffuse", "NodeSocketInt", 2, "LobesDiffuse", 0, int(LIMITS["lobes"].hi),
     "As Lobes (sampled directions), for light bounced off other surfaces"),
    ("Seed", "NodeSocketFloat", 0.0, "Seed", None, None, "Random seed of the sampled directions"),
    ("Model", "NodeSocketInt", 0, "Model", 0, 1, "Diffraction model the tables were built for: 0 Rayleigh–Rice (exact Fresnel), 1 paper (Kirchhoff/Stam, Schlick); to change it, rebuild (the panel's Model does)"),
    # Spatially varying structure (issue 17): link a texture or attribute to paint them.
    ("Period Scale", "NodeSocketFloat", 1.0, "PeriodScale", 0.5, 2.0,
     "Lateral scale c of the structure (period T → cT), per shading point; tables serve c up to their period_scale_max"),
    ("Orientation", "NodeSocketFloat", 0.0, "Orientation", -360.0, 360.0,
     "Turn of the grating about the normal (degrees), added to the tangent's direction"),
)
#: Shader's Model input per diffraction model name (precompute.brdf.MODELS).
MODEL_INDEX = {"rayleigh-rice": 0, "paper": 1}
#: Hidden (no value field) group inputs: they take the geometry's own vector when unlinked.
_VECTOR_INPUTS = ("Normal", "Tangent")
GROUP_NODE = "structcolor"


def _report(report: Report | None, level: str, msg: str) -> None:
    if report is not None:
        report(level, msg)


def ensure_cycles_osl(scene: bpy.types.Scene) -> None:
    """Cycles with the OSL shading system (needed before assigning a script).

    The device is left as the user set it: :func:`osl_support` says what a GPU
    device gives instead.
    """
    if hasattr(bpy.utils, "expose_bundled_modules"):
        bpy.utils.expose_bundled_modules()
    scene.render.engine = "CYCLES"
    scene.cycles.shading_system = True


#: Cycles GPU backends that cannot run OSL (Blender runs OSL on the CPU and on OptiX only).
NO_OSL_BACKENDS = ("CUDA", "HIP", "METAL", "ONEAPI")


def compute_backend() -> str:
    """Cycles' compute device type from the preferences ('NONE', 'CUDA', 'OPTIX', ...)."""
    try:
        return str(bpy.context.preferences.addons["cycles"].preferences.compute_device_type)
    except (KeyError, AttributeError):
        return "NONE"


def osl_support(scene: bpy.types.Scene) -> str | None:
    """None when this scene renders the OSL shader; else what the user gets instead, in one line."""
    engine = scene.render.engine
    if engine != "CYCLES":
        name = {"BLENDER_EEVEE": "Eevee", "BLENDER_EEVEE_NEXT": "Eevee", "BLENDER_WORKBENCH": "Workbench"}.get(engine, engine)
        return (f"{name} cannot run OSL: it shows the preview fallback (colour from the key light's table, "
                "no shadows on the colour, no environment diffraction); render in Cycles for the full shader")
    if not scene.cycles.shading_system:
        return ("Open Shading Language is off: Cycles renders the preview fallback (colour from the key light's "
                "table, no shadows on the colour, no environment diffraction); tick Render Properties ▸ "
                "Open Shading Language for the full shader")
    if scene.cycles.device == "GPU":
        backend = compute_backend()
        if backend in NO_OSL_BACKENDS:
            return (f"Cycles cannot run OSL on {backend} (CPU and OptiX only): it renders the preview fallback "
                    "(colour from the key light's table, no environment diffraction); set Render Properties ▸ "
                    "Device to CPU (or use OptiX) for the full shader")
        if backend == "OPTIX":
            return ("OptiX runs OSL without trace(): the direct lights cast no shadows onto the material "
                    "(CPU renders them)")
    return None


#: ``#include "name"`` on a line of its own (Cycles' own headers, e.g. stdcycles.h, are not in osl/).
_INCLUDE = re.compile(r'^[ \t]*#[ \t]*include[ \t]+"([^"]+)"[ \t]*(?://.*)?$', re.MULTILINE)


def shader_source(path: Path | None = None) -> str:
    """The shader text with our headers (beside ``path``, else in osl/) inlined, each once.

    Cycles compiles an Internal script with its own include path only, so our
    headers are pasted where they are included: the .blend carries one
    self-contained shader text.  Includes found in neither place (Cycles'
    ``stdcycles.h``) are kept for Cycles to resolve.  ``path`` defaults to
    :data:`SHADER_PATH`; the formula probe of the tests includes the same header.
    """
    path = SHADER_PATH if path is None else Path(path)
    done: set[Path] = set()

    def expand(p: Path) -> str:
        def sub(m: re.Match) -> str:
            inc = next((d / m[1] for d in (p.parent, SHADER_PATH.parent) if (d / m[1]).is_file()), None)
            if inc is None:
                return m[0]
            inc = inc.resolve()
            if inc in done:
                return f"/* {m[1]}: inlined above */"
            done.add(inc)
            return f"/* begin {m[1]} (inlined by addon/material.py) */\n{expand(inc)}/* end {m[1]} */"

        return _INCLUDE.sub(sub, p.read_text())

    done.add(path.resolve())
    return expand(path)


def _shader_text() -> bpy.types.Text:
    source = shader_source()
    text = bpy.data.texts.get(TEXT_NAME)
    if text is None:
        text = bpy.data.texts.new(TEXT_NAME)
    if text.as_string() != source:
        text.from_string(source)
    return text


def _read_manifest(table_dir: str) -> tuple[Path, dict]:
    """The verified manifest of a table folder (:func:`~..precompute.tables.verify_tables`)."""
    from ..precompute.tables import verify_tables

    d = Path(bpy.path.abspath(str(table_dir))).resolve()
    return d, verify_tables(d)


def _band_extent(d: Path, manifest: dict) -> tuple[float, float]:
    """BandLow/BandHigh: the manifest's ``grid.power_band_per_m`` (tables written before it: from the spectrum)."""
    band = manifest["grid"].get("power_band_per_m")
    if band is None:
        from ..precompute.spectrum import power_band_per_m
        from ..precompute.tables import read_exr

        band = power_band_per_m(read_exr(d / manifest["files"]["spectrum"]), float(manifest["grid"]["f_max_per_m"]))
    try:
        lo, hi = (float(x) for x in band)
        ok = 0.0 <= lo <= hi < float("inf")
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise UserError(f"{d / 'manifest.json'}: damaged manifest ('grid.power_band_per_m' = {band!r:.40} is invalid)")
    return lo, hi


def _ensure_interface(group: bpy.types.NodeTree) -> None:
    """The group's sockets as :data:`_GROUP_INPUTS` says; rebuilt only when they differ (keeps user links)."""
    want = [(n, t, "INPUT") for n, t, *_ in _GROUP_INPUTS] + [
        ("BSDF", "NodeSocketShader", "OUTPUT"), (FALLBACK_OUTPUT, "NodeSocketShader", "OUTPUT")]
    have = [(i.name, i.socket_type, i.in_out) for i in group.interface.items_tree if i.item_type == "SOCKET"]
    if sorted(have) == sorted(want):  # Blender lists the outputs first
        return
    group.interface.clear()
    for sname, stype, default, _target, lo, hi, desc in _GROUP_INPUTS:
        sock = group.interface.new_socket(sname, in_out="INPUT", socket_type=stype, description=desc)
        if default is not None:
            sock.default_value = default
        if lo is not None:
            sock.min_value = lo
            sock.max_value = hi
        if sname in _VECTOR_INPUTS:
            sock.hide_value = True
            if sname == "Normal" and hasattr(sock, "default_input"):
                try:
                    sock.default_input = "NORMAL"
                except TypeError:
                    pass
    group.interface.new_socket("BSDF", in_out="OUTPUT", socket_type="NodeSocketShader",
                               description="The full shader (Cycles with Open Shading Language)")
    group.interface.new_socket(FALLBACK_OUTPUT, in_out="OUTPUT", socket_type="NodeSocketShader",
                               description="Preview without OSL (Eevee, Material Preview): the key light's colour "
                               "from the direct table, plus the glossy highlight")


def _build_group(name: str, report: Report | None) -> bpy.types.NodeTree:
    group = bpy.data.node_groups.get(name)
    if group is None or group.bl_idname != "ShaderNodeTree":
        group = bpy.data.node_groups.new(name, "ShaderNodeTree")
    group.nodes.clear()
    _ensure_interface(group)
    gin = group.nodes.new("NodeGroupInput")
    gin.location = (-400, 0)
    gout = group.nodes.new("NodeGroupOutput")
    gout.location = (400, 0)
    sn = group.nodes.new("ShaderNodeScript")
    sn.name = SCRIPT_NODE
    sn.label = "structcolor (OSL)"
    sn.mode = "INTERNAL"
    sn.script = _shader_text()
    from cycles import osl as cycles_osl

    errors: list[str] = []

    def _rep(kind: object, msg: str) -> None:
        if "ERROR" in str(kind):
            errors.append(msg)
        _report(report, "ERROR" if "ERROR" in str(kind) else "INFO", msg)

    cycles_osl.update_script_node(sn, _rep)
    if "BSDF" not in sn.outputs:
        raise RuntimeError("structcolor.osl did not compile: " + ("; ".join(errors) or "no sockets (oslquery missing?)"))
    for sname, _stype, _default, target, *_ in _GROUP_INPUTS:
        group.links.new(gin.outputs[sname], sn.inputs[target])
    group.links.new(sn.outputs["BSDF"], gout.inputs["BSDF"])
    fallback.build(group, gin, gout)
    return group


#: Where the grating's X axis comes from: the UV map's tangent, or around an object axis.
TANGENT_MODES = ("uv", "x", "y", "z")
UV_TANGENT_NODE = "structcolor tangent"
AXIS_NODE = "structcolor axis"
AXIS_TANGENT_NODE = "structcolor axis tangent"
_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def check_tangent(mode: str) -> str:
    """``mode`` if it is one of :data:`TANGENT_MODES`, else a UserError naming ``tangent``."""
    if mode not in TANGENT_MODES:
        raise UserError(f"tangent: '{mode}' is not one of {', '.join(TANGENT_MODES)}")
    return mode


def set_tangent(mat: bpy.types.Material, mode: str) -> None:
    """Wire the group's Tangent input from the UV map (``uv``) or around the object's ``x``/``y``/``z`` axis.

    Around an axis a the tangent is ``a × N`` (a in world space, N the shading normal): the grating's
    X axis runs along the circles about a, so a sphere or a tube needs no careful UVs (at the poles,
    where a ∥ N, the shader falls back to the surface's own parametric direction).  Both shading
    paths and the fallback read the one Tangent input.
    """
    check_tangent(mode)
    nt = mat.node_tree
    gnode = nt.nodes.get(GROUP_NODE)
    if gnode is None:
        return
    if mode == "uv":
        src = nt.nodes.get(UV_TANGENT_NODE)
        if src is None:
            src = nt.nodes.new("ShaderNodeTangent")
            src.name = UV_TANGENT_NODE
            src.direction_type = "UV_MAP"
            src.location = (-300, 0)
        out = src.outputs["Tangent"]
    else:
        axis = nt.nodes.get(AXIS_NODE)
        if axis is None:
            axis = nt.nodes.new("ShaderNodeVectorTransform")
            axis.name = axis.label = AXIS_NODE
            axis.vector_type = "VECTOR"
            axis.convert_from = "OBJECT"
            axis.convert_to = "WORLD"
            axis.location = (-500, -200)
        axis.inputs["Vector"].default_value = _AXES[mode]
        cross = nt.nodes.get(AXIS_TANGENT_NODE)
        if cross is None:
            geo = nt.nodes.new("ShaderNodeNewGeometry")
            geo.location = (-500, -350)
            cross = nt.nodes.new("ShaderNodeVectorMath")
            cross.name = cross.label = AXIS_TANGENT_NODE
            cross.operation = "CROSS_PRODUCT"
            cross.location = (-300, -250)
            nt.links.new(axis.outputs["Vector"], cross.inputs[0])
            nt.links.new(geo.outputs["Normal"], cross.inputs[1])
        out = cross.outputs["Vector"]
    sock = gnode.inputs["Tangent"]
    if not (sock.is_linked and sock.links[0].from_socket == out):
        nt.links.new(out, sock)
    mat["structcolor_tangent"] = mode


def apply_material(
    obj: bpy.types.Object,
    table_dir: str,
    *,
    name: str = "structcolor",
    lobes: int = 8,
    lobes_diffuse: int = 2,
    mode: str = "auto",
    base_color: tuple[float, float, float] | None = None,
    base_alpha: float | None = None,
    direct_spectral_step: float = 0.0,
    strength: float | None = None,
    slot: int | None = None,
    setup_render: bool = True,
    report: Report | None = None,
    model: str | None = None,
    units: str | None = None,
    period_scale: float = 1.0,
    orientation_deg: float = 0.0,
    period_scale_range: tuple[float, float] | None = None,
    sync: bool = True,
    tangent: str | None = None,
) -> bpy.types.Material:
    """Give ``obj`` the structcolor material for the tables in ``table_dir``.

    ``direct_spectral_step`` (nm): 0 makes the direct path read the table L(s);
    0.5–100 makes it sum the spectrum at that fixed Δλ instead (the paper's
    pixel shader: a reference mode, slower).  ``strength`` sets the node's
    Strength (the diffraction gain; None keeps it); ``base_color`` and ``base_alpha`` the base
    layer's (None keeps the node's: :data:`DEFAULT_BASE_COLOR`, :data:`DEFAULT_BASE_ALPHA` on a new material).  The material goes into
    material slot ``slot`` (default: the active slot; a new slot when the
    object has none).  ``setup_render`` switches the scene to Cycles + OSL
    (never the device).  ``model`` (``rayleigh-rice`` | ``paper``) must be
    the one the tables were built for (their L(s) carries its λ-weight and
    their relative scale its rule; another raises :class:`UserError` naming the
    rebuild); ``units`` (``physical`` | ``relative``) overrides what the
    manifest records (L(s), written in the manifest's units, is rescaled).
    ``period_scale`` and ``orientation_deg`` are the Period Scale and
    Orientation sockets' values (link a texture to them to vary them);
    ``period_scale_range`` is the range a linked Period Scale will take: the
    glossy-only judgement (no visible λ can diffract) holds over all of it
    (default: ``period_scale`` alone).  The shader also skips unreachable
    lobes per shading point at its own scale.  ``sync`` hands the scene's
    lights to the material now (:func:`.lights.sync_lights`); a caller that
    renders next and syncs there passes False.  ``tangent``: the grating's X
    axis from the UV map (``uv``) or around the object's ``x``, ``y`` or
    ``z`` axis (:func:`set_tangent`; no UV map needed); None keeps the
    material's choice (a new material: ``uv``).

    Re-applying with the same ``name`` updates the material and its node group
    in place (no ``.001`` copies).  Raises :class:`UserError` for a mesh
    without UV map, a bad table folder or a bad option.
    """
    if mode not in MODES:
        raise UserError(f"mode: '{mode}' is not one of {', '.join(MODES)}")
    most = int(LIMITS["lobes"].hi)
    if not (0 <= int(lobes) <= most and 0 <= int(lobes_diffuse) <= most):
        raise UserError(f"lobes: {lobes}/{lobes_diffuse} outside 0..{most} (Cycles keeps at most 64 closures)")
    direct_spectral_step = check_direct_spectral_step(direct_spectral_step)
    if obj is None or obj.type != "MESH":
        raise UserError(f"{getattr(obj, 'name', obj)}: not a mesh object")
    if tangent is not None:
        check_tangent(tangent)
    uv = obj.data.uv_layers.active
    existing = bpy.data.materials.get(name)
    chosen = tangent or (existing.get("structcolor_tangent", "uv") if existing is not None else "uv")
    if uv is None and chosen == "uv":
        raise UserError(f"{obj.name}: mesh has no UV map; add one (UV > Unwrap) so the grating has a direction, "
                        "or set the tangent around an object axis (tangent='z')")
    d, manifest = _read_manifest(table_dir)
    scene = bpy.context.scene
    if hasattr(bpy.utils, "expose_bundled_modules"):
        bpy.utils.expose_bundled_modules()
    if setup_render:
        ensure_cycles_osl(scene)

    engine = scene.render.engine
    scene.render.engine = "CYCLES"  # the script node compiles only under Cycles
    try:
        group = _build_group(f"{name} shader", report)
    finally:
        if not setup_render:
            scene.render.engine = engine
    sn = group.nodes[SCRIPT_NODE]
    files = manifest["files"]
    _set_input(sn, "AliasTable", str(d / files["alias"]))
    _set_input(sn, "RgbWeights", str(d / files["rgb_weights"]))
    _set_input(sn, "DirectTable", str(d / files["direct"]))
    _set_input(sn, "SpectrumTable", str(d / files["spectrum"]))
    _set_input(sn, "DirectSpectralStep", direct_spectral_step)
    grid = manifest["grid"]
    norm = manifest["normalisation"]
    sh = manifest["shading"]
    _set_input(sn, "FMax", grid["f_max_per_m"])
    _set_input(sn, "Resolution", grid["resolution"])
    _set_input(sn, "DirectResolution", manifest["direct"]["resolution"])
    _set_input(sn, "DirectSMax", manifest["direct"]["s_max"])
    levels = manifest["direct"]["blur_levels"]
    _set_input(sn, "DirectLevels", len(levels))
    _set_input(sn, "DirectLevelMin", levels[0])
    _set_input(sn, "ScatterBlur", manifest["shading"]["scatter_blur_s"])
    if model is not None and model not in MODEL_INDEX:
        raise UserError(f"model: '{model}' is not one of {', '.join(MODEL_INDEX)}")
    if units is not None and units not in norm["psd_scale_m4"]:
        raise UserError(f"units: '{units}' is not one of {', '.join(norm['psd_scale_m4'])}")
    used = norm.get("units_used", "relative")
    scale = norm["psd_scale_m4"][units or used]
    _set_input(sn, "PsdScale", scale)
    written = norm["psd_scale_m4"][manifest["direct"].get("units", used)]
    _set_input(sn, "DirectScale", scale / written if written > 0 else 0.0)
    _set_input(sn, "SpectrumSum", norm["spectrum_sum"])
    f_lo, f_hi = _band_extent(d, manifest)
    _set_input(sn, "BandLow", f_lo)
    _set_input(sn, "BandHigh", f_hi)
    _set_input(sn, "MediumIOR", sh["n1"])
    _set_input(sn, "MaterialIOR", sh["n2"])
    _set_input(sn, "GlossyRoughness", sh["glossy_alpha"])
    _set_input(sn, "LobeRoughness", sh.get("lobe_alpha", sh["glossy_alpha"]))
    built = sh.get("model", "rayleigh-rice")
    if model is not None and model != built:
        # L(s) carries the build model's λ-weight and the relative scale its rule: shading the
        # tables with another model would give two different materials on the two light paths.
        raise UserError(f"model: the tables in {d} were built for the '{built}' model; rebuild them with "
                        f"--model {model} (structcolor build ... --model {model}) to shade with '{model}'")
    model_index = MODEL_INDEX[built]

    # The Eevee fallback's highlight loses what the diffraction scatters, at normal view (brdf.specular_loss_rgb).
    from ..precompute.brdf import specular_loss_rgb

    sigma2 = scale * norm["spectrum_sum"] * (2.0 * grid["f_max_per_m"] / grid["resolution"]) ** 2
    if model_index != MODEL_INDEX["rayleigh-rice"] or manifest.get("diffraction_visible", True) is False:
        sigma2 = 0.0
    keep_rgb = tuple(float(x) for x in specular_loss_rgb(sigma2, (0.0, 0.0, 1.0), (0.0, 0.0, 1.0), float(sh["n1"])))
    fallback.set_tables(group, d / files["direct"], sh, manifest["direct"]["s_max"], specular_keep=keep_rgb,
                        levels=tuple(manifest["direct"]["blur_levels"]), resolution=manifest["direct"]["resolution"])

    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    nt = mat.node_tree  # Blender 5: every material has a node tree (use_nodes is deprecated)
    gnode = nt.nodes.get(GROUP_NODE)
    if gnode is None or gnode.type != "GROUP":
        # A new material (or not ours): our nodes only.  Re-applying keeps the tree, so the
        # user's links into the group (a bump map, a base colour texture) survive.
        nt.nodes.clear()
        out = nt.nodes.new("ShaderNodeOutputMaterial")
        out.name = CYCLES_OUTPUT
        out.target = "CYCLES"
        out.location = (300, 100)
        out_e = nt.nodes.new("ShaderNodeOutputMaterial")
        out_e.name = "Output (Eevee)"
        out_e.target = "EEVEE"
        out_e.location = (300, -100)
        gnode = nt.nodes.new("ShaderNodeGroup")
        gnode.name = GROUP_NODE
        gnode.node_tree = group
        gnode.label = "Structural Colour"
        nt.links.new(gnode.outputs["BSDF"], out.inputs["Surface"])
        nt.links.new(gnode.outputs[FALLBACK_OUTPUT], out_e.inputs["Surface"])
    else:
        gnode.node_tree = group
    set_tangent(mat, chosen)
    tan = nt.nodes.get(UV_TANGENT_NODE)
    if tan is not None and uv is not None and tan.uv_map != uv.name:
        tan.uv_map = uv.name
    gnode.inputs["Lobes"].default_value = int(lobes)
    gnode.inputs["Lobes Diffuse"].default_value = int(lobes_diffuse)
    if base_color is not None:
        c = tuple(base_color)[:3]
        gnode.inputs["Base Color"].default_value = (*c, 1.0)
    if base_alpha is not None:
        gnode.inputs["Base Alpha"].default_value = float(base_alpha)
    gnode.inputs["Model"].default_value = model_index
    if strength is not None:
        gnode.inputs["Strength"].default_value = float(strength)
    from ..precompute.brdf import check_period_scale
    from ..precompute.tables import reach_over_scales

    gnode.inputs["Period Scale"].default_value = check_period_scale(period_scale)
    gnode.inputs["Orientation"].default_value = float(orientation_deg)
    scale_range = (period_scale, period_scale) if period_scale_range is None else tuple(period_scale_range)
    c_max_tables = float(manifest["direct"]["s_max"]) / 2.0  # verified by load: 2 × the largest scale served
    if max(scale_range) > c_max_tables + 1e-9:
        _report(report, "WARNING", f"period scale up to {max(scale_range):g} but the tables serve up to {c_max_tables:g}: "
                                   f"rebuild with period_scale_max ≥ {max(scale_range):g}, or the longest periods lose colour")
    visible = manifest.get("diffraction_visible", True)
    if "medium" in manifest and scale_range != (1.0, 1.0):
        visible = bool(reach_over_scales(manifest["medium"], float(sh["n1"]), scale_range)["diffraction_visible"])
    if not visible:
        gnode.inputs["Strength"].default_value = 0.0
        n1 = sh["n1"]
        band = manifest.get("band", {}).get("band_m", [float("nan")] * 2)
        _report(
            report,
            "WARNING",
            f"no visible wavelength diffracts into the hemisphere (periods {band[0] * 1e9:.0f}-{band[1] * 1e9:.0f} nm "
            f"in n1 = {n1:g}: first order needs λ < 2·n1·T); glossy only",
        )
    mat.cycles.emission_sampling = "NONE"
    mat[_PROP] = mode
    mat["structcolor_tables"] = str(d)
    from .portable import on_apply  # the tables travel with the .blend (issue 7)

    on_apply(mat, d, manifest)
    if slot is None:
        slot = obj.active_material_index
    if obj.material_slots and 0 <= slot < len(obj.material_slots):
        obj.material_slots[slot].material = mat  # the active slot, object- or data-linked
    else:
        obj.data.materials.append(mat)
        obj.active_material_index = len(obj.material_slots) - 1
    warn = osl_support(scene)
    if warn:
        _report(report, "WARNING", warn)
    sync_surface(scene)
    if sync:
        lights.sync_lights(scene, report=report)
    return mat


CYCLES_OUTPUT = "Output (Cycles)"


def cycles_runs_osl(scene: bpy.types.Scene) -> bool:
    """Whether Cycles would run OSL for ``scene``: the setting on, and a device that runs it (CPU, OptiX)."""
    if not scene.cycles.shading_system:
        return False
    return not (scene.cycles.device == "GPU" and compute_backend() in NO_OSL_BACKENDS)


def _scene_materials(scene: bpy.types.Scene) -> list[bpy.types.Material]:
    seen: dict[str, bpy.types.Material] = {}
    for ob in scene.objects:
        for slot in getattr(ob, "material_slots", ()):
            m = slot.material
            if m is not None and _PROP in m.keys() and m.node_tree is not None:
                seen.setdefault(m.name, m)
    return list(seen.values())


def sync_surface(scene: bpy.types.Scene) -> int:
    """Wire each structcolor material's Cycles output to the shader, or to the node fallback without OSL.

    Cycles without OSL (the setting off, or a GPU backend that cannot run it) gives the script node no
    closure, so the material's surface would render black; the group's second output, the plain-node
    fallback (``fallback.py``), renders there instead, and the OSL shader again once OSL is on.  Only
    links that differ are changed (a depsgraph handler calls this on every update).  Returns how many
    materials were rewired.
    """
    if scene is None or scene.render.engine != "CYCLES":
        return 0
    want = GROUP_OUTPUT_OSL if cycles_runs_osl(scene) else FALLBACK_OUTPUT
    changed = 0
    for mat in _scene_materials(scene):
        nt = mat.node_tree
        gnode, out = nt.nodes.get(GROUP_NODE), nt.nodes.get(CYCLES_OUTPUT)
        if gnode is None or out is None or want not in gnode.outputs:
            continue
        sock = out.inputs["Surface"]
        src = gnode.outputs[want]
        if not sock.is_linked or sock.links[0].from_socket == src:
            continue
        if sock.links[0].from_node != gnode:
            continue  # the user wired something else into the output (or nothing): theirs
        nt.links.new(src, sock)
        changed += 1
    return changed


#: The group's OSL output (the full shader).
GROUP_OUTPUT_OSL = "BSDF"


def render_warning(scene: bpy.types.Scene) -> str | None:
    """The line a render prints when the scene's structcolor materials cannot run as OSL (None if they can)."""
    used = any(_PROP in s.material.keys() for ob in scene.objects for s in getattr(ob, "material_slots", ())
               if s.material is not None)
    msg = osl_support(scene) if used else None
    return f"structcolor: warning: {msg}" if msg else None


@bpy.app.handlers.persistent
def _render_init(scene: bpy.types.Scene, *_args: object) -> None:
    sync_surface(scene)
    msg = render_warning(scene)
    if msg:
        import sys

        print(msg, file=sys.stderr, flush=True)


_in_surface_sync = False


@bpy.app.handlers.persistent
def _surface_handler(scene: bpy.types.Scene | None = None, *_args: object) -> None:
    """Follow the OSL setting and the device as the user changes them (viewport renders included)."""
    global _in_surface_sync
    if _in_surface_sync:
        return
    _in_surface_sync = True
    try:
        scene = scene if isinstance(scene, bpy.types.Scene) else getattr(bpy.context, "scene", None)
        sync_surface(scene)
    finally:
        _in_surface_sync = False


_SURFACE_HANDLERS = ("depsgraph_update_post", "load_post")
#: Owner of the message-bus subscriptions: ticking Open Shading Language or changing the device in the
#: UI tags no depsgraph update (measured on bpy 5.3), so the viewport would keep the old surface.
_MSGBUS_OWNER = object()


def _subscribe_osl_settings() -> None:
    settings = getattr(bpy.types, "CyclesRenderSettings", None)
    if settings is None:
        return
    bpy.msgbus.clear_by_owner(_MSGBUS_OWNER)
    for prop in ("shading_system", "device"):
        bpy.msgbus.subscribe_rna(key=(settings, prop), owner=_MSGBUS_OWNER, args=(), notify=_surface_handler)


@bpy.app.handlers.persistent
def _load_post(*_args: object) -> None:
    _subscribe_osl_settings()  # a file load clears the message bus


def register_handlers() -> None:
    """Keep the shader's light parameters in sync (:func:`.lights.register_handlers`); warn at render time;
    wire the surface to the node fallback while Cycles cannot run OSL (:func:`sync_surface`)."""
    lights.register_handlers()
    if _render_init not in bpy.app.handlers.render_init:
        bpy.app.handlers.render_init.append(_render_init)
    for name in _SURFACE_HANDLERS:
        lst = getattr(bpy.app.handlers, name)
        if _surface_handler not in lst:
            lst.append(_surface_handler)
    if _load_post not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.append(_load_post)
    _subscribe_osl_settings()


def unregister_handlers() -> None:
    """Undo :func:`register_handlers`."""
    lights.unregister_handlers()
    while _render_init in bpy.app.handlers.render_init:
        bpy.app.handlers.render_init.remove(_render_init)
    for name in _SURFACE_HANDLERS:
        lst = getattr(bpy.app.handlers, name)
        while _surface_handler in lst:
            lst.remove(_surface_handler)
    while _load_post in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_load_post)
    bpy.msgbus.clear_by_owner(_MSGBUS_OWNER)
