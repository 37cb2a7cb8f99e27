# SPDX-License-Identifier: GPL-3.0-or-later
"""The preview fallback: structural colour without OSL (Eevee, Material Preview, Cycles on GPUs without OSL).

Lives in the same node group as the OSL shader, on its second output
(:data:`FALLBACK_OUTPUT`, wired to the material's Eevee output).  Plain
shader nodes evaluate the direct path's formula for one key light, the
direct table L(s) read by an Image Texture node::

    Strength · g(ωi, ωo) cos θi · L(s) · E      as emission, s = (ωi + ωo)_xy

(g of the node's Model: Rayleigh–Rice 4 cos θi cos θo Q, or the paper's
F_Schlick(θh) q⁴ / (4 cos θi cos θo)) plus a Principled BSDF for the highlight and the base colour.
:func:`sync_key` writes the scene's key light (the brightest sun/point/spot/area
light, an area light as a point, :func:`.lights.key_light`, or a headlight at the viewer when there is none) into the nodes named
``sc_key_*``; :func:`sync_image` keeps the texture on the table the shader
reads.  No shadows on the colour, one light, no environment diffraction:
``bench/eevee_fallback.py`` measures how close it comes (README).
"""

from __future__ import annotations

import math
from pathlib import Path

import bpy

__all__ = ["build", "set_tables", "sync_key", "sync_image", "FALLBACK_OUTPUT", "DIRECT_IMAGE_NODE",
           "KEY_DIR_NODE", "KEY_POS_NODE", "KEY_RGB_NODE", "KEY_SUN_NODE", "KEY_POINT_NODE", "KEY_HEAD_NODE"]

#: Nodes the light sync writes the key light into.
KEY_DIR_NODE = "sc_key_direction"
KEY_POS_NODE = "sc_key_position"
KEY_RGB_NODE = "sc_key_rgb"
KEY_SUN_NODE = "sc_key_is_sun"
KEY_POINT_NODE = "sc_key_is_point"
KEY_HEAD_NODE = "sc_key_is_headlight"
DIRECT_IMAGE_NODE = "sc_direct_table"
#: What the highlight loses at Strength 1 per channel (1 − brdf.specular_loss_rgb at normal view).
LOSS_NODE = "sc_loss"
FALLBACK_OUTPUT = "Eevee"


class _Nodes:
    """Small helper to wire math nodes: ``op(kind, operation, *inputs)`` returns the output socket."""

    def __init__(self, tree: bpy.types.NodeTree) -> None:
        self.tree = tree
        self.x = -200

    def _feed(self, node: bpy.types.Node, index: int, src: object) -> None:
        sock = node.inputs[index]
        if isinstance(src, bpy.types.NodeSocket):
            self.tree.links.new(src, sock)
        elif src is not None:
            sock.default_value = src

    def new(self, idname: str, name: str | None = None, **props: object) -> bpy.types.Node:
        node = self.tree.nodes.new(idname)
        if name:
            node.name = node.label = name
        for k, v in props.items():
            setattr(node, k, v)
        node.location = (self.x, -600)
        self.x += 40
        return node

    def math(self, operation: str, a: object, b: object = None, c: object = None) -> bpy.types.NodeSocket:
        node = self.new("ShaderNodeMath", operation=operation)
        for i, src in enumerate((a, b, c)):
            self._feed(node, i, src)
        return node.outputs[0]

    def vec(self, operation: str, a: object, b: object = None, scale: object = None) -> bpy.types.NodeSocket:
        node = self.new("ShaderNodeVectorMath", operation=operation)
        self._feed(node, 0, a)
        self._feed(node, 1, b)
        if scale is not None:
            self._feed(node, 3, scale)
        out = "Value" if operation in ("DOT_PRODUCT", "LENGTH", "DISTANCE") else "Vector"
        return node.outputs[out]

    def combine(self, x: object, y: object, z: object, name: str | None = None) -> bpy.types.NodeSocket:
        node = self.new("ShaderNodeCombineXYZ", name)
        for i, src in enumerate((x, y, z)):
            self._feed(node, i, src)
        return node.outputs[0]

    def value(self, name: str, v: float) -> bpy.types.NodeSocket:
        node = self.new("ShaderNodeValue", name)
        node.outputs[0].default_value = v
        return node.outputs[0]


