"""The OSL shader against the NumPy reference (precompute/brdf.py).

Flat patch, orthographic camera, delta sun: every pixel sees one (ωi, ωo)
pair, so the image mean estimates E[radiance] = ρ(ωi, ωo) · E_sun · cos θi.
Both shading paths are held to the one BRDF, ``brdf.material_rgb_per_sr``.
Tolerances of the lobe path come from the render itself: the per-pixel
standard deviation gives the standard error of the mean (pixels are
independent: Cycles importance-samples the pixel filter), and the mean must
lie within 5 standard errors plus a stated systematic term (the near-delta
lobes' own GGX blur, α = 0.01).  The direct path is deterministic: its table
L(s) (bilinear, 2 nm) against the 1 nm sum.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import shader_helpers  # noqa: E402
from structcolor.addon import material as scm  # noqa: E402
from structcolor.addon import scene_setup as ss  # noqa: E402
from structcolor.precompute import brdf  # noqa: E402
from structcolor.precompute.colour_tables import rgb_weights  # noqa: E402
from structcolor.precompute.params import VISIBLE_NM, BuildParams  # noqa: E402
from structcolor.precompute.synthetic import sinusoidal_grating  # noqa: E402
from structcolor.precompute.tables import build_tables, load_tables, write_tables  # noqa: E402

#: Systematic allowance of the lobe path (relative), besides 5 standard errors.
SYSTEMATIC = 0.03
#: Allowance of the direct path's table L(s) (bilinear over s, 2 nm) against the 1 nm sum.
DIRECT_TABLE_TOL = 0.02
SUN = 3.0


@pytest.fixture(scope="session")
def egg_tables(egg_1536_tables):
    """The default egg-sac tables (conftest: built once per session, shared with test_render)."""
    return egg_1536_tables


@pytest.fixture(scope="session")
def grating_air_tables(tmp_path_factory):
    d = tmp_path_factory.mktemp("g190") / "tables"
    hf = sinusoidal_grating(190e-9, 20e-9, size_px=256)
    write_tables(build_tables(hf, BuildParams(period_mean_m=190e-9, period_std_m=2e-9, medium_ior=1.0, resolution=256)), d)
    return d


def _patch(tables_dir, wi_deg, wo_deg, *, mode="lobes", samples=128, res=48, lobes=8, sun=SUN, report=None):
    scene = ss.new_scene()
    ss.configure_render(scene, samples, (res, res))
    ob = ss.add_mesh(scene, "plane")
    ss.add_camera(scene, *wo_deg)
    ss.add_sun(scene, *wi_deg, sun)
    mat = scm.apply_material(ob, str(tables_dir), mode=mode, lobes=lobes, report=report, base_alpha=0.0)
    return scene, mat


def _group(mat):
    return shader_helpers.group(mat)


def _render(scene, tmp_path, name="r.exr"):
    return shader_helpers.render(scene, tmp_path, name)


def _reference(tables_dir, wi_deg, wo_deg, sun=SUN, model=None):
    """What both paths must render: the material's BRDF × E_sun cos θi."""
    return shader_helpers.reference(tables_dir, wi_deg, wo_deg, sun, model)


def _check_mean(img, ref, systematic=SYSTEMATIC, floor=1e-7):
    return shader_helpers.check_mean(img, ref, systematic, floor)


# --- the OSL source mirrors the Python constants ---------------------------------------------


def _defines():
    return {m[1]: float(m[2]) for m in re.finditer(r"#define\s+(SC_\w+)\s+([-0-9.e]+)", scm.shader_source())}


