"""Each formula of osl/structcolor_formulas.h against its NumPy twin, rendered as emission strips.

``tests/osl/formula_probe.osl`` includes the shader's own header (inlined by
``addon.material.shader_source``, as the shipped shader is) and writes one
formula's values as emission; every pixel reads its inputs from a float EXR,
so exact cases sit where the test puts them: n1 = n2, the Brewster angle,
normal incidence, 89.99°, n2 < n1 beyond the critical angle.  One sample per
pixel at the pixel centre (filter width 0.01 px): the image is the formula,
evaluated by Cycles' OSL in float32, compared with ``precompute/brdf.py``.
Where a reference exists that no one here wrote, the strip is held to it too
(the Brewster zero of r_p, Rayleigh–Rice Q at specular = the Fresnel
reflectance, the exact Beckmann Smith Λ, Cycles' own spot light).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from structcolor.addon import material as scm  # noqa: E402
from structcolor.addon import scene_setup as ss  # noqa: E402
from structcolor.addon.render_cli import _read_exr_rgb, render_scene  # noqa: E402
from structcolor.precompute import brdf  # noqa: E402

PROBE = Path(__file__).resolve().parent / "osl" / "formula_probe.osl"
#: float32 evaluation against float64: relative, and absolute as a fraction of the strip's largest value.
RTOL = 2e-4
ATOL = 1e-6


def _write_rgb(path: Path, arr: np.ndarray) -> None:
    import OpenEXR

    data = np.ascontiguousarray(arr, dtype=np.float32)
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, {"RGB": data}).write(str(path))


def render_strip(tmp_path: Path, formula: int, a: np.ndarray, b: np.ndarray | None = None, **params: float) -> np.ndarray:
    """The probe's output for inputs ``a``, ``b`` (``(rows, cols, 3)``, rows ≤ cols), ``(rows, cols, 3)``."""
    rows, cols = a.shape[:2]
    assert rows <= cols and a.shape[2] == 3
    b = np.zeros_like(a) if b is None else b
    _write_rgb(tmp_path / "a.exr", a)
    _write_rgb(tmp_path / "b.exr", b)
    scene = ss.new_scene()
    ss.configure_render(scene, 1, (cols, rows))
    scene.cycles.filter_width = 0.01
    h = 0.5 * rows / cols
    me = bpy.data.meshes.new("strip")
    me.from_pydata([(-0.5, -h, 0), (0.5, -h, 0), (0.5, h, 0), (-0.5, h, 0)], [], [(0, 1, 2, 3)])
    me.update()
    ob = bpy.data.objects.new("strip", me)
    scene.collection.objects.link(ob)
    cam = bpy.data.cameras.new("camera")
    cam.type = "ORTHO"
    cam.ortho_scale = 1.0
    cam_ob = bpy.data.objects.new("camera", cam)
    cam_ob.location = (0.0, 0.0, 10.0)  # looking down −Z, image up = +Y
    scene.collection.objects.link(cam_ob)
    scene.camera = cam_ob
    mat = bpy.data.materials.new("probe")  # Blender 5: every material has a node tree
    nodes = mat.node_tree.nodes
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    sn = nodes.new("ShaderNodeScript")
    sn.mode = "INTERNAL"
    text = bpy.data.texts.get("formula_probe.osl") or bpy.data.texts.new("formula_probe.osl")
    text.from_string(scm.shader_source(PROBE))
    sn.script = text
    from cycles import osl as cycles_osl

    errors: list[str] = []
    cycles_osl.update_script_node(sn, lambda kind, msg: errors.append(msg) if "ERROR" in str(kind) else None)
    assert "BSDF" in sn.outputs, errors
    mat.node_tree.links.new(sn.outputs["BSDF"], out.inputs["Surface"])
    me.materials.append(mat)
    values = {"Formula": formula, "InputA": str(tmp_path / "a.exr"), "InputB": str(tmp_path / "b.exr"),
              "Columns": cols, "Rows": rows, **params}
    for name, value in values.items():
        sn.inputs[name].default_value = value
    return _read_exr_rgb(render_scene(scene, str(tmp_path / "out.exr"))["output"])