def build(group: bpy.types.NodeTree, gin: bpy.types.Node, gout: bpy.types.Node) -> None:
    """The Eevee / Material Preview path, from plain nodes (no OSL).

    The direct path's formula for one key light, the table L(s) read by an
    Image Texture node: ``Strength · g cos θi · L(s) · E`` as emission
    (``s = (ωi + ωo)_xy`` in the tangent frame, g of the Model input), plus a
    Principled BSDF for the highlight and the base colour.  The light sync
    writes the key light into the nodes named ``sc_key_*``.
    """
    m = _Nodes(group)
    geo = m.new("ShaderNodeNewGeometry")
    # Normal: the group input (a bump map), or the geometry's when unlinked (zero vector).
    n_in = gin.outputs["Normal"]
    use_in = m.math("GREATER_THAN", m.vec("LENGTH", n_in), 0.5)
    n = m.vec("NORMALIZE", m.vec("ADD", m.vec("SCALE", n_in, scale=use_in),
                                 m.vec("SCALE", geo.outputs["Normal"], scale=m.math("SUBTRACT", 1.0, use_in))))
    tan = gin.outputs["Tangent"]
    t0 = m.vec("NORMALIZE", m.vec("SUBTRACT", tan, m.vec("SCALE", n, scale=m.vec("DOT_PRODUCT", tan, n))))
    # Orientation ψ turns the grating axis towards the bitangent (the shader's, issue 17).
    psi = m.math("RADIANS", gin.outputs["Orientation"])
    t = m.vec("ADD", m.vec("SCALE", t0, scale=m.math("COSINE", psi)),
              m.vec("SCALE", m.vec("CROSS_PRODUCT", n, t0), scale=m.math("SINE", psi)))
    b = m.vec("CROSS_PRODUCT", n, t)
    wo = geo.outputs["Incoming"]
    # Key light: a sun (direction), a point (position, 1/d²) or, with no such light, a
    # headlight at the viewer (Material Preview's studio light cannot be read).
    key_dir = m.combine(0.0, 0.0, 1.0, KEY_DIR_NODE)
    key_pos = m.combine(0.0, 0.0, 0.0, KEY_POS_NODE)
    key_rgb = m.combine(1.0, 1.0, 1.0, KEY_RGB_NODE)
    is_sun = m.value(KEY_SUN_NODE, 0.0)
    is_point = m.value(KEY_POINT_NODE, 0.0)
    is_head = m.value(KEY_HEAD_NODE, 1.0)
    d = m.vec("SUBTRACT", key_pos, geo.outputs["Position"])
    d2 = m.vec("DOT_PRODUCT", d, d)
    l_dir = m.vec("NORMALIZE", m.vec("ADD", m.vec("ADD", m.vec("SCALE", key_dir, scale=is_sun),
                                                     m.vec("SCALE", d, scale=is_point)),
                                     m.vec("SCALE", geo.outputs["Incoming"], scale=is_head)))
    atten = m.math("ADD", m.math("ADD", is_sun, is_head), m.math("DIVIDE", is_point, m.math("MAXIMUM", d2, 1e-8)))
    h = m.vec("ADD", l_dir, wo)
    # Period Scale c (issue 17): the structure scaled by c reads c² L(c s).
    c_scale = m.math("MAXIMUM", gin.outputs["Period Scale"], 1e-3)
    sx = m.math("MULTIPLY", m.vec("DOT_PRODUCT", h, t), c_scale)
    sy = m.math("MULTIPLY", m.vec("DOT_PRODUCT", h, b), c_scale)
    q2 = m.vec("DOT_PRODUCT", h, h)
    # Texture coordinates of the table over s ∈ [−s_max, s_max]² (tables.build_direct_table: rows
    # along s_y; EXR row 0 at v = 1); sc_s_inv = 1/(2 s_max), set from the manifest.
    s_inv = m.value("sc_s_inv", 0.25)
    # The table's blur levels are stacked along its rows (hemisphere_blur.blur_levels_table): read
    # the level nearest the period scale, k = round(2 log2(c / c_0)) clamped, at
    # v = (v_level + K − k − 1)/K, v_level kept half a texel inside the level (no bleeding into
    # the next); the OSL shader blends the two levels about c.
    n_levels = m.value("sc_levels", 1.0)
    level_min = m.value("sc_level_min", 1.0)
    half_texel = m.value("sc_half_texel", 0.5 / 256)
    k = m.math("ROUND", m.math("MULTIPLY", m.math("LOGARITHM", m.math("DIVIDE", c_scale, level_min), 2.0), 2.0))
    k = m.math("MINIMUM", m.math("MAXIMUM", k, 0.0), m.math("SUBTRACT", n_levels, 1.0))
    v_level = m.math("MINIMUM", m.math("MAXIMUM", m.math("MULTIPLY_ADD", sy, m.math("MULTIPLY", s_inv, -1.0), 0.5),
                                       half_texel), m.math("SUBTRACT", 1.0, half_texel))
    v_img = m.math("DIVIDE", m.math("SUBTRACT", m.math("ADD", v_level, n_levels), m.math("ADD", k, 1.0)), n_levels)
    uv = m.combine(m.math("MULTIPLY_ADD", sx, s_inv, 0.5), v_img, 0.0)
    # 0 beyond the table's disk |c s| ≤ s_max (EXTEND would repeat its edge).
    inside = m.math("LESS_THAN", m.math("MULTIPLY", m.math("MULTIPLY_ADD", sx, sx, m.math("MULTIPLY", sy, sy)),
                                        m.math("MULTIPLY", s_inv, s_inv)), 0.25 + 1e-6)
    img = m.new("ShaderNodeTexImage", DIRECT_IMAGE_NODE, interpolation="Linear", extension="EXTEND")
    group.links.new(uv, img.inputs["Vector"])
    cos_i = m.vec("DOT_PRODUCT", n, l_dir)
    cos_o = m.vec("DOT_PRODUCT", n, wo)
    lit = m.math("MULTIPLY", m.math("GREATER_THAN", cos_i, 0.0), m.math("GREATER_THAN", cos_o, 0.0))
    r0 = m.value("sc_r0", 0.0063)
    one_m = m.math("SUBTRACT", 1.0, m.math("MULTIPLY", m.math("SQRT", q2), 0.5))
    fres = m.math("MULTIPLY_ADD", m.math("SUBTRACT", 1.0, r0), m.math("POWER", m.math("MAXIMUM", one_m, 0.0), 5.0), r0)
    keep = m.math("SUBTRACT", 1.0, gin.outputs["Base Alpha"])
    gain = m.math("MULTIPLY", gin.outputs["Strength"], keep)
    # Paper model (Model = 1): g cos θi = F_Schlick(θh) q⁴ / (4 cos θo).
    geom_paper = m.math("MULTIPLY", fres, m.math("DIVIDE", m.math("MULTIPLY", q2, q2),
                                                 m.math("MULTIPLY", m.math("MAXIMUM", cos_o, 1e-4), 4.0)))
    # Rayleigh–Rice (Model = 0, brdf.rayleigh_rice_q): g cos θi = 4 cos²θi cos θo Q, ε = (n2/n1)² ≥ 1
    # (the square roots clamped at 0 for n2 < n1, an approximation of the preview).
    eps = m.value("sc_eps", 1.3757)
    e1 = m.math("SUBTRACT", eps, 1.0)
    ci = m.math("MAXIMUM", cos_i, 0.0)
    co = m.math("MAXIMUM", cos_o, 0.0)
    bi = m.math("SQRT", m.math("MAXIMUM", m.math("MULTIPLY_ADD", ci, ci, e1), 0.0))
    bo = m.math("SQRT", m.math("MAXIMUM", m.math("MULTIPLY_ADD", co, co, e1), 0.0))
    c = m.math("SUBTRACT", m.math("MULTIPLY", ci, co), m.vec("DOT_PRODUCT", l_dir, wo))  # sin θi sin θo cos φ
    ss = m.math("SQRT", m.math("MAXIMUM", m.math("MULTIPLY", m.math("SUBTRACT", 1.0, m.math("MULTIPLY", ci, ci)),
                                                  m.math("SUBTRACT", 1.0, m.math("MULTIPLY", co, co))), 1e-12))
    cp = m.math("MINIMUM", m.math("MAXIMUM", m.math("DIVIDE", c, ss), -1.0), 1.0)
    cp2 = m.math("MULTIPLY", cp, cp)
    sp2 = m.math("SUBTRACT", 1.0, cp2)
    dsi = m.math("POWER", m.math("ADD", ci, bi), 2.0)
    dso = m.math("POWER", m.math("ADD", co, bo), 2.0)
    dpi = m.math("POWER", m.math("MULTIPLY_ADD", eps, ci, bi), 2.0)
    dpo = m.math("POWER", m.math("MULTIPLY_ADD", eps, co, bo), 2.0)
    q_ss = m.math("DIVIDE", cp2, m.math("MAXIMUM", m.math("MULTIPLY", dsi, dso), 1e-12))
    q_sp = m.math("DIVIDE", m.math("MULTIPLY", m.math("MULTIPLY", bo, bo), sp2), m.math("MAXIMUM", m.math("MULTIPLY", dsi, dpo), 1e-12))
    q_ps = m.math("DIVIDE", m.math("MULTIPLY", m.math("MULTIPLY", bi, bi), sp2), m.math("MAXIMUM", m.math("MULTIPLY", dpi, dso), 1e-12))
    pp = m.math("SUBTRACT", m.math("MULTIPLY", m.math("MULTIPLY", bo, bi), cp), m.math("MULTIPLY", eps, ss))
    q_pp = m.math("DIVIDE", m.math("MULTIPLY", pp, pp), m.math("MAXIMUM", m.math("MULTIPLY", dpi, dpo), 1e-12))
    q = m.math("MULTIPLY", m.math("MULTIPLY", e1, e1),
               m.math("MULTIPLY", m.math("ADD", m.math("ADD", q_ss, q_sp), m.math("ADD", q_ps, q_pp)), 0.5))
    geom_rr = m.math("MULTIPLY", m.math("MULTIPLY", m.math("MULTIPLY", ci, ci), m.math("MULTIPLY", co, 4.0)), q)
    model = m.math("MINIMUM", m.math("MAXIMUM", gin.outputs["Model"], 0.0), 1.0)
    geom = m.math("MULTIPLY_ADD", model, m.math("SUBTRACT", geom_paper, geom_rr), geom_rr)
    scalar = m.math("MULTIPLY", m.math("MULTIPLY", geom, m.math("MULTIPLY", lit, atten)), gain)
    scalar = m.math("MULTIPLY", scalar, m.math("MULTIPLY", inside, m.math("MULTIPLY", c_scale, c_scale)))
    rgb = m.vec("MULTIPLY", m.vec("SCALE", img.outputs["Color"], scale=scalar), key_rgb)
    emit = m.new("ShaderNodeEmission")
    group.links.new(rgb, emit.inputs["Color"])
    emit.inputs["Strength"].default_value = 1.0
    bsdf = m.new("ShaderNodeBsdfPrincipled", "sc_principled")
    group.links.new(m.vec("SCALE", gin.outputs["Base Color"], scale=gin.outputs["Base Alpha"]), bsdf.inputs["Base Color"])
    group.links.new(m.math("MULTIPLY", m.math("MULTIPLY", gin.outputs["Glossy"], keep), 0.5),
                    bsdf.inputs["Specular IOR Level"])
    group.links.new(n, bsdf.inputs["Normal"])
    # The highlight's tint: what it keeps of the specular reflection, 1 − min(Strength, 1) × its scatter
    # loss at Strength 1 (sc_loss, set from the manifest): a Strength above 1 brightens the colour only.
    loss = m.combine(0.0, 0.0, 0.0, LOSS_NODE)
    share = m.math("MINIMUM", m.math("MAXIMUM", gin.outputs["Strength"], 0.0), 1.0)
    group.links.new(m.vec("SUBTRACT", (1.0, 1.0, 1.0), m.vec("SCALE", loss, scale=share)), bsdf.inputs["Specular Tint"])
    add = m.new("ShaderNodeAddShader")
    group.links.new(emit.outputs[0], add.inputs[0])
    group.links.new(bsdf.outputs[0], add.inputs[1])
    group.links.new(add.outputs[0], gout.inputs[FALLBACK_OUTPUT])


