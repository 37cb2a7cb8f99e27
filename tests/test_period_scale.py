"""Spatially varying structure (issue 17): period scale c and orientation ψ in the NumPy reference.

Held against references no one here wrote the c- or ψ-transform for:
(a) the scan itself scaled to period cT (pixel size × c, every length of the
    build scaled with it) and its tables rebuilt;
(b) the scan rotated by ψ (a synthetic grating generated at ψ) and its tables rebuilt;
(c) the grating equation λ = n1 · cT · |s| for the first-order peak;
(d) a scale that pushes the band out of the visible range: glossy only, no NaN.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from structcolor.precompute import brdf
from structcolor.precompute.errors import UserError
from structcolor.precompute.heightfield import make_heightfield
from structcolor.precompute.params import BuildParams
from structcolor.precompute.synthetic import egg_sac_like, sinusoidal_grating
from structcolor.precompute.tables import build_tables, reach_at_scale, reach_over_scales, reach_summary

#: Allowance of the direct path's table against the 1 nm sum (tests/test_shader.py: DIRECT_TABLE_TOL).
DIRECT_TABLE_TOL = 0.02

EGG = dict(size_px=512, extent_m=24e-6)
# Physical units: the relative units normalise each scan by its own diffraction peak (issue 14),
# so a scan resampled to cT gets a normalisation of its own; the measured heights do not.
EGG_PARAMS = BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9, resolution=256, units="physical")


def scaled_scan_params(hf, params: BuildParams, c: float):
    """Scan A resampled to period cT: the same heights on pixels c times larger, and every
    length of the build scaled with the structure (band, coherence window, layer blur), so the
    rebuilt tables describe exactly the structure scaled by c.  The scattering blur is a width in
    direction (the light cone of the surface's facets), not a length of the structure: the
    rebuilt scan keeps it."""
    hf_c = make_heightfield(hf.heights_m, (hf.pixel_size_m[0] * c, hf.pixel_size_m[1] * c), source=f"{hf.source} x{c}")
    p_c = params.replace(
        period_mean_m=params.period_mean_m * c,
        period_std_m=params.period_std_m * c,
        coherence_fwhm_m=params.coherence_fwhm_m * c,
        layers_sigma_per_um=params.layers_sigma_per_um / c,
    )
    return hf_c, p_c


#: λ grid of the vectorised material (the blur's per-λ smooth form, brdf.brdf_rgb_per_sr): thousands of
#: pairs at once, where the order-by-order sum (brdf.material_rgb_per_sr) takes one pair at a time.
LAM_5NM = np.arange(382.5, 780.0, 5.0)


def material(t, wi, wo, **kw):
    """The material against a white light, vectorised over pairs (per-λ smooth form of the blur, 5 nm)."""
    return brdf.brdf_rgb_per_sr(t, wi, wo, LAM_5NM, **kw)


@pytest.fixture(scope="module")
def egg():
    hf = egg_sac_like(**EGG)
    return hf, build_tables(hf, EGG_PARAMS)


def _pairs(n, seed, theta_max=85.0):
    rng = np.random.default_rng(seed)
    th = rng.uniform(5, theta_max, (n, 2))
    ph = rng.uniform(-180, 180, (n, 2))
    return brdf.direction(th[:, 0], ph[:, 0]), brdf.direction(th[:, 1], ph[:, 1])


# --- (a) period scale c equals the scan resampled to period cT ------------------------------


@pytest.mark.parametrize("c", [0.8, 1.25])
def test_period_scale_equals_rescaled_scan(egg, c):
    hf, t = egg
    hf_c, p_c = scaled_scan_params(hf, EGG_PARAMS, c)
    t_c = build_tables(hf_c, p_c)
    wi, wo = _pairs(300, 17)
    ref = material(t_c, wi, wo)
    got = material(t, wi, wo, period_scale=c)
    diff_ref = ref - brdf.glossy_rgb_per_sr(t_c, wi, wo)
    peak = diff_ref.max()
    assert peak > 1e-4  # the pairs see the scaled band's colour
    # The 1 nm sum: both tables sample the same structure, on grids scaled by c where neither
    # band passes the visible reach, else on grids of their own (texel quantisation: 2 %).
    # rtol 1e-4: the glossy's scatter loss uses each table's own height variance, which the
    # rescaled scan's grid holds to 0.11 % (a 3e-5 change of a near-specular glossy value).
    np.testing.assert_allclose(got, ref, rtol=1e-4, atol=0.02 * peak)
    # The direct path (c² L(c s) from the unscaled table) against the rebuilt table's path.
    d_got = brdf.direct_rgb_per_sr(t, wi, wo, period_scale=c)
    d_ref = brdf.direct_rgb_per_sr(t_c, wi, wo)
    np.testing.assert_allclose(d_got, d_ref, rtol=1e-4, atol=2 * DIRECT_TABLE_TOL * peak)
    np.testing.assert_allclose(d_got, ref, rtol=1e-4, atol=DIRECT_TABLE_TOL * peak + 0.02 * peak)
    # Not an identity: the unscaled material differs by far more than the tolerance.
    assert np.abs(material(t, wi, wo) - ref).max() > 0.2 * peak


@pytest.mark.parametrize("c", [0.8, 1.25])
def test_period_scale_lobes_equal_rescaled_scan(egg, c):
    """The lobe expectation (f from the same alias table, mapped to f/c) against the rebuilt tables."""
    hf, t = egg
    hf_c, p_c = scaled_scan_params(hf, EGG_PARAMS, c)
    t_c = build_tables(hf_c, p_c)
    for wi_deg, wo_deg in (((60, 0), (60, 0)), ((50, 20), (40, -10))):
        wi, wo = brdf.direction(*wi_deg), brdf.direction(*wo_deg)
        ref = brdf.rendered_diffraction_rgb_per_sr(t_c, wi, wo, texel_subsamples=2)
        got = brdf.rendered_diffraction_rgb_per_sr(t, wi, wo, texel_subsamples=2, period_scale=c)
        assert ref.max() > 1e-6  # physical units: the scan's own 8 nm folds
        np.testing.assert_allclose(got, ref, rtol=0.03, atol=0.01 * ref.max())


# --- (b) orientation ψ equals rotating the scan by ψ -----------------------------------------


@pytest.fixture(scope="module")
def gratings():
    p = BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=20e-9, resolution=256)
    t0 = build_tables(sinusoidal_grating(230e-9, 20e-9, size_px=512), p)
    t30 = build_tables(sinusoidal_grating(230e-9, 20e-9, size_px=512, orientation_deg=30.0), p)
    return t0, t30


def test_orientation_equals_rotated_scan(gratings):
    t0, t30 = gratings
    wi, wo = _pairs(4000, 3)
    ref = material(t30, wi, wo) - brdf.glossy_rgb_per_sr(t30, wi, wo)
    got = material(t0, wi, wo, orientation_deg=30.0) - brdf.glossy_rgb_per_sr(t0, wi, wo)
    peak = ref.max()
    lit = ref.max(axis=1) > 0.05 * peak
    assert lit.sum() >= 20  # the grating's colour is seen by enough pairs
    # Same colour where the rotated scan has it (a rotated grating leaks across texels a
    # little differently from an axis-aligned one: 10 % of the peak).
    assert np.abs(got - ref).max() <= 0.1 * peak
    # Summed over the pairs, the energy agrees to 2 %.
    np.testing.assert_allclose(got.sum(axis=0), ref.sum(axis=0), rtol=0.02)
    # The opposite turn puts the colour elsewhere (a sign error would pass otherwise).
    wrong = material(t0, wi, wo, orientation_deg=-30.0) - brdf.glossy_rgb_per_sr(t0, wi, wo)
    assert np.abs(wrong - ref).max() > 0.5 * peak
    # The direct path turns the same way.
    d_got = brdf.direct_diffraction_rgb_per_sr(t0, wi, wo, orientation_deg=30.0)
    d_ref = brdf.direct_diffraction_rgb_per_sr(t30, wi, wo)
    assert np.abs(d_got - d_ref).max() <= 0.1 * peak


def test_orientation_turns_the_lobes(gratings):
    t0, t30 = gratings
    wi, wo = brdf.direction(55, 30), brdf.direction(55, 30)
    ref = brdf.rendered_diffraction_rgb_per_sr(t30, wi, wo, texel_subsamples=2)
    got = brdf.rendered_diffraction_rgb_per_sr(t0, wi, wo, texel_subsamples=2, orientation_deg=30.0)
    assert ref.max() > 1e-4
    np.testing.assert_allclose(got, ref, rtol=0.1, atol=0.02 * ref.max())


def test_orientation_is_a_turn_of_the_frame():
    wi, wo = brdf.direction(50, 40), brdf.direction(30, -100)
    a, b = brdf.structure_frame(wi, wo, 25.0)
    np.testing.assert_allclose(a, brdf.direction(50, 15), atol=1e-12)
    np.testing.assert_allclose(b, brdf.direction(30, -125), atol=1e-12)


# --- (c) the grating equation: peaks move as T → cT predicts ---------------------------------


@pytest.mark.parametrize("c", [0.8, 1.0, 1.25])
@pytest.mark.parametrize("layout", ["symmetric", "asymmetric", "turned"])
def test_grating_equation_peak_moves_with_scale(gratings, c, layout):
    """First order of a grating of period cT: λ = n1 · cT · (sin θi + sin θo) (back-scatter in its plane).

    For each c the directions are chosen so that the grating equation puts the order at
    470 nm (the whole ring, band ±9 %, inside 380–780 nm); the PSD part of ρ_d (ρ_d over
    the λ-smooth factor 4π²(n1/λ)⁴ g) must peak there.  "turned": the plane at azimuth
    90° with the structure turned by ψ = 90°, the same grating plane.
    """
    t0 = gratings[0].without_blur()  # the transform itself; the blur's own shift: test_hemisphere_blur
    lam_pred = 470.0
    s = lam_pred / (t0.n1 * c * 230.0)
    if layout == "asymmetric":
        th_i = math.degrees(math.asin(s / 2)) + 12.0
        th_o = math.degrees(math.asin(s - math.sin(math.radians(th_i))))
    else:
        th_i = th_o = math.degrees(math.asin(s / 2))
    phi, psi = (90.0, 90.0) if layout == "turned" else (0.0, 0.0)
    wi, wo = brdf.direction(th_i, phi), brdf.direction(th_o, phi)
    lam = np.arange(380.0, 781.0, 0.5)
    rho = brdf.diffraction_per_sr(t0, wi, wo, lam, period_scale=c, orientation_deg=psi)
    psd = rho / np.maximum(brdf.diffraction_factor(wi, wo, lam, t0.n1, t0.n2), 1e-300)
    assert psd.max() > 0
    # the peak: centroid of the PSD in 1/λ (∝ the probed |f|: the ring is symmetric about
    # 1/(cT) in f, not in λ), weighted by d(1/λ) = dλ/λ²
    wgt = psd / lam**2
    lam_peak = 1.0 / float(np.sum(wgt / lam) / np.sum(wgt))
    assert lam_peak == pytest.approx(lam_pred, rel=0.01), (lam_peak, lam_pred)
    # without the scale the same directions put the order at λ/c (outside 1 % for c ≠ 1)
    if c != 1.0:
        rho1 = brdf.diffraction_per_sr(t0, wi, wo, lam, orientation_deg=psi)
        psd1 = rho1 / np.maximum(brdf.diffraction_factor(wi, wo, lam, t0.n1, t0.n2), 1e-300)
        w1 = psd1 / lam**2
        assert w1.sum() == 0 or abs(1.0 / float(np.sum(w1 / lam) / np.sum(w1)) - lam_pred) > 0.05 * lam_pred


# --- (d) a scale that pushes the band out of the visible range --------------------------------


def test_scale_out_of_visible_is_glossy_only(gratings):
    """T = 230 nm in water at c = 0.5 (115 nm): first order needs λ < 2·n1·cT = 306 nm."""
    t0, _ = gratings
    wi, wo = _pairs(500, 9, theta_max=89.9)
    glossy = brdf.glossy_rgb_per_sr(t0, wi, wo)
    peak = (material(t0, wi, wo) - glossy).max()  # the colour at c = 1
    assert peak > 1e-4
    for c in (0.5, 1e-3):
        # out of the visible the glossy keeps what it lost to the diffraction at c = 1 (nothing propagates)
        glossy = brdf.glossy_rgb_per_sr(t0, wi, wo, period_scale=c)
        assert np.all(glossy >= brdf.glossy_rgb_per_sr(t0, wi, wo))
        for fn in (material, brdf.direct_rgb_per_sr):
            got = fn(t0, wi, wo, period_scale=c)
            assert np.all(np.isfinite(got))
            # glossy only: what is left is the scattering blur's far tail (< 1e-6 of the colour)
            assert np.all(got >= glossy) and np.abs(got - glossy).max() <= 1e-6 * peak
        lobes = brdf.rendered_diffraction_rgb_per_sr(t0, wi[0], wo[0], period_scale=c)
        assert np.all(np.isfinite(lobes)) and lobes.max() <= 1e-6 * peak
    # a large scale stays finite too (the band moves to long periods, then off the table)
    for c in (4.0, 100.0):
        assert np.all(np.isfinite(material(t0, wi, wo, period_scale=c)))
        assert np.all(np.isfinite(brdf.direct_rgb_per_sr(t0, wi, wo, period_scale=c)))
    medium = t0.manifest["medium"]
    assert medium["diffraction_visible"]
    assert not reach_at_scale(medium, t0.n1, 0.5)["diffraction_visible"]
    assert reach_summary(reach_at_scale(medium, t0.n1, 0.5), t0.n1).startswith("No visible diffraction in this medium")


def test_reach_follows_the_scale():
    """190 nm in air: no visible order at c = 1 (λ < 380 nm), blue at c = 1.25 (λ < 475 nm)."""
    t = build_tables(sinusoidal_grating(190e-9, 20e-9, size_px=256),
                     BuildParams(period_mean_m=190e-9, period_std_m=2e-9, medium_ior=1.0, resolution=256))
    medium = t.manifest["medium"]
    assert not medium["diffraction_visible"]
    up = reach_at_scale(medium, 1.0, 1.25)
    assert up["diffraction_visible"]
    # first order leaves at λ = 2 n1 cT: T the band's long edge (μ + σ = 192 nm, within two texels)
    assert 2 * 1.25 * 190 <= up["reachable_nm"][1] <= 2 * 1.25 * 200
    assert reach_over_scales(medium, 1.0, (0.5, 1.25))["diffraction_visible"]
    assert not reach_over_scales(medium, 1.0, (0.5, 1.0))["diffraction_visible"]
    # and the tables hold the scaled-up band: colour at c = 1.25 where the grating equation puts it
    wi = brdf.direction(70, 0)
    rgb = material(t, wi, wi, period_scale=1.25) - brdf.glossy_rgb_per_sr(t, wi, wi)
    assert rgb[2] > 0 and rgb[2] > 3 * rgb[0]


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_period_scale_names_the_parameter(gratings, bad):
    t0, _ = gratings
    with pytest.raises(UserError, match="period_scale"):
        material(t0, brdf.direction(40, 0), brdf.direction(40, 0), period_scale=bad)


def test_bad_period_scale_max_names_the_parameter():
    with pytest.raises(UserError, match="period-scale-max"):
        BuildParams(period_scale_max=0.5)


def test_tables_cover_the_scale_range():
    """period_scale_max sets the direct table's disk |s| ≤ 2 c_max at the same texel pitch."""
    hf = sinusoidal_grating(230e-9, 20e-9, size_px=256)
    for cm, n in ((1.0, 64), (2.0, 128), (1.5, 96)):
        t = build_tables(hf, BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=20e-9, resolution=64,
                                         direct_resolution=64, period_scale_max=cm))
        assert t.direct.shape == (len(t.direct_levels) * n, n, 3) and t.direct_levels[-1] >= cm
        assert t.direct_s_max == 2 * cm
        assert t.manifest["direct"]["period_scale_max"] == cm