def _f32(x: np.ndarray) -> np.ndarray:
    """The inputs as the shader reads them (float32)."""
    return np.asarray(x, dtype=np.float32).astype(np.float64)


def _close(got: np.ndarray, want: np.ndarray, rtol: float = RTOL, atol: float = ATOL) -> None:
    np.testing.assert_allclose(got, want, rtol=rtol, atol=atol * max(float(np.abs(want).max()), 1e-30))


def test_probe_reads_each_pixels_own_inputs(tmp_path):
    """Echo: pixel (row, col) emits texel (row, col) of its input exactly (the layout every strip relies on)."""
    rng = np.random.default_rng(0)
    a = rng.uniform(0.0, 1.0, (5, 16, 3))
    np.testing.assert_array_equal(render_strip(tmp_path, 0, a), _f32(a))


def _pairs(n1: float, n2: float) -> tuple[np.ndarray, np.ndarray]:
    """(wi, wo) as (rows, cols, 3): random pairs, in and out of the plane, specular pairs, normal incidence,
    grazing (89.99°) light and view."""
    rng = np.random.default_rng(12)
    th = rng.uniform(0.0, 89.0, (40, 2))
    ph = rng.uniform(-180.0, 180.0, (40, 2))
    th_i, ph_i, th_o, ph_o = th[:, 0], ph[:, 0], th[:, 1], ph[:, 1]
    fixed = [(0.0, 0.0, 30.0, 0.0), (30.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), (45.0, 0.0, 45.0, 180.0),
             (70.0, 20.0, 70.0, 200.0), (89.99, 0.0, 89.99, 180.0), (89.99, 0.0, 89.99, 0.0), (89.99, 90.0, 30.0, 0.0),
             (60.0, 0.0, 89.99, 180.0), (85.0, 30.0, 60.0, -150.0), (80.0, 0.0, 80.0, 0.0), (50.0, 0.0, 40.0, 90.0),
             (10.0, 45.0, 88.0, 45.0), (88.0, -45.0, 5.0, 135.0), (75.0, 0.0, 20.0, 180.0), (40.0, 0.0, 40.0, 0.0),
             (65.0, 10.0, 65.0, 190.0), (20.0, 0.0, 70.0, 180.0), (89.0, 0.0, 1.0, 0.0), (33.0, 60.0, 57.0, -120.0),
             (1.0, 0.0, 89.0, 0.0), (5.0, 0.0, 5.0, 180.0), (62.0, 0.0, 62.0, 180.0), (75.0, 0.0, 75.0, 180.0)]
    f = np.array(fixed)
    th_i, ph_i = np.concatenate([th_i, f[:, 0]]), np.concatenate([ph_i, f[:, 1]])
    th_o, ph_o = np.concatenate([th_o, f[:, 2]]), np.concatenate([ph_o, f[:, 3]])
    wi = _f32(brdf.direction(th_i, ph_i)).reshape(4, 16, 3)
    wo = _f32(brdf.direction(th_o, ph_o)).reshape(4, 16, 3)
    return wi, wo