def test_osl_constants_match_python():
    d = _defines()
    assert d["SC_LAMBDA_MIN_NM"] == VISIBLE_NM[0]
    assert d["SC_LAMBDA_MIN_NM"] + d["SC_LAMBDA_RANGE_NM"] == VISIBLE_NM[1]
    assert d["SC_RGB_TEXELS"] == rgb_weights().shape[0]
    assert d["SC_COS_EPS"] == brdf.COS_EPS
    assert d["SC_PAPER_REF_NM"] == brdf.PAPER_REF_NM
    assert d["SC_PI"] == pytest.approx(math.pi, rel=1e-14)
    # Cycles drops closures whose mean weight is < 1e-5: the floor must clear it.
    assert d["SC_WEIGHT_FLOOR"] > 1e-5
    # K lobes + the glossy closure (counts double) must stay within Cycles' 64 closures.
    assert d["SC_MAX_LOBES"] + 2 <= 64
    # The glossy's scatter loss: <(1 um/lambda)^2> per channel, as brdf.inv_lambda2_rgb.
    m = re.search(r"#define\s+SC_INV_LAM2_UM2\s+color\(([^)]*)\)", scm.shader_source())
    np.testing.assert_allclose([float(x) for x in m[1].split(",")], brdf.inv_lambda2_rgb(), rtol=1e-8)
    # Sums use acc = w * lobe + acc (acc += keeps ~16 lobes only).
    src = scm.shader_source()
    assert "+=" not in "".join(line for line in src.splitlines() if "closure" in line or "acc" in line)


def test_shader_compiles_with_labelled_sockets(egg_tables):
    scene, mat = _patch(egg_tables, (60, 0), (60, 0), samples=1, res=4)
    sn = scm.script_node(mat)
    assert sn.mode == "INTERNAL" and sn.script.name == scm.TEXT_NAME
    for name in ("AliasTable", "RgbWeights", "DirectTable", "Tangent", "Lobes", "LobesDiffuse", "Mode", "Light7Color"):
        assert name in sn.inputs
    assert sn.inputs["Tangent"].is_linked
    g = _group(mat)
    assert [s.name for s in g.inputs][:6] == ["Strength", "Glossy", "Base Color", "Base Alpha", "Normal", "Tangent"]
    assert mat.cycles.emission_sampling == "NONE"
    assert scene.cycles.shading_system and scene.render.engine == "CYCLES"


# --- lobe path: mean colour against brdf.material_rgb_per_sr ---------------------------------

PAIRS = [
    ((60, 0), (60, 0)),  # back-scatter, strongly coloured
    ((50, 0), (40, 0)),  # blue
    ((70, 20), (40, -10)),  # off-plane
    ((82, 0), (20, 0)),  # near-grazing incidence
    ((35, 0), (35, 180)),  # mirror direction: the glossy highlight (dielectric_bsdf, exact Fresnel)
]


@pytest.mark.parametrize("wi_deg,wo_deg", PAIRS)
def test_lobes_mean_matches_reference(egg_tables, tmp_path, wi_deg, wo_deg):
    scene, _ = _patch(egg_tables, wi_deg, wo_deg)
    stats, img = _render(scene, tmp_path)
    assert stats["nan_count"] == 0 and stats["inf_count"] == 0
    ref = _reference(egg_tables, wi_deg, wo_deg)
    assert ref.max() > 1e-5
    _check_mean(img, ref)


def test_coloured_pair_is_coloured(egg_tables, tmp_path):
    scene, _ = _patch(egg_tables, (60, 0), (60, 0), samples=64, res=32)
    _, img = _render(scene, tmp_path)
    m = img.reshape(-1, 3).mean(axis=0)
    assert m[2] > 2.5 * m[0]  # blue back-scatter


