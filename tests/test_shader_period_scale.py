"""The shader's Period Scale and Orientation inputs against the NumPy reference (issue 17).

Flat patch, orthographic camera, delta sun (tests/test_shader.py's set-up): the
image mean estimates ``brdf.material_rgb_per_sr(..., period_scale=c,
orientation_deg=ψ) · E cos θi`` on both light paths; the sockets also take a
linked node, per shading point.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import shader_helpers  # noqa: E402
from structcolor.addon import material as scm  # noqa: E402
from structcolor.addon import scene_setup as ss  # noqa: E402
from structcolor.precompute import brdf  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like, sinusoidal_grating  # noqa: E402
from structcolor.precompute.tables import build_tables, load_tables, write_tables  # noqa: E402

SUN = 3.0
#: Lobe path: 5 standard errors plus this relative systematic term (tests/test_shader.py).
SYSTEMATIC = 0.03
#: Direct path: the table read at c·s (bilinear) against the 1 nm sum.
DIRECT_TOL = 0.03


@pytest.fixture(scope="module")
def egg(tmp_path_factory):
    d = tmp_path_factory.mktemp("egg17") / "tables"
    write_tables(build_tables(egg_sac_like(size_px=512, extent_m=24e-6),
                              BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9, resolution=256)), d)
    return d


@pytest.fixture(scope="module")
def grating(tmp_path_factory):
    d = tmp_path_factory.mktemp("g230_17") / "tables"
    write_tables(build_tables(sinusoidal_grating(230e-9, 20e-9, size_px=512),
                              BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=20e-9, resolution=256)), d)
    return d


def _patch(tables_dir, wi_deg, wo_deg, *, mode, samples, res, period_scale=1.0, orientation=0.0, lobes=8, sun=SUN):
    scene = ss.new_scene()
    ss.configure_render(scene, samples, (res, res))
    ob = ss.add_mesh(scene, "plane")
    ss.add_camera(scene, *wo_deg)
    ss.add_sun(scene, *wi_deg, sun)
    mat = scm.apply_material(ob, str(tables_dir), mode=mode, lobes=lobes, period_scale=period_scale, orientation_deg=orientation, base_alpha=0.0)
    return scene, mat


def _group(mat):
    return shader_helpers.group(mat)


def _render(scene, tmp_path, name="r.exr"):
    stats, img = shader_helpers.render(scene, tmp_path, name)
    assert stats["nan_count"] == 0 and stats["inf_count"] == 0
    return img


def _reference(tables_dir, wi_deg, wo_deg, c=1.0, psi=0.0):
    return shader_helpers.reference(tables_dir, wi_deg, wo_deg, SUN, period_scale=c, orientation_deg=psi)


def _check_mean(pix, ref, systematic=SYSTEMATIC, floor=1e-7):
    return shader_helpers.check_mean(pix, ref, systematic, floor)[0]


def test_group_exposes_period_scale_and_orientation(egg):
    scene, mat = _patch(egg, (60, 0), (60, 0), mode="direct", samples=1, res=4, period_scale=1.25, orientation=30.0)
    g = _group(mat)
    assert g.inputs["Period Scale"].default_value == pytest.approx(1.25)
    assert g.inputs["Orientation"].default_value == pytest.approx(30.0)
    item = next(i for i in g.node_tree.interface.items_tree if getattr(i, "name", "") == "Period Scale")
    assert (item.min_value, item.max_value) == (0.5, 2.0)
    sn = scm.script_node(mat)
    assert sn.inputs["PeriodScale"].is_linked and sn.inputs["Orientation"].is_linked
    assert sn.inputs["DirectSMax"].default_value == pytest.approx(load_tables(egg).direct_s_max)


@pytest.mark.parametrize("c", [0.8, 1.25])
@pytest.mark.parametrize("wi_deg,wo_deg", [((60, 0), (60, 0)), ((70, 20), (40, -10))])
def test_direct_period_scale_matches_reference(egg, tmp_path, c, wi_deg, wo_deg):
    scene, _ = _patch(egg, wi_deg, wo_deg, mode="direct", samples=2, res=8, period_scale=c)
    pix = _render(scene, tmp_path).reshape(-1, 3)
    ref = _reference(egg, wi_deg, wo_deg, c)
    # the scale must matter here, or the test could not fail
    assert np.abs(_reference(egg, wi_deg, wo_deg, 1.0) - ref).max() > 0.2 * ref.max()
    mean = pix.mean(axis=0)
    assert np.all(np.abs(mean - ref) <= DIRECT_TOL * ref + 1e-9), (mean, ref)


@pytest.mark.parametrize("c", [0.8, 1.25])
def test_lobes_period_scale_matches_reference(egg, tmp_path, c):
    scene, _ = _patch(egg, (60, 0), (60, 0), mode="lobes", samples=64, res=32, period_scale=c)
    img = _render(scene, tmp_path)
    ref = _reference(egg, (60, 0), (60, 0), c)
    assert np.abs(_reference(egg, (60, 0), (60, 0), 1.0) - ref).max() > 0.2 * ref.max()
    _check_mean(img, ref)


@pytest.mark.parametrize("mode", ["direct", "lobes"])
def test_orientation_matches_reference(grating, tmp_path, mode):
    """A grating along X turned by ψ = 30°: colour at (55°, 30°), not at (55°, −30°)."""
    ref_on = _reference(grating, (55, 30), (55, 30), psi=30.0)
    ref_off = _reference(grating, (55, -30), (55, -30), psi=30.0)
    assert ref_on.max() > 20 * ref_off.max()
    samples, res = (2, 8) if mode == "direct" else (96, 32)
    scene, _ = _patch(grating, (55, 30), (55, 30), mode=mode, samples=samples, res=res, orientation=30.0)
    img = _render(scene, tmp_path)
    if mode == "direct":
        mean = img.reshape(-1, 3).mean(axis=0)
        assert np.all(np.abs(mean - ref_on) <= DIRECT_TOL * ref_on + 1e-9), (mean, ref_on)
    else:
        _check_mean(img, ref_on)


def test_out_of_visible_scale_is_glossy_only(grating, tmp_path):
    """c = 0.5 puts the 230 nm grating at 115 nm: no visible order in water; off the highlight: black."""
    for mode in ("direct", "lobes"):
        scene, _ = _patch(grating, (60, 0), (60, 0), mode=mode, samples=8, res=8, period_scale=0.5)
        img = _render(scene, tmp_path)
        assert np.all(np.isfinite(img)) and img.max() < 1e-6
        ref = _reference(grating, (60, 0), (60, 0), 0.5)
        assert ref.max() < 1e-6 < _reference(grating, (60, 0), (60, 0), 1.0).max()
    # the highlight survives
    scene, _ = _patch(grating, (35, 0), (35, 180), mode="direct", samples=2, res=8, period_scale=0.5)
    img = _render(scene, tmp_path)
    ref = _reference(grating, (35, 0), (35, 180), 0.5)
    np.testing.assert_allclose(img.reshape(-1, 3).mean(axis=0), ref, rtol=0.01)


def test_linked_texture_varies_the_scale_per_point(egg, tmp_path):
    """Period Scale from a node tree (object x > 0 → 1.25, else 0.8): each half renders its own scale."""
    scene, mat = _patch(egg, (60, 0), (60, 0), mode="direct", samples=2, res=16)
    _split_scale(mat, 0.8, 1.25)
    img = _render(scene, tmp_path)
    refs = [_reference(egg, (60, 0), (60, 0), c) for c in (0.8, 1.25)]
    # the halves split along one image axis: take the one whose halves differ
    halves = max(((img[:, :6], img[:, -6:]), (img[:6], img[-6:])),
                 key=lambda h: np.abs(h[0].mean(axis=(0, 1)) - h[1].mean(axis=(0, 1))).max())
    means = sorted((h.reshape(-1, 3).mean(axis=0) for h in halves), key=lambda m: m[2])
    refs = sorted(refs, key=lambda r: r[2])
    for m, r in zip(means, refs):
        assert np.all(np.abs(m - r) <= DIRECT_TOL * r + 1e-9), (m, r)


# --- "simulate only what the scene needs" with a varying scale ---------------------------------


def _split_scale(mat, lo, hi):
    """Link Period Scale to ``lo`` where object x ≤ 0 and ``hi`` where x > 0."""
    nt = mat.node_tree
    tex = nt.nodes.new("ShaderNodeTexCoord")
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    gt = nt.nodes.new("ShaderNodeMath")
    gt.operation = "GREATER_THAN"
    gt.inputs[1].default_value = 0.0
    ma = nt.nodes.new("ShaderNodeMath")
    ma.operation = "MULTIPLY_ADD"
    ma.inputs[1].default_value = hi - lo
    ma.inputs[2].default_value = lo
    nt.links.new(tex.outputs["Object"], sep.inputs[0])
    nt.links.new(sep.outputs["X"], gt.inputs[0])
    nt.links.new(gt.outputs[0], ma.inputs[0])
    nt.links.new(ma.outputs[0], _group(mat).inputs["Period Scale"])


def test_unreachable_skip_is_per_point(tmp_path_factory, tmp_path):
    """T = 190 nm in water, camera at 10°, sun at 70° back: at c = 1 no λ reaches the disk
    (the band, blur tails included, starts at (λ/n1)|f| ≈ 1.2 > 1 + sin 10°: the skip drops
    the lobes), at c = 1.6 blue (λ = n1·cT·|s| ≈ 450 nm).  With the scale linked per point,
    skipping changes nothing: a skip judged on the unscaled band drops the c = 1.6 half
    (checked by mutating the shader: the first assertion then fails)."""
    d = tmp_path_factory.mktemp("g190w17") / "tables"
    write_tables(build_tables(sinusoidal_grating(190e-9, 20e-9, size_px=256),
                              BuildParams(period_mean_m=190e-9, period_std_m=10e-9, medium_ior=1.33, resolution=256)), d)
    wi_deg, wo_deg = (70, 180), (10, 180)
    assert _reference(d, wi_deg, wo_deg, 1.0).max() < 1e-9
    ref_hi = _reference(d, wi_deg, wo_deg, 1.6)
    assert ref_hi.max() > 1e-4
    imgs = []
    for skip in (1, 0):
        scene, mat = _patch(d, wi_deg, wo_deg, mode="lobes", samples=16, res=16)
        sn = scm.script_node(mat)
        sn.inputs["SkipUnreachable"].default_value = skip
        sn_band_low = sn.inputs["BandLow"].default_value
        _split_scale(mat, 1.0, 1.6)
        imgs.append(_render(scene, tmp_path))
    # the skip is active at c = 1 here and not at c = 1.6 (the shader's test, in numbers)
    r_lo = 380e-9 * sn_band_low / 1.33
    assert r_lo > 1 + math.sin(math.radians(10)) > r_lo / 1.6
    assert np.array_equal(imgs[0], imgs[1])
    halves = sorted((imgs[0][:, :6], imgs[0][:, -6:], imgs[0][:6], imgs[0][-6:]), key=lambda h: h.mean())
    assert halves[0].max() < 1e-9  # the c = 1 half: nothing diffracts
    assert halves[-1].mean() > 0.1 * ref_hi.mean()  # the c = 1.6 half keeps its colour


def test_glossy_only_judged_over_the_scale_range(tmp_path_factory):
    """190 nm in air: glossy only at c = 1 (λ < 380 nm); a painted range up to 1.25 diffracts blue."""
    d = tmp_path_factory.mktemp("g190a17") / "tables"
    write_tables(build_tables(sinusoidal_grating(190e-9, 20e-9, size_px=256),
                              BuildParams(period_mean_m=190e-9, period_std_m=2e-9, medium_ior=1.0, resolution=256)), d)
    for rng, diffracts in ((None, False), ((0.8, 1.25), True), ((0.5, 1.0), False)):
        msgs = []
        scene = ss.new_scene()
        ob = ss.add_mesh(scene, "plane")
        mat = scm.apply_material(ob, str(d), period_scale_range=rng, report=lambda lvl, m: msgs.append((lvl, m)), base_alpha=0.0)
        assert (_group(mat).inputs["Strength"].default_value > 0) == diffracts, rng
        assert any("glossy only" in m for _, m in msgs) == (not diffracts)
    msgs = []
    scm.apply_material(ob, str(d), period_scale_range=(1.0, 3.0), report=lambda lvl, m: msgs.append((lvl, m)), base_alpha=0.0)
    assert any(lvl == "WARNING" and "tables serve up to 2" in m for lvl, m in msgs)


# --- (a) rendered: Period Scale c on scan A against scan A resampled to period cT --------------


@pytest.mark.parametrize("c", [0.8, 1.25])
def test_render_with_scale_equals_render_of_rescaled_scan(tmp_path_factory, tmp_path, c):
    """Both paths: scan A with Period Scale c renders as scan A resampled to period cT with its
    tables rebuilt (tests/test_period_scale.py: pixel size × c, every length of the build × c;
    physical units, which do not renormalise the rescaled scan; a bright sun for them)."""
    from test_period_scale import EGG_PARAMS, scaled_scan_params

    hf = egg_sac_like(size_px=512, extent_m=24e-6)
    hf_c, p_c = scaled_scan_params(hf, EGG_PARAMS, c)
    egg = tmp_path_factory.mktemp(f"egg17p{c}") / "tables"
    write_tables(build_tables(hf, EGG_PARAMS), egg)
    d_c = tmp_path_factory.mktemp(f"egg17x{c}") / "tables"
    write_tables(build_tables(hf_c, p_c), d_c)
    sun = 300.0
    wi_deg, wo_deg = (60, 0), (60, 0)
    # direct: deterministic, the two tables read at different texel positions
    means = []
    for tables, scale in ((egg, c), (d_c, 1.0)):
        scene, _ = _patch(tables, wi_deg, wo_deg, mode="direct", samples=2, res=8, period_scale=scale, sun=sun)
        means.append(_render(scene, tmp_path).reshape(-1, 3).mean(axis=0))
    # of the brightest channel (tests/test_shader.py's table check): the two grids quantise the
    # weak red of a blue pair differently
    assert np.all(np.abs(means[0] - means[1]) <= DIRECT_TOL * means[1].max()), means
    # lobes: the scaled render within the rebuilt tables' render's noise and the lobe allowance
    imgs = []
    for tables, scale in ((egg, c), (d_c, 1.0)):
        scene, _ = _patch(tables, wi_deg, wo_deg, mode="lobes", samples=48, res=24, period_scale=scale, sun=sun)
        imgs.append(_render(scene, tmp_path).reshape(-1, 3))
    m0, m1 = imgs[0].mean(axis=0), imgs[1].mean(axis=0)
    se = np.hypot(imgs[0].std(axis=0, ddof=1), imgs[1].std(axis=0, ddof=1)) / math.sqrt(imgs[0].shape[0])
    assert np.all(np.abs(m0 - m1) <= 5 * se + SYSTEMATIC * m1 + 1e-7), (m0, m1, se)


# --- the preview fallback (no OSL) --------------------------------------------------------------


@pytest.mark.parametrize("c,psi", [(1.25, 0.0), (0.8, 30.0)])
def test_fallback_takes_period_scale_and_orientation(grating, egg, tmp_path, c, psi):
    """The group's Eevee output (plain nodes, rendered by Cycles without OSL) reads c² L(c s) in the
    frame turned by ψ: its diffraction against brdf.direct_diffraction_rgb_per_sr (glossy off), within
    12 % of the peak.  The preview reads the blur level nearest c and g at (ωi, ωo) alone, without the
    direct path's blend of two levels and its first-order angular terms of the blur (NumPy: the nearest
    level with g alone reads 0.89–0.93× the direct path's colour at the grating's (55°, 30°))."""
    tables = egg if psi == 0.0 else grating
    wi_deg, wo_deg = ((60, 0), (60, 0)) if psi == 0.0 else ((55, 30), (55, 30))
    scene, mat = _patch(tables, wi_deg, wo_deg, mode="direct", samples=2, res=8, period_scale=c, orientation=psi)
    g = _group(mat)
    g.inputs["Glossy"].default_value = 0.0
    nt = mat.node_tree
    nt.links.new(g.outputs[scm.FALLBACK_OUTPUT], nt.nodes["Output (Cycles)"].inputs["Surface"])
    scene.cycles.shading_system = False
    mean = _render(scene, tmp_path).reshape(-1, 3).mean(axis=0)
    t = load_tables(tables)
    wi, wo = brdf.direction(*wi_deg), brdf.direction(*wo_deg)
    ref = brdf.direct_diffraction_rgb_per_sr(t, wi, wo, period_scale=c, orientation_deg=psi) * SUN * wi[2]
    unscaled = brdf.direct_diffraction_rgb_per_sr(t, wi, wo) * SUN * wi[2]
    assert np.abs(unscaled - ref).max() > 0.2 * ref.max()  # the inputs matter here
    assert np.all(np.abs(mean - ref) <= 0.12 * ref.max()), (mean, ref)


@pytest.fixture(scope="module")
def chirped(tmp_path_factory):
    """A sharp grating (300 nm, local period ±10 %) in air, and the same heights on pixels 0.75× and
    1.5× larger (the structure scaled, the scattering blur's angular width kept), physical units."""
    from structcolor.precompute.heightfield import make_heightfield
    from structcolor.precompute.synthetic import chirped_grating

    hf = chirped_grating(300e-9, 20e-9, size_px=512)
    base = BuildParams(period_mean_m=300e-9, period_std_m=30e-9, medium_ior=1.0, resolution=256, units="physical")
    out = {}
    for c in (1.0, 0.75, 1.5):
        d = tmp_path_factory.mktemp(f"chirp{c}") / "tables"
        hf_c = make_heightfield(hf.heights_m, (hf.pixel_size_m[0] * c, hf.pixel_size_m[1] * c))
        p_c = base.replace(period_mean_m=300e-9 * c, period_std_m=30e-9 * c, coherence_fwhm_m=base.coherence_fwhm_m * c,
                           layers_sigma_per_um=base.layers_sigma_per_um / c)
        write_tables(build_tables(hf_c, p_c), d)
        out[c] = d
    return out


@pytest.mark.parametrize("c", [0.75, 1.5])
@pytest.mark.parametrize("mode", ["direct", "lobes"])
def test_period_scale_on_a_sharp_grating_renders_the_rebuilt_structure(chirped, tmp_path, c, mode):
    """Rendered patch at Period Scale c against the rebuilt structure's material, per channel within 6 %
    (+ 5 standard errors on the lobe path), at the retro-reflection angle of its brightest colour."""
    rebuilt = load_tables(chirped[c])
    th = np.linspace(10.0, 80.0, 29)
    w = brdf.direction(th, np.zeros_like(th))
    theta = float(th[np.argmax(brdf.direct_diffraction_rgb_per_sr(rebuilt, w, w).max(axis=1))])
    ref = shader_helpers.reference(chirped[c], (theta, 0), (theta, 0), SUN)
    base_ref = shader_helpers.reference(chirped[1.0], (theta, 0), (theta, 0), SUN, period_scale=c)
    np.testing.assert_allclose(base_ref, ref, rtol=2e-3)  # NumPy: the period scale is the rebuilt structure
    samples, res = (2, 8) if mode == "direct" else (96, 32)
    scene, _ = _patch(chirped[1.0], (theta, 0), (theta, 0), mode=mode, samples=samples, res=res, period_scale=c)
    img = _render(scene, tmp_path)
    if mode == "direct":
        mean = img.reshape(-1, 3).mean(axis=0)
        assert np.all(np.abs(mean - ref) <= 0.06 * ref + 1e-9), (mean, ref)
    else:
        _check_mean(img, ref, systematic=0.06)