def set_tables(group: bpy.types.NodeTree, direct_path: Path, sh: dict, s_max: float = 2.0,
               specular_keep: tuple[float, float, float] = (1.0, 1.0, 1.0), levels: tuple[float, ...] = (1.0,),
               resolution: int = 256) -> None:
    """Point the fallback's Image Texture at the direct table (over |s| ≤ ``s_max``); copy the optics constants.

    ``levels``: the period scales of the table's blur levels (the manifest's ``direct.blur_levels``,
    stacked along its rows, ``resolution`` rows each).

    ``specular_keep``: the highlight's tint at Strength 1, what it keeps of the specular reflection at
    normal view (the glossy's scatter loss, ``brdf.specular_loss_rgb``); the nodes scale its loss by
    ``brdf.loss_strength`` of the Strength input.
    """
    img_node = group.nodes[DIRECT_IMAGE_NODE]
    img = bpy.data.images.load(str(direct_path), check_existing=True)
    if img.colorspace_settings.name != "Non-Color":
        img.colorspace_settings.name = "Non-Color"
    img_node.image = img
    group.nodes["sc_r0"].outputs[0].default_value = float(sh.get("r0", r0_of(sh["n1"], sh["n2"])))
    group.nodes["sc_eps"].outputs[0].default_value = (float(sh["n2"]) / float(sh["n1"])) ** 2
    group.nodes["sc_s_inv"].outputs[0].default_value = 0.5 / float(s_max)
    group.nodes["sc_levels"].outputs[0].default_value = float(len(levels))
    group.nodes["sc_level_min"].outputs[0].default_value = float(levels[0])
    group.nodes["sc_half_texel"].outputs[0].default_value = 0.5 / float(resolution)
    bsdf = group.nodes["sc_principled"]
    bsdf.inputs["Roughness"].default_value = math.sqrt(float(sh["glossy_alpha"]))
    bsdf.inputs["IOR"].default_value = float(sh["n2"]) / float(sh["n1"])
    loss = group.nodes[LOSS_NODE]
    for i, c in enumerate(specular_keep):
        loss.inputs[i].default_value = 1.0 - min(max(float(c), 0.0), 1.0)