def test_fresnel_strip(tmp_path):
    """sc_fresnel_dielectric / sc_fresnel_schlick against brdf's over cos θ ∈ [0, 1] for water→chitin,
    air→chitin, chitin→water (total internal reflection beyond 58.5°) and n1 = n2 (exactly 0, grazing too)."""
    pairs = [(1.33, 1.56), (1.0, 1.56), (1.56, 1.33), (1.33, 1.33)]
    cos = np.concatenate([[0.0, 1e-4, 1e-2], np.linspace(0.05, 0.95, 10), [0.999, 1.0]])
    cos = np.concatenate([cos, [np.cos(np.arctan(n2 / n1)) for n1, n2 in pairs]])  # the Brewster angles
    a = np.zeros((len(pairs), cos.size, 3))
    a[..., 0] = cos
    for k, (n1, n2) in enumerate(pairs):
        a[k, :, 1], a[k, :, 2] = n1, n2
    got = render_strip(tmp_path, 1, a)
    a = _f32(a)
    for k, (n1, n2) in enumerate(pairs):
        n1f, n2f = a[k, 0, 1], a[k, 0, 2]
        _close(got[k, :, 0], brdf.fresnel_dielectric(a[k, :, 0], n1f, n2f), atol=1e-6)
        _close(got[k, :, 1], brdf.fresnel_schlick(a[k, :, 0], brdf.r0_from_ior(n1f, n2f)), atol=1e-6)
        # Brewster: r_p = 0, so R = r_s²/2 with r_s = (n1² − n2²)/(n1² + n2²) there (not brdf's code).
        j = cos.size - len(pairs) + k
        rs = (n1f**2 - n2f**2) / (n1f**2 + n2f**2)
        assert got[k, j, 0] == pytest.approx(0.5 * rs * rs, rel=1e-4, abs=1e-9)
    assert np.all(got[3, :, 0] == 0.0)  # n1 = n2: nothing reflects, exactly (grazing included)
    assert np.all(got[2, cos < np.cos(np.arcsin(1.33 / 1.56)) - 1e-3, 0] == 1.0)  # total internal reflection


@pytest.mark.parametrize("n1,n2", [(1.33, 1.56), (1.0, 1.56), (1.56, 1.33), (1.33, 1.33)])
def test_rayleigh_rice_and_geometry_strip(tmp_path, n1, n2):
    """sc_rayleigh_rice_q and both models' λ-free factor g (sc_diffraction_geometry: 4 cos θi cos θo Q and
    the paper's F q⁴/(4 cos θi cos θo)) against brdf.rayleigh_rice_q / brdf.direct_geometry, n2 > n1
    (the real-root form the lobes use), n2 < n1 (complex roots) and n1 = n2; at specular Q is the
    Fresnel reflectance (Stover's small-slope limit)."""
    wi, wo = _pairs(n1, n2)
    got = render_strip(tmp_path, 2, wi, wo, N1=n1, N2=n2)
    n1f, n2f = float(np.float32(n1)), float(np.float32(n2))
    _close(got[..., 0], brdf.rayleigh_rice_q(wi, wo, n1f, n2f))
    _close(got[..., 1], brdf.direct_geometry(wi, wo, n1f, n2f, "rayleigh-rice"))
    _close(got[..., 2], brdf.direct_geometry(wi, wo, n1f, n2f, "paper"))
    if n1 == n2:
        assert np.all(got[..., :2] == 0.0)  # no index contrast: no Rayleigh–Rice scatter, exactly
        return
    assert got[..., 0].max() > 0.0
    spec = np.isclose(wi[..., :2], -wo[..., :2], atol=1e-6).all(axis=-1) & np.isclose(wi[..., 2], wo[..., 2])
    assert spec.sum() >= 5
    _close(got[..., 0][spec], brdf.fresnel_dielectric(wi[..., 2][spec], n1f, n2f), rtol=1e-3)


@pytest.mark.parametrize("n1,n2", [(1.33, 1.56), (1.33, 1.33)])
def test_glossy_strip(tmp_path, n1, n2):
    """sc_specular (Beckmann D · Smith G · F / (4 cos θi cos θo)), exact Fresnel and Schlick, against
    brdf.specular_per_sr near the highlight and off it, grazing included; n1 = n2 reflects nothing
    with the exact Fresnel."""
    wi, wo = _pairs(n1, n2)
    # Most random pairs are far from the mirror direction (values ~0): add a ring around each highlight.
    th = np.linspace(5.0, 89.99, 16)
    wi2 = _f32(brdf.direction(np.repeat(th[None], 2, 0), 0.0))
    wo2 = _f32(brdf.direction(np.stack([th + 2.0, th - 3.0]).clip(0.0, 89.99), np.array([[181.0], [177.0]])))
    wi, wo = np.concatenate([wi, wi2]), np.concatenate([wo, wo2])
    alpha = 0.0631
    got = render_strip(tmp_path, 3, wi, wo, N1=n1, N2=n2, Alpha=alpha)
    n1f, n2f, af = (float(np.float32(x)) for x in (n1, n2, alpha))
    for ch, model in enumerate(("rayleigh-rice", "paper")):
        want = brdf.specular_per_sr(wi, wo, af, n1f, n2f, model)
        if not (n1 == n2 and model == "rayleigh-rice"):
            assert want.max() > 1.0
        _close(got[..., ch], want, rtol=1e-3)
    if n1 == n2:
        assert np.all(got[..., 0] == 0.0)