def test_small_weights_keep_their_energy(egg_tables, tmp_path):
    """Lobes below Cycles' 1e-5 cutoff go through Russian roulette instead of vanishing.

    Not lower: at Strength 3e-5 (weights ~19x below the cutoff) the roulette is unbiased but
    heavy-tailed (bench/small_weights.py, 144 seeds: 0.89±0.09, 1.00±0.07, 1.00±0.06 of the
    reference; 06efb1c's shader, 48 seeds: 0.89±0.13, 0.95±0.12, 1.03±0.10; median render
    0.5-0.9x, seed 0 0.12, 0.27, 0.39x), and one render's pixel spread understates its true
    spread 2-4x, so a single render's 5 standard errors would not hold there.
    """
    scene, mat = _patch(egg_tables, (60, 0), (60, 0), samples=256, res=48)
    # every lobe weight ≪ 1e-5 (paper-normalised units are ~60x band-RMS ones); the same weights as
    # before issue 12's energy cap, which put the relative scale at peak_over_planar (0.052) of them
    strength = 3e-5 / load_tables(egg_tables).manifest["normalisation"]["relative_peak"].get("peak_over_planar", 1.0)
    _group(mat).inputs["Strength"].default_value = strength
    _, img = _render(scene, tmp_path)
    ref = _reference(egg_tables, (60, 0), (60, 0)) * strength
    assert ref.mean() < 1e-5
    mean, _ = _check_mean(img, ref, floor=1e-10)
    assert mean.mean() > 0.5 * ref.mean()


def test_lobe_count_does_not_bias(egg_tables, tmp_path):
    means = []
    for k in (2, 24):
        scene, _ = _patch(egg_tables, (50, 0), (40, 0), lobes=k, samples=96, res=40)
        _, img = _render(scene, tmp_path)
        means.append(img.reshape(-1, 3))
    ref = _reference(egg_tables, (50, 0), (40, 0))
    for pix in means:
        _check_mean(pix, ref)


def test_grating_190nm_in_air_is_glossy_only(grating_air_tables, tmp_path):
    msgs = []
    scene, mat = _patch(grating_air_tables, (35, 0), (35, 180), samples=32, res=32, report=lambda lvl, m: msgs.append((lvl, m)))
    assert any(lvl == "WARNING" and "glossy only" in m for lvl, m in msgs)
    assert _group(mat).inputs["Strength"].default_value == 0.0
    _, img = _render(scene, tmp_path)
    ref = _reference(grating_air_tables, (35, 0), (35, 180))
    assert np.allclose(ref, ref[0])  # no colour in the reference either
    _check_mean(img, ref, systematic=1e-3)
    # Back-scatter off the highlight: black (no diffraction, no glossy).
    scene, _ = _patch(grating_air_tables, (60, 0), (60, 0), samples=16, res=16)
    _, img = _render(scene, tmp_path)
    assert img.max() < 1e-6


def test_unreachable_skip_changes_nothing(tmp_path_factory, tmp_path):
    """T = 190 nm in water at θo = 20°: no λ reaches the disk; skipping lobe sampling is exact."""
    d = tmp_path_factory.mktemp("g190w") / "tables"
    hf = sinusoidal_grating(190e-9, 20e-9, size_px=256)
    write_tables(build_tables(hf, BuildParams(period_mean_m=190e-9, period_std_m=10e-9, medium_ior=1.33, resolution=256)), d)
    res = []
    for skip in (1, 0):
        scene, mat = _patch(d, (25, 0), (20, 180), samples=16, res=16)
        scm.script_node(mat).inputs["SkipUnreachable"].default_value = skip
        _, img = _render(scene, tmp_path)
        res.append(img)
    assert np.array_equal(res[0], res[1])


# --- direct path: against the same BRDF ------------------------------------------------------


def direct_mirror(tables, wi, wo, irradiance):
    """The material's BRDF × E cos θi for one light (what the direct path must render)."""
    wi = np.asarray(wi, float)
    return brdf.material_rgb_per_sr(tables, wi, np.asarray(wo, float)) * max(wi[2], 0.0) * irradiance


@pytest.mark.parametrize("wi_deg,wo_deg", [((60, 0), (60, 0)), ((50, 0), (40, 0)), ((70, 20), (40, -10)), ((35, 0), (35, 180))])
def test_direct_matches_material(egg_tables, tmp_path, wi_deg, wo_deg):
    scene, _ = _patch(egg_tables, wi_deg, wo_deg, mode="direct", samples=16, res=32)
    _, img = _render(scene, tmp_path)
    pix = img.reshape(-1, 3)
    ref = direct_mirror(load_tables(egg_tables), brdf.direction(*wi_deg), brdf.direction(*wo_deg), SUN)
    mean = pix.mean(axis=0)
    assert np.all(np.abs(mean - ref) <= DIRECT_TABLE_TOL * ref + 1e-9), (mean, ref)
    assert np.all(pix.std(axis=0) <= 0.01 * mean + 1e-12)  # noise-free at 16 spp