# --- the command line ---------------------------------------------------------------------------


def test_cli_build_and_brdf_take_the_scale(tmp_path, cli):
    """``build --period-scale-max`` sizes the direct table; ``brdf --period-scale/--orientation`` use the reference."""
    import json

    from structcolor.precompute.tables import load_tables

    out = tmp_path / "t"
    r = cli("build", "-o", str(out), "--medium", "water", "--period-mean", "230nm", "--period-std", "72nm", "--resolution", "128",
            "--period-scale-max", "1.5", "--json")
    assert r.returncode == 0, r.stderr
    t = load_tables(out)
    assert t.direct_s_max == 3.0 and t.direct.shape == (len(t.direct_levels) * 384, 384, 3)
    r = cli("brdf", str(out), "--wi", "60,0", "--wo", "60,0", "--period-scale", "1.25", "--orientation", "10", "--json")
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)["rgb_material_per_sr"]
    wi = brdf.direction(60, 0)
    np.testing.assert_allclose(got, brdf.material_rgb_per_sr(t, wi, wi, period_scale=1.25, orientation_deg=10.0), rtol=1e-12)
    assert not np.allclose(got, brdf.material_rgb_per_sr(t, wi, wi), rtol=0.05)
    for bad_args in (["brdf", str(out), "--wi", "60,0", "--wo", "60,0", "--period-scale", "0"],
                     ["build", "-o", str(tmp_path / "u"), "--period-mean", "230nm", "--period-scale-max", "0.5"]):
        r = cli(*bad_args)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "period" in r.stderr, r.stderr