def test_specular_keep_strip(tmp_path):
    """sc_specular_keep against brdf.specular_loss_rgb: random (cos θi, cos θo) and their swaps, normal
    incidence, grazing, band RMS 0–80 nm (the clamp at 0 included), air and water; reciprocal exactly, and
    at the mirror pair equal to Bennett–Porteus' 1 − (4π n1 σ cos θ/λ)² averaged per channel."""
    rng = np.random.default_rng(24)
    ci, co = rng.uniform(0.0, 1.0, 24), rng.uniform(0.0, 1.0, 24)
    ci = np.concatenate([ci, co, [1.0, 1.0, 0.0, 1e-4, 0.5, 0.5, 0.9, 0.2]])
    co = np.concatenate([co, ci[:24], [1.0, 0.0, 0.0, 1.0, 0.5, 0.5, 0.2, 0.9]])
    rms_nm = np.tile(rng.uniform(0.0, 20.0, 24), 2)  # a pair and its swap see the same surface
    rms_nm = np.concatenate([rms_nm, [80.0, 8.0, 3.0, 5.0, 0.0, 12.0, 10.0, 10.0]])
    a = np.stack([ci, co, rms_nm**2], axis=-1).reshape(4, 14, 3)
    for n1 in (1.0, 1.33):
        b = np.zeros_like(a)
        b[..., 0] = n1
        got = render_strip(tmp_path, 8, a, b)
        af = _f32(a)
        lift = lambda c: np.stack([np.sqrt(1.0 - c * c), np.zeros_like(c), c], axis=-1)  # noqa: E731
        want = np.stack([brdf.specular_loss_rgb(float(s2) * 1e-18, lift(x), lift(y), float(np.float32(n1)))
                         for x, y, s2 in zip(af[..., 0].ravel(), af[..., 1].ravel(), af[..., 2].ravel())]).reshape(got.shape)
        _close(got, want, rtol=1e-4, atol=1e-6)
        assert np.all((got >= 0.0) & (got <= 1.0)) and got.min() == 0.0  # 80 nm RMS at normal incidence: nothing kept
        flat = got.reshape(-1, 3)
        np.testing.assert_array_equal(flat[:24], flat[24:48])  # swapped directions: the same, bit for bit
        # the mirror pair (cos 0.5, 0.5), σ = 12 nm: Bennett–Porteus per channel
        mirror = 1.0 - (4 * np.pi * n1 * 12e-3 * 0.5) ** 2 * brdf.inv_lambda2_rgb()
        _close(flat[53], mirror, rtol=1e-4)