def test_direct_point_light_matches_mirror(egg_tables, tmp_path):
    """Point light: intensity P/(4π) W/sr at distance d (checked against Cycles' own glossy)."""
    scene = ss.new_scene()
    ss.configure_render(scene, 4, (8, 8))
    ob = ss.add_mesh(scene, "plane")
    ss.add_camera(scene, 60, 0)
    ss.add_point(scene, ss.direction(60, 0) * 50.0, 1000.0)
    scm.apply_material(ob, str(egg_tables), mode="direct", base_alpha=0.0)
    _, img = _render(scene, tmp_path)
    t = load_tables(egg_tables)
    wi = brdf.direction(60, 0)
    ref = direct_mirror(t, wi, wi, 1000.0 * scm.POINT_INTENSITY_PER_WATT / 50.0**2)
    # the patch spans ±0.5 of 50: directions vary by < 1°, the centre pixel is exact up to that
    c = img[3:5, 3:5].reshape(-1, 3).mean(axis=0)
    assert np.all(np.abs(c - ref) <= 0.03 * ref), (c, ref)


def test_direct_table_estimates_the_material(egg_tables):
    """NumPy: the direct path (bilinear blurred table, 2 nm, the blur's first-order angular factor)
    equals the order-by-order blur (4 nm), over random pairs with views up to 80° whose diffraction is at
    least 2 % of the brightest sampled (the peak): median within 1 % of each pair's brightest channel, pairs
    at ≥ 10 % of the peak within 5 % of theirs, every pair within 1 % of the peak.  The first-order angular
    factor is least exact where the kernel meets the horizon or a steep tail (the λ = 380 nm end of a
    violet-only pair reached 52 % of its own 2 % level); measured on these tables: median 0.6 %, bright
    pairs ≤ 3.2 %, all ≤ 0.77 % of the peak."""
    t = load_tables(egg_tables)
    rng = np.random.default_rng(5)
    th = rng.uniform(5, 80, (400, 2))
    ph = rng.uniform(-180, 180, (400, 2))
    wi, wo = brdf.direction(th[:, 0], ph[:, 0]), brdf.direction(th[:, 1], ph[:, 1])
    d = brdf.direct_diffraction_rgb_per_sr(t, wi, wo)
    peak = d.max()
    keep = np.flatnonzero(d.max(axis=1) >= 0.02 * peak)[:40]
    assert keep.size >= 40
    d = d[keep]
    ref = brdf.rendered_diffraction_rgb_per_sr(t, wi[keep], wo[keep], 4.0)
    err = (np.abs(d - ref) / ref.max(axis=1)[:, None]).max(axis=1)
    bright = d.max(axis=1) >= 0.1 * peak
    assert bright.sum() >= 10
    assert np.median(err) <= 0.01, np.median(err)
    assert err[bright].max() <= 0.05, (err[bright].max(), th[keep][bright][np.argmax(err[bright])])
    assert np.abs(d - ref).max() <= 0.01 * peak, np.abs(d - ref).max() / peak


def test_point_intensity_matches_cycles(egg_tables, tmp_path):
    """The direct path's point-light calibration equals Cycles' own lighting of the glossy closure."""
    out = []
    for mode in ("lobes", "direct"):
        scene = ss.new_scene()
        ss.configure_render(scene, 64, (16, 16))
        ob = ss.add_mesh(scene, "plane")
        ss.add_camera(scene, 30, 180)
        ss.add_point(scene, ss.direction(32, 0) * 3.0, 100.0)
        mat = scm.apply_material(ob, str(egg_tables), mode=mode, base_alpha=0.0)
        _group(mat).inputs["Strength"].default_value = 0.0
        _, img = _render(scene, tmp_path)
        out.append(img.reshape(-1, 3).mean(axis=0))
    assert np.allclose(out[0], out[1], rtol=2e-3), out