# --- (e) the scattering blur follows the scale: a sharp grating ----------------------------


@pytest.fixture(scope="module")
def chirped():
    """A sharp grating, 300 nm with its local period wandering ±10 %, in air (physical units)."""
    from structcolor.precompute.synthetic import chirped_grating

    hf = chirped_grating(300e-9, 20e-9, size_px=512)
    params = BuildParams(period_mean_m=300e-9, period_std_m=30e-9, medium_ior=1.0, resolution=256, units="physical")
    return hf, params, build_tables(hf, params)


@pytest.mark.parametrize("c", [0.75, 1.5])
def test_period_scale_blur_equals_rescaled_sharp_grating(chirped, c):
    """Period Scale on a sharp band, where the blur's width matters: the structure scaled by c keeps the
    scattering blur's angular width α, so c² L(c s) is blurred by cα (the tables' levels), not by α.
    Retro-reflection across the grating plane: the direct path within 6 % of the rebuilt scan's peak
    (measured 0.6 % at 0.75, 0.3 % at 1.5), the lobes' expectation equal to rounding; the table of scale
    1 alone (the blur that shrank by 1/c) misses by 6.3 % and 20 % (the control)."""
    hf, params, t = chirped
    hf_c, p_c = scaled_scan_params(hf, params, c)
    t_c = build_tables(hf_c, p_c)
    th = np.linspace(5.0, 85.0, 33)
    wi = brdf.direction(th, np.zeros_like(th))
    ref = brdf.direct_diffraction_rgb_per_sr(t_c, wi, wi)
    got = brdf.direct_diffraction_rgb_per_sr(t, wi, wi, period_scale=c)
    peak = ref.max()
    assert peak > 0
    assert np.abs(got - ref).max() <= 0.06 * peak
    one = t.direct_level(t.direct_levels.index(1.0))
    old = brdf.direct_diffraction_rgb_per_sr(t, wi, wi, table=one, period_scale=c, s_max=t.direct_s_max)
    assert np.abs(old - ref).max() > 0.06 * peak
    brightest = np.argsort(-ref.max(axis=1))[:3]
    e_ref = brdf.rendered_diffraction_rgb_per_sr(t_c, wi[brightest], wi[brightest], 4.0)
    e_got = brdf.rendered_diffraction_rgb_per_sr(t, wi[brightest], wi[brightest], 4.0, period_scale=c)
    np.testing.assert_allclose(e_got, e_ref, rtol=1e-9, atol=1e-9 * e_ref.max())