def test_beckmann_and_smith_strip(tmp_path):
    """sc_beckmann_d and the Smith Λ fit against brdf.beckmann_D / brdf's Λ, and the fit against the
    exact Beckmann Λ = (erf(a) − 1)/2 + exp(−a²)/(2a√π), a = 1/(α tan θ) (Walter et al. 2007)."""
    from math import erf

    cos = np.concatenate([[1e-3, 0.01, 0.05], np.linspace(0.1, 1.0, 13)])
    alphas = np.array([0.01, 0.0631, 0.3, 0.8])
    a = np.zeros((alphas.size, cos.size, 3))
    a[..., 0] = cos
    a[..., 1] = alphas[:, None]
    got = render_strip(tmp_path, 4, a)
    a = _f32(a)
    for k in range(alphas.size):
        c, al = a[k, :, 0], float(a[k, 0, 1])
        _close(got[k, :, 0], brdf.beckmann_D(c, al), rtol=1e-3)
        lam = brdf._smith_lambda(c, al, "beckmann")
        _close(got[k, :, 1], lam, rtol=1e-3, atol=1e-6)
        t = np.sqrt(1.0 - c * c) / c
        with np.errstate(divide="ignore"):
            aa = 1.0 / (al * t)
        exact = np.array([0.0 if not np.isfinite(x) else (erf(x) - 1.0) / 2.0 + math.exp(-x * x) / (2.0 * x * math.sqrt(math.pi))
                          for x in aa])
        # The rational fit (measured over a ∈ (0, 5]): within 1.7 % where a ≤ 0.5 (Λ ≥ 0.56), within
        # 0.0035 beyond (it sets Λ = 0 from a = 1.6): the shadowing 1/(1 + Λi + Λo) within 0.35 %.
        np.testing.assert_allclose(got[k, :, 1], exact, rtol=0.02, atol=3.5e-3)


def test_spot_falloff_and_prefactor_strip(tmp_path):
    """sc_spot_falloff with the spot vector made as addon/lights.py's drivers make it, against Cycles'
    spot_attenuation (smoothstep((cos − cos(size/2)) / ((1 − cos(size/2)) · blend))), hard edge (blend 0)
    included; sc_diffraction_prefactor of both models against brdf.diffraction_factor / brdf.direct_geometry."""
    sizes = np.radians([30.0, 60.0, 120.0, 45.0])
    blends = np.array([0.15, 0.5, 1.0, 0.0])
    n = 16
    a = np.zeros((sizes.size, n, 3))
    for k, (size, blend) in enumerate(zip(sizes, blends)):
        half = 0.5 * size
        a[k, :, 0] = np.cos(np.linspace(0.0, 1.2 * half, n))  # the axis to beyond the cone
        a[k, :, 1], a[k, :, 2] = size, blend
    lam_nm = np.linspace(380.0, 780.0, n)
    b = np.zeros_like(a)
    b[..., 0] = 1.33 / (lam_nm * 1e-9)
    b[..., 1] = 1.33
    scale = 1e-27
    got = render_strip(tmp_path, 5, a, b, Scale=scale)
    a, b = _f32(a), _f32(b)
    for k in range(sizes.size):
        cos_half = np.cos(0.5 * a[k, 0, 1])
        smooth = max((1.0 - cos_half) * a[k, 0, 2], 1e-6)
        x = np.clip((a[k, :, 0] - cos_half) / smooth, 0.0, 1.0)
        np.testing.assert_allclose(got[k, :, 0], x * x * (3.0 - 2.0 * x), atol=2e-4)
    assert got[..., 0].max() == 1.0 and got[..., 0].min() == 0.0
    assert np.any((got[:3, :, 0] > 0.05) & (got[:3, :, 0] < 0.95))  # the blend bands are sampled
    wi = brdf.direction(30.0, 0.0)
    lam = 1.33 / b[0, :, 0] * 1e9
    for ch, model in ((1, "rayleigh-rice"), (2, "paper")):
        want = brdf.diffraction_factor(wi, wi, lam, 1.33, 1.56, model) / brdf.direct_geometry(wi, wi, 1.33, 1.56, model)
        _close(got[0, :, ch], want * scale, rtol=1e-4)