def test_lobes_frame_handedness(tmp_path_factory, tmp_path):
    """A grating at 30°: its spectrum is not mirror-symmetric in f_y, so a flipped bitangent
    (or f_y axis) would put the colour at (55°, −30°) instead of (55°, 30°).

    (The texture() row convention is checked by the direct-path test at an off-plane pair;
    the alias table's buckets may be read in any order (precompute/alias.py alias_buckets:
    a flipped row order reads another uniform bucket), and the texel they name is decoded
    by the shader's own arithmetic, which this test checks.)"""
    d = tmp_path_factory.mktemp("g230") / "tables"
    hf = sinusoidal_grating(230e-9, 20e-9, size_px=512, orientation_deg=30.0)
    write_tables(build_tables(hf, BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=20e-9, resolution=256)), d)
    ref_on = _reference(d, (55, 30), (55, 30))
    ref_off = _reference(d, (55, -30), (55, -30))
    assert ref_on.max() > 20 * ref_off.max()
    scene, _ = _patch(d, (55, 30), (55, 30), samples=128, res=40)
    _, img = _render(scene, tmp_path)
    _check_mean(img, ref_on, systematic=0.03)


@pytest.mark.parametrize("model", brdf.MODELS)
@pytest.mark.parametrize("wi_deg,wo_deg", [((60, 180), (30, 180)), ((70, 20), (40, -10)), ((80, 0), (80, 0)), ((85, 30), (60, -150))])
def test_direct_spectral_sum_mode_matches_numpy(request, tmp_path, wi_deg, wo_deg, model):
    """The OSL formulas equal the NumPy ones: the direct path's reference mode (a λ loop over
    spectrum.exr) against brdf's spectral sum, for both models (tables built for each), in and
    out of the plane of incidence, near grazing and on the glossy highlight's tail.

    5 nm steps at the step centres, nearest spectrum texel, no scattering blur (the mode sums the
    spectrum as it is): brdf.integrate_rgb_diffraction of the tables without the blur +
    glossy_rgb_per_sr (the glossy less its scatter loss), × E cos θi.  Deterministic: 1 %.
    """
    from structcolor.addon import render_cli

    tables_dir = request.getfixturevalue("paper_tables" if model == "paper" else "egg_tables")
    out = tmp_path / "d.exr"
    rc = render_cli.main([str(tables_dir), "-o", str(out), "--base-alpha", "0", "--mesh", "plane", "--sun", f"{wi_deg[0]},{wi_deg[1]},{SUN}",
                          "--camera", f"{wo_deg[0]},{wo_deg[1]}", "--samples", "4", "--resolution", "16x16",
                          "--mode", "direct", "--direct-spectral-step", "5", "--model", model])
    assert rc == 0
    pix = render_cli._read_exr_rgb(str(out)).reshape(-1, 3)
    t = load_tables(tables_dir)
    assert t.model == model
    wi, wo = brdf.direction(*wi_deg), brdf.direction(*wo_deg)
    lam = np.arange(380.0 + 2.5, 780.0, 5.0)
    ref = (brdf.integrate_rgb_diffraction(t.without_blur(), wi, wo, lam) + brdf.glossy_rgb_per_sr(t, wi, wo)) * wi[2] * SUN
    assert ref.sum() > 0
    np.testing.assert_allclose(pix.mean(axis=0), ref, rtol=0.01)


# --- the two paths on a real scan: one material ------------------------------------------------


@pytest.fixture(scope="session")
def bipm_tables(afm_dir, tmp_path_factory):
    """A real line grating (bipm, Gwyddion; detected period 294 nm) in water."""
    from structcolor.precompute.readers import read_scan

    d = tmp_path_factory.mktemp("bipm") / "tables"
    write_tables(build_tables(read_scan(afm_dir / "SciFiDatasets__GwiddionReader_bipm.gwy"), BuildParams(medium_ior=1.33)), d)
    return d