def r0_of(n1: float, n2: float) -> float:
    """Normal-incidence reflectance of the n1 → n2 interface."""
    return ((n1 - n2) / (n1 + n2)) ** 2


def _set_value(sock: bpy.types.NodeSocket, value: object) -> None:
    try:
        same = tuple(sock.default_value) == tuple(value)
    except TypeError:
        same = sock.default_value == value
    if not same:
        sock.default_value = value


def sync_image(sn: bpy.types.Node) -> None:
    """Keep the fallback's Image Texture on the table the shader reads (tables moved, packed, relocated)."""
    node = sn.id_data.nodes.get(DIRECT_IMAGE_NODE)
    path = str(sn.inputs["DirectTable"].default_value)
    if node is None or not path:
        return
    img = node.image
    if img is not None and Path(bpy.path.abspath(img.filepath)) == Path(bpy.path.abspath(path)):
        return
    if not Path(bpy.path.abspath(path)).is_file():
        return
    new = bpy.data.images.load(path, check_existing=True)
    if new.colorspace_settings.name != "Non-Color":
        new.colorspace_settings.name = "Non-Color"
    node.image = new


def sync_key(group: bpy.types.NodeTree, key: tuple | None) -> None:
    """Write the key light into the fallback nodes (a headlight when there is none).

    ``key`` is :func:`.lights.light_params` of the key light (:func:`.lights.key_light`), or None.
    """
    nodes = group.nodes
    if KEY_SUN_NODE not in nodes:
        return
    kind = "HEAD" if key is None else ("SUN" if key[0] == 1 else "POINT")
    _set_value(nodes[KEY_SUN_NODE].outputs[0], float(kind == "SUN"))
    _set_value(nodes[KEY_POINT_NODE].outputs[0], float(kind == "POINT"))
    _set_value(nodes[KEY_HEAD_NODE].outputs[0], float(kind == "HEAD"))
    if key is None:
        rgb, pos, to_light = (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)
    else:
        _t, pos, axis, rgb, _spot = key
        to_light = tuple(-a for a in axis)
    for name, vec in ((KEY_DIR_NODE, to_light), (KEY_POS_NODE, pos), (KEY_RGB_NODE, rgb)):
        node = nodes[name]
        for i in range(3):
            _set_value(node.inputs[i], float(vec[i]))