def test_scattering_blur_formulas_strip(tmp_path):
    """sc_propagating_mass and sc_blurred_geometry (the direct path's first-order angular factor) against
    precompute/hemisphere_blur.py, over radii to the horizon and past it, and pairs from normal to
    89.99° views: far from the horizon (g, α² ∇g), in the horizon band the kernel's mean and slope."""
    from structcolor.precompute import hemisphere_blur as hb

    alpha = 0.0631
    r = np.concatenate([[0.0, 0.5, 0.8], np.linspace(0.85, 0.999, 12), [1.0, 1.01]]).reshape(1, -1)
    a = np.zeros((4, r.size, 3))
    a[..., 0] = r * np.array([1.0, 0.99, 0.98, 0.97])[:, None]
    a[..., 0][:, -2:] = [1.0, 1.01]
    a[..., 1] = alpha
    got = render_strip(tmp_path, 6, a)
    a = _f32(a)
    _close(got[..., 0], hb.propagating_mass(a[..., 0], float(a[0, 0, 1])), rtol=2e-4, atol=1e-6)
    assert np.all(got[:, -2:, 0] == 0.0)  # at and past the horizon: evanescent
    n1, n2 = 1.33, 1.56
    wi, wo = _pairs(n1, n2)
    scale = 1e3
    got = render_strip(tmp_path, 7, wi, wo, N1=n1, N2=n2, Alpha=alpha, Scale=scale)
    mean, v = hb.blurred_geometry(wi, wo, lambda x, y: brdf.direct_geometry(x, y, n1, n2), alpha)
    _close(got[..., 0], mean, rtol=1e-3, atol=1e-5)
    _close(got[..., 1:] / scale, v, rtol=5e-3, atol=1e-4)
    assert np.abs(v).max() > 0 and np.abs(got[..., 0] - brdf.direct_geometry(wi, wo, n1, n2)).max() > 1e-4


def test_direct_spot_matches_cycles_spot(tmp_path):
    """A spot light whose cone edge (blend 0.5) crosses the patch: the direct path (the spot falloff of the
    header, the spot vector from addon/lights.py's drivers) against Cycles' own spot lighting the same
    glossy closure, pixel by pixel (Strength 0: the glossy highlight only, as the point-light check)."""
    from structcolor.precompute.params import BuildParams
    from structcolor.precompute.synthetic import sinusoidal_grating
    from structcolor.precompute.tables import build_tables, write_tables

    d = tmp_path / "tables"
    write_tables(build_tables(sinusoidal_grating(230e-9, 20e-9, size_px=256),
                              BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=20e-9, resolution=128)), d)
    out = []
    for mode in ("lobes", "direct"):
        scene = ss.new_scene()
        ss.configure_render(scene, 16, (24, 24))
        ob = ss.add_mesh(scene, "plane")
        ss.add_camera(scene, 30, 180)
        light = bpy.data.lights.new("spot", "SPOT")
        light.energy = 100.0
        light.shadow_soft_size = 0.0
        light.spot_size = math.radians(12.0)
        light.spot_blend = 0.5
        lo = bpy.data.objects.new("spot", light)
        scene.collection.objects.link(lo)
        lo.location = ss.direction(32, 0) * 3.0
        ss._aim(lo, ss.Vector((0.25, 0.0, 0.0)) - lo.location)  # the cone's edge crosses the 1 × 1 view
        mat = scm.apply_material(ob, str(d), mode=mode, base_alpha=0.0)
        next(n for n in mat.node_tree.nodes if n.type == "GROUP").inputs["Strength"].default_value = 0.0
        out.append(_read_exr_rgb(render_scene(scene, str(tmp_path / f"{mode}.exr"))["output"])[..., 1])
    cycles, ours = out
    peak = cycles.max()
    assert peak > 0 and (cycles < 0.02 * peak).mean() > 0.1 and ((cycles > 0.1 * peak) & (cycles < 0.9 * peak)).mean() > 0.05
    np.testing.assert_allclose(ours, cycles, rtol=0.02, atol=0.01 * peak)


def test_lobe_closure_is_the_expectations_distribution():
    """The shader emits its diffraction lobes with the microfacet distribution that
    brdf.rendered_diffraction_rgb_per_sr sums (brdf.LOBE_DISTRIBUTION), once."""
    import re

    calls = re.findall(r'microfacet\("(\w+)",\s*h,\s*LobeRoughness', scm.shader_source())
    assert calls == [brdf.LOBE_DISTRIBUTION]