#: Lobes' own blur (Beckmann α = 0.01 about each sampled direction): the NumPy expectations of the
#: two paths differ by 0.3 % (median) / 1.1 % (p90) per channel on this grating (bench/path_agreement.py).
PATHS_SYSTEMATIC = 0.03


@pytest.mark.slow
@pytest.mark.parametrize("wi_deg,wo_deg", [
    ((60, 0), (60, 0)),  # orange back-scatter (blue 2 % of red)
    ((80, 0), (80, 0)),  # grazing retro-reflection (the tube's flanks), deep red
    ((60, 10), (50, -5)),  # off the plane of incidence
])
def test_direct_and_lobes_render_the_same_material(bipm_tables, tmp_path, wi_deg, wo_deg):
    """Sun on a flat patch of a real grating in water, the path forced with Mode: every channel of
    the lobes' mean against the direct path's (channels under 5 % of the brightest compared at 5 %
    of it).  Tolerance: the lobes' systematic 3 % plus 3 standard errors from the render's pixel
    spread (48² px × 384 spp, K = 16; 512 spp at grazing, where the Beckmann lobes' green reached a
    relative SE of 10.3 % at 384; at 64² with GGX lobes the three pairs measured +1.0/+1.2/+1.1 %, −2.5/−8.0/+1.7 %
    (SE 2.4/6.1/0.1 %) and −0.5/−1.0/+2.4 %; (45°, 0)/(45°, 0), green: −1.4/−1.3/−0.4 %);
    the direct path (deterministic) is itself within DIRECT_TABLE_TOL of material_rgb_per_sr."""
    scene, _ = _patch(bipm_tables, wi_deg, wo_deg, mode="direct", samples=4, res=16)
    _, img = _render(scene, tmp_path, "d.exr")
    direct = img.reshape(-1, 3).mean(axis=0)
    ref = _reference(bipm_tables, wi_deg, wo_deg)
    assert ref.max() > 1e-4
    np.testing.assert_allclose(direct, ref, rtol=DIRECT_TABLE_TOL, atol=DIRECT_TABLE_TOL * ref.max())
    spp = 512 if wi_deg[0] >= 80 else 384
    scene, _ = _patch(bipm_tables, wi_deg, wo_deg, mode="lobes", samples=spp, res=48, lobes=16)
    _, img = _render(scene, tmp_path, "l.exr")
    pix = img.reshape(-1, 3)
    lobes = pix.mean(axis=0)
    scale = np.maximum(direct, 0.05 * direct.max())
    rel_se = pix.std(axis=0, ddof=1) / math.sqrt(pix.shape[0]) / scale
    assert np.all(rel_se <= 0.10), rel_se  # enough samples for the check to mean something
    dev = np.abs(lobes - direct) / scale
    print(f"paths {wi_deg} {wo_deg}: lobes/direct - 1 = {np.round((lobes - direct) / scale, 4)}, rel SE {np.round(rel_se, 4)}")
    assert np.all(dev <= PATHS_SYSTEMATIC + 3.0 * rel_se), (lobes, direct, dev, rel_se)


# --- energy: a rendered white furnace ----------------------------------------------------------


@pytest.mark.parametrize("theta", [30.0, 60.0])
def test_rendered_white_furnace_within_fresnel(egg_tables, tmp_path, theta):
    """A flat patch under a uniform white sky (radiance 1): each pixel is the directional albedo at
    the view angle (reciprocity), glossy less its scatter loss + every diffraction lobe.  It stays
    within the interface's Fresnel reflectance F(θ) + 2 % (+ 5 standard errors), as the NumPy furnace
    in tests/test_physics.py; relative units, egg-sac-like scan in water (before issue 12's scatter
    loss and energy cap: 1.9–6.5 F in relative units)."""
    scene = ss.new_scene()
    ss.configure_render(scene, 64, (32, 32))
    ob = ss.add_mesh(scene, "plane")
    ss.add_camera(scene, theta, 0.0)
    world = bpy.data.worlds.new("white")
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    bg.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    bg.inputs["Strength"].default_value = 1.0
    scene.world = world
    scm.apply_material(ob, str(egg_tables), mode="lobes", lobes=8, base_alpha=0.0)
    stats, img = _render(scene, tmp_path)
    assert stats["nan_count"] == 0 and stats["inf_count"] == 0
    t = load_tables(egg_tables)
    fres = float(brdf.fresnel_dielectric(math.cos(math.radians(theta)), t.n1, t.n2))
    pix = img.reshape(-1, 3)
    mean = pix.mean(axis=0)
    se = pix.std(axis=0, ddof=1) / math.sqrt(pix.shape[0])
    assert np.all(mean <= 1.02 * fres + 5 * se), (mean / fres, se / fres)
    assert np.all(mean >= 0.5 * fres), mean / fres  # the glossy is there: not a vacuous bound


# --- the paper model's own λ⁻² weight, rendered -------------------------------------------------


@pytest.fixture(scope="session")
def paper_tables(tmp_path_factory):
    """The egg-sac-like scan in water, tables built for the paper model (its L(s) and relative rule)."""
    from structcolor.precompute.synthetic import egg_sac_like

    d = tmp_path_factory.mktemp("paper") / "tables"
    write_tables(build_tables(egg_sac_like(), BuildParams(period_mean_m=230e-9, period_std_m=72e-9, resolution=256,
                                                          direct_resolution=128, medium_ior=1.33, model="paper")), d)
    return d


def test_model_other_than_the_tables_is_refused(egg_tables, tmp_path, capsys):
    """Shading tables with another model than they were built for would make the direct path
    (L(s) carries the build model's λ-weight) and the lobes two materials: refused, naming the rebuild."""
    from structcolor.addon import render_cli

    assert load_tables(egg_tables).model == "rayleigh-rice"
    out = tmp_path / "m.exr"
    rc = render_cli.main([str(egg_tables), "-o", str(out), "--mesh", "plane", "--samples", "1",
                          "--resolution", "4x4", "--model", "paper"])
    err = capsys.readouterr().err
    assert rc != 0 and not out.exists()
    assert "built for the 'rayleigh-rice' model" in err and "--model paper" in err and str(egg_tables) in err
    # Its own model is accepted.
    assert render_cli.main([str(egg_tables), "-o", str(out), "--mesh", "plane", "--samples", "1",
                            "--resolution", "4x4", "--model", "rayleigh-rice"]) == 0


@pytest.mark.parametrize("mode", ["direct", "lobes"])
def test_paper_model_renders_its_reference(paper_tables, tmp_path, mode):
    """Both paths on paper-model tables (the shader's Model = 1 from the manifest) against
    material_rgb_per_sr, which carries the paper's λ⁻² weight: the direct table's L(s) and the lobes'
    fixed wavenumber (sc_lobe_wavenumber).  A λ⁻⁴ lobe weight would be off in red over blue by ≈1.6×."""
    wi_deg = wo_deg = (60.0, 0.0)  # back-scatter, where the flanks' colour is
    if mode == "direct":
        scene, mat = _patch(paper_tables, wi_deg, wo_deg, mode=mode, samples=4, res=16)
    else:  # SE ≈ 2–3 % per channel (128 spp at 32², K = 8, gave 6–9 %: 5 SE would pass a λ⁻⁴ weight)
        scene, mat = _patch(paper_tables, wi_deg, wo_deg, mode=mode, samples=256, res=48, lobes=16)
    assert _group(mat).inputs["Model"].default_value == 1
    _, img = _render(scene, tmp_path)
    ref = _reference(paper_tables, wi_deg, wo_deg)
    assert ref.min() > 1e-3
    if mode == "direct":
        np.testing.assert_allclose(img.reshape(-1, 3).mean(axis=0), ref, rtol=DIRECT_TABLE_TOL)
    else:
        mean, se = _check_mean(img, ref)
        print(f"paper lobes: mean/ref {mean / ref}, se/ref {se / ref}")
