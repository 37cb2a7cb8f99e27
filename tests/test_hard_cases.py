"""Hard cases of the precompute and the reference BRDF (issue 6): each a named test.

Angles (grazing, retro, mirror, normal, below the horizon, w → 0), media
(n1 = n2, total internal reflection, n1 = 1, n2 = 4), spectra and bands (zero
power, band beyond Nyquist or the fundamental, σ = 0, σ ≥ μ, delta spectra,
huge dynamic range, denormals), scans (holes, wrong unit, tilt, 1×N, odd and
non-square, too large, damaged files), a fuzzed NaN/Inf sweep, and bad input
at the command line.  tests/README.md lists what each used to do.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from structcolor.precompute import brdf
from structcolor.precompute.errors import UserError
from structcolor.precompute.heightfield import MAX_PIXELS, make_heightfield
from structcolor.precompute.params import BuildParams
from structcolor.precompute.synthetic import sinusoidal_grating
from structcolor.precompute.tables import build_alias_table, build_tables, load_tables, write_tables

ROOT = Path(__file__).resolve().parents[1]
CLI = str(ROOT / "structcolor")
LAM = np.array([380.0, 450.0, 550.0, 650.0, 780.0])
#: 400 nm grating, 128 px of 25 nm (8 whole periods), band 300..500 nm.
P = BuildParams(medium_ior=1.33, period_mean_m=400e-9, period_std_m=100e-9, resolution=64, direct_resolution=32)
FUZZ = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def grating(size_px: int = 128) -> object:
    return sinusoidal_grating(400e-9, 20e-9, size_px=size_px)


def assert_one_line_error(r: subprocess.CompletedProcess, needle: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert needle in r.stderr, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr


def assert_tables_finite(t) -> None:
    for a in (t.spectrum, t.alias, t.direct):
        assert a is not None and np.all(np.isfinite(a))
    assert all(np.isfinite(v) for v in t.psd_scale_m4.values())
    json.dumps(t.manifest, allow_nan=False)  # the manifest is valid JSON: no NaN/Inf either


#: brdf.smith_G is Walter's rational fit of Beckmann's Λ (as Cycles); the exact erf form differs by ≤ 0.4 % per
#: direction (tests/test_brdf_references.py), so glossy values held to the written-out form agree to this.
GLOSSY_RTOL = 8e-3


def beckmann_schlick_analytic(wi, wo, alpha, r0):
    """Glossy term written out from its definitions: D from Beckmann's slope density, Schlick's F,
    the height-correlated G2 = 1/(1 + Λi + Λo) with Beckmann's exact Λ (Heitz 2014 eq. 80), not brdf.py's."""
    h = (wi + wo) / np.linalg.norm(wi + wo)
    c = h[2]
    d = np.exp(-(1 - c * c) / (c * c) / alpha**2) / (np.pi * alpha**2 * c**4)
    f = r0 + (1 - r0) * (1 - np.dot(wo, h)) ** 5

    def lam(cos_t):
        if cos_t >= 1.0:
            return 0.0
        a = cos_t / (alpha * np.sqrt(1.0 - cos_t * cos_t))
        return 0.0 if a > 30 else 0.5 * (math.erf(a) - 1.0) + math.exp(-a * a) / (2.0 * a * math.sqrt(math.pi))

    g = 1.0 / (1.0 + lam(wi[2]) + lam(wo[2]))
    return d * g * f / (4 * wi[2] * wo[2])


def beckmann_dielectric_analytic(wi, wo, alpha, n1, n2):
    """The default glossy written out: D by hand, the exact Fresnel reflectance at wo·h, G from the module."""
    h = (wi + wo) / np.linalg.norm(wi + wo)
    r0 = brdf.r0_from_ior(n1, n2)
    schlick = r0 + (1 - r0) * (1 - np.dot(wo, h)) ** 5
    return beckmann_schlick_analytic(wi, wo, alpha, r0) / schlick * brdf.fresnel_dielectric(np.dot(wo, h), n1, n2)


@pytest.fixture(scope="module")
def grating_tables():
    return build_tables(grating(), P)


unit_upper = st.tuples(st.floats(0.0, 90.0), st.floats(0.0, 360.0))


# --- angles ------------------------------------------------------------------------------------------
class TestAngles:
    @pytest.mark.parametrize("theta", [89.0, 89.999, 90.0])
    def test_grazing_incidence_and_view_finite_and_bounded(self, grating_tables, theta):
        t = grating_tables
        for wi, wo in [
            (brdf.direction(theta, 0), brdf.direction(30, 180)),
            (brdf.direction(30, 0), brdf.direction(theta, 180)),
            (brdf.direction(theta, 0), brdf.direction(theta, 180)),
            (brdf.direction(theta, 0), brdf.direction(theta, 90)),
        ]:
            rho = brdf.diffraction_per_sr(t, wi, wo, LAM)
            spec = brdf.glossy_per_sr(t, wi, wo)
            rend = brdf.rendered_rgb_per_sr(t, wi, wo, lam_step_nm=20.0)
            assert np.all(np.isfinite(rho)) and np.isfinite(spec) and np.all(np.isfinite(rend))
            assert np.all(rho >= 0) and spec >= 0 and np.all(rend >= 0)

    @FUZZ
    @given(a=unit_upper, b=unit_upper, lam=st.floats(380.0, 780.0))
    def test_grazing_bound_q4_form(self, a, b, lam):
        """ρ/PSD · cosθi · cosθo ≤ 4π²(n1/λ)⁴ · F · 16/4 for every pair (q⁴ ≤ 16), grazing included."""
        wi, wo = brdf.direction(*a), brdf.direction(*b)
        n1, n2 = 1.33, 1.56
        fac = brdf.diffraction_factor(wi, wo, [lam], n1, n2)[0]
        ci, co = max(wi[2], 0.0), max(wo[2], 0.0)
        bound = 4 * np.pi**2 * (n1 / (lam * 1e-9)) ** 4 * 4.0
        assert np.isfinite(fac) and fac >= 0
        assert fac * ci * co <= bound * (1 + 1e-12)

    @pytest.mark.parametrize("model", brdf.MODELS)
    def test_retro_reflection_matches_analytic(self, grating_tables, model):
        t = grating_tables.with_model(model).without_blur()  # the formula itself (the blur: test_hemisphere_blur)
        theta = 22.0  # probes |f| = 2 n1 sin θ/λ = 1/(400 nm) at λ = 400 nm (water)
        w = brdf.direction(theta, 0.0)
        lam = np.arange(380.0, 781.0, 20.0)
        rho = brdf.diffraction_per_sr(t, w, w, lam)
        f = -2 * t.n1 * w[:2][None, :] / (lam[:, None] * 1e-9)
        psd = t.psd_m4(f[:, 0], f[:, 1])
        c, s2, eps = w[2], 1 - w[2] ** 2, (t.n2 / t.n1) ** 2
        if model == "paper":
            # wi = wo: q = 2, cos θh = 1, Schlick = R0, geometry 16/(4 cos²θ).
            g = t.r0 * 16 / (4 * c**2)
        else:
            # Retro-reflection is φ = 180° from specular: Q = ½(Q_ss + Q_pp), Stover eq. 5.14 written out.
            b = np.sqrt(eps - s2)
            q_ss = (eps - 1) ** 2 / (c + b) ** 4
            q_pp = (eps - 1) ** 2 * (b * b + eps * s2) ** 2 / (eps * c + b) ** 4
            g = 4 * c * c * 0.5 * (q_ss + q_pp)
        k = t.n1 / (lam * 1e-9)
        # Rayleigh–Rice: 16π²/λ'⁴ (λ' = λ/n1); the paper: its (w/λ)² · F/(R0 w²), a λ⁻² weight, at the
        # dimension of 4π² k⁴ at λ_ref = 550 nm.
        weight = k**4 if model == "rayleigh-rice" else k**2 * (t.n1 / 550e-9) ** 2
        expected = 4 * np.pi**2 * weight * g * psd
        np.testing.assert_allclose(rho, expected, rtol=1e-12)
        assert np.any(rho > 0)
        if model == "paper":
            np.testing.assert_allclose(brdf.glossy_per_sr(t, w, w), beckmann_schlick_analytic(w, w, t.glossy_alpha, t.r0), rtol=GLOSSY_RTOL)

    @pytest.mark.parametrize("theta", [0.0, 30.0, 60.0, 89.0])
    def test_mirror_configuration(self, grating_tables, theta):
        t = grating_tables
        wi, wo = brdf.direction(theta, 0), brdf.direction(theta, 180)
        # s = 0 probes f = 0, outside every band: no diffraction.
        assert np.all(brdf.diffraction_per_sr(t, wi, wo, LAM) == 0.0)
        np.testing.assert_allclose(
            brdf.glossy_per_sr(t.with_model("paper"), wi, wo),
            beckmann_schlick_analytic(wi, wo, t.glossy_alpha, t.r0),
            rtol=GLOSSY_RTOL,
        )
        # Default: the exact dielectric reflectance at wo·h (= cos θ at the mirror direction).
        exact = beckmann_schlick_analytic(wi, wo, t.glossy_alpha, t.r0) / brdf.fresnel_schlick(np.cos(np.radians(theta)), t.r0)
        np.testing.assert_allclose(
            brdf.glossy_per_sr(t, wi, wo), exact * brdf.fresnel_dielectric(np.cos(np.radians(theta)), t.n1, t.n2), rtol=GLOSSY_RTOL
        )

    def test_normal_incidence_factor_is_analytic(self):
        n = np.array([0.0, 0.0, 1.0])
        for n1, n2 in [(1.0, 1.56), (1.33, 1.56), (1.56, 1.0), (1.0, 4.0)]:
            fac = brdf.diffraction_factor(n, n, LAM, n1, n2)
            expected = 4 * np.pi**2 * (n1 / (LAM * 1e-9)) ** 4 * ((n1 - n2) / (n1 + n2)) ** 2 * 4.0
            np.testing.assert_allclose(fac, expected, rtol=1e-12)

    @pytest.mark.parametrize("z", [-0.0, -1e-300, -1e-12, -1e-6, -0.5])
    def test_just_below_horizon_gives_zero_not_nan(self, grating_tables, z):
        t = grating_tables
        below = np.array([np.sqrt(1 - z * z), 0.0, z])
        above = brdf.direction(30, 180)
        for wi, wo in [(below, above), (above, below), (below, below)]:
            rho = brdf.diffraction_per_sr(t, wi, wo, LAM)
            spec = brdf.glossy_per_sr(t, wi, wo)
            rend = brdf.rendered_rgb_per_sr(t, wi, wo)
            assert np.all(rho == 0.0) and spec == 0.0 and np.all(rend == 0.0)
            assert np.all(brdf.microfacet_eval(wi, wo, np.array([0.0, 0.0, 1.0]), 0.1) == 0.0)

    @pytest.mark.parametrize("theta", [89.9, 89.999999, 90.0])
    def test_w_to_zero_opposite_grazing(self, grating_tables, theta):
        """wi ≈ −wo along the horizon: q = |wi + wo| → 0, half vector undefined."""
        t = grating_tables
        wi, wo = brdf.direction(theta, 0), brdf.direction(theta, 180.0 + 1e-9)
        wi2, wo2 = np.array([1.0, 0, 1e-300]), np.array([-1.0, 0, 1e-300])
        for a, b in [(wi, wo), (wi2, wo2)]:
            assert np.all(np.isfinite(brdf.diffraction_per_sr(t, a, b, LAM)))
            assert np.isfinite(brdf.glossy_per_sr(t, a, b))
            assert np.all(np.isfinite(brdf.rendered_rgb_per_sr(t, a, b)))


# --- media -------------------------------------------------------------------------------------------
class TestMedia:
    def test_fresnel_equal_indices_exactly_zero_even_grazing(self):
        c = np.array([0.0, 1e-300, 1e-8, 0.5, 1.0])
        for n in (1.0, 1.33, 1.56, 4.0):
            assert np.all(brdf.fresnel_dielectric(c, n, n) == 0.0)

    def test_equal_indices_reflect_nothing_paper_schlick_analytic(self):
        """n1 = n2: no interface, so the default model reflects exactly nothing, grazing included;
        the paper's Schlick still reflects (1 − cos)⁵ (DESIGN.md §1), kept as the paper wrote it."""
        t = build_tables(grating(), P.replace(medium_ior=1.56, material_ior=1.56))
        assert t.r0 == 0.0
        paper = t.with_model("paper")
        rng = np.random.default_rng(3)
        pairs = [(brdf.direction(89.9, 0), brdf.direction(89.99, 180)), (brdf.direction(90, 0), brdf.direction(90, 180))]
        for _ in range(50):
            pairs.append((brdf.direction(rng.uniform(0, 90), rng.uniform(0, 360)), brdf.direction(rng.uniform(0, 90), rng.uniform(0, 360))))
        for wi, wo in pairs:
            assert np.all(brdf.diffraction_per_sr(t, wi, wo, LAM) == 0.0)
            assert np.all(brdf.rendered_diffraction_rgb_per_sr(t, wi, wo, lam_step_nm=40.0) == 0.0)
            assert brdf.glossy_per_sr(t, wi, wo) == 0.0
            assert np.all(brdf.material_rgb_per_sr(t, wi, wo) == 0.0)
            spec = brdf.glossy_per_sr(paper, wi, wo)
            assert np.isfinite(spec)
            if wi[2] > 1e-3 and wo[2] > 1e-3:
                np.testing.assert_allclose(spec, beckmann_schlick_analytic(wi, wo, t.glossy_alpha, 0.0), rtol=GLOSSY_RTOL, atol=1e-300)
        # Grazing mirror with n1 = n2 too (the formula is 0/0 there).
        g1, g2 = brdf.direction(90, 0), brdf.direction(90, 180)
        assert np.all(brdf.diffraction_factor(g1, g2, LAM, 1.56, 1.56) == 0.0)

    def test_total_internal_reflection(self):
        n1, n2 = 1.56, 1.0
        crit = np.sqrt(1 - (n2 / n1) ** 2)  # cos of the critical angle
        c = np.linspace(0, 1, 101)
        f = brdf.fresnel_dielectric(c, n1, n2)
        assert np.all(np.isfinite(f)) and np.all((f >= 0) & (f <= 1))
        assert np.all(f[c < crit - 1e-9] == 1.0)
        assert f[-1] == pytest.approx(((n1 - n2) / (n1 + n2)) ** 2)
        t = build_tables(grating(), P.replace(medium_ior=n1, material_ior=n2))
        assert_tables_finite(t)
        assert t.r0 == pytest.approx(((n1 - n2) / (n1 + n2)) ** 2)

    @pytest.mark.parametrize("n1, n2", [(1.0, 1.56), (1.0, 4.0), (4.0, 1.0), (1.0, 1.0)])
    def test_extreme_indices_finite(self, n1, n2):
        t = build_tables(grating(), P.replace(medium_ior=n1, material_ior=n2))
        assert_tables_finite(t)
        f = brdf.fresnel_dielectric(np.linspace(0, 1, 11), n1, n2)
        assert np.all((f >= 0) & (f <= 1))
        wi, wo = brdf.direction(70, 0), brdf.direction(20, 180)
        assert np.all(np.isfinite(brdf.brdf_rgb_per_sr(t, wi, wo, LAM)))


# --- spectra and bands -------------------------------------------------------------------------------
class TestSpectraAndBands:
    @pytest.mark.parametrize("value", [0.0, 3e-7])
    def test_zero_power_band_flat_scan(self, value):
        t = build_tables(make_heightfield(np.full((128, 128), value), 25e-9), P)
        assert_tables_finite(t)
        assert np.all(t.spectrum == 0) and np.all(t.alias == 0) and np.all(t.direct == 0)
        assert t.psd_scale_m4 == {"physical": 0.0, "relative": 0.0}
        assert t.manifest["diffraction_visible"] is False
        wi, wo = brdf.direction(40, 0), brdf.direction(40, 180)
        assert np.all(brdf.diffraction_per_sr(t, wi, wo, LAM) == 0.0)
        assert np.all(brdf.rendered_diffraction_rgb_per_sr(t, wi, wo) == 0.0)
        # Glossy intact: exactly the analytic highlight.
        spec = beckmann_dielectric_analytic(wi, wo, t.glossy_alpha, t.n1, t.n2)
        np.testing.assert_allclose(brdf.brdf_rgb_per_sr(t, wi, wo, LAM), [spec] * 3, rtol=GLOSSY_RTOL)

    @pytest.mark.parametrize(
        "mu, sigma", [(20e-9, 5e-9), (49e-9, 0.0), (50e-6, 5e-6), (10e-6, 0.0)], ids=["above-nyquist", "nyquist-s0", "below-fundamental", "fund-s0"]
    )
    def test_band_outside_scan_names_period_mean(self, mu, sigma):
        with pytest.raises(UserError, match="period-mean"):
            build_tables(grating(), P.replace(period_mean_m=mu, period_std_m=sigma))

    @pytest.mark.parametrize("filt", ["ideal", "gaussian", "butterworth"])
    def test_sigma_zero_keeps_the_period(self, filt):
        # The structure's own power: without the scattering blur, which spreads it by σ_f ≈ 0.15 /µm.
        t = build_tables(grating(), P.replace(period_std_m=0.0, filter=filt, scatter_blur=0.0))
        assert_tables_finite(t)
        assert t.spectrum.sum() > 0 and t.manifest["diffraction_visible"] is True
        fxy, psd, _ = t.nonzero_texels()
        near = np.abs(np.hypot(fxy[:, 0], fxy[:, 1]) - 1 / 400e-9) < 0.2 / 400e-9
        assert psd[near].sum() > 0.99 * psd.sum()  # the power sits at the grating's period

    @pytest.mark.parametrize("sigma", [400e-9, 600e-9, 4e-6])
    def test_sigma_at_least_mu_refused(self, sigma):
        """σ ≥ μ leaves the band 1/(μ+σ)…1/(μ−σ) without an upper edge: refused by
        the one rule the CLI and the panel share (precompute.limits.check_band)."""
        with pytest.raises(UserError, match="period-std: σ = .* must be below the period mean"):
            P.replace(period_std_m=sigma)

    def test_sigma_at_least_detected_mu_refused(self):
        """The same rule when μ is detected from the scan (grating of 400 nm)."""
        with pytest.raises(UserError, match=r"must be below the period mean μ = 40\d nm \(period-mean \(detected\)\)"):
            build_tables(grating(), BuildParams(medium_ior=1.33, period_std_m=500e-9, resolution=64))

    def test_band_limits_unbounded_edge_still_capped(self):
        """band_limits itself still returns inf for kσ ≥ μ (the caller caps it)."""
        from structcolor.precompute.filters import band_limits

        assert band_limits(400e-9, 400e-9)[1] == np.inf

    def test_single_bright_texel_delta_spectrum(self):
        w = np.zeros((32, 32))
        w[7, 19] = 1.0
        table = build_alias_table(w).reshape(-1, 3)
        k = 7 * 32 + 19
        # Whatever (u1, u2): keep → k itself, else its alias; both must be k.
        kept_other = (table[:, 0] > 0) & (np.arange(table.shape[0]) != k)
        assert not kept_other.any()
        assert np.all(table[:, 1] == k) and table[k, 0] == 1.0
        assert table[k, 2] == 1.0 and table[:, 2].sum() == 1.0

    @pytest.mark.parametrize(
        "weights",
        [
            np.logspace(-30, 0, 64).reshape(8, 8),
            np.full((8, 8), 1e308),
            np.array([[1e308, 1e308], [1.0, 0.0]]),
            np.array([[5e-324, 1e-320], [0.0, 2e-310]]),
            np.array([[1.0, 1e-300], [0.0, 0.0]]),
        ],
        ids=["1e-30..1", "all-1e308", "1e308-and-1", "denormals", "1-and-1e-300"],
    )
    def test_alias_table_dynamic_range(self, weights):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("error")
            table = build_alias_table(weights)
        assert np.all(np.isfinite(table))
        flat = table.reshape(-1, 3).astype(np.float64)
        w = weights.ravel() / weights.max()
        p = w / w.sum()
        np.testing.assert_allclose(flat[:, 2], p, rtol=1e-5, atol=1e-7)
        assert_alias_exact(flat, p)

    @FUZZ
    @given(
        w=st.lists(st.one_of(st.just(0.0), st.floats(1e-300, 1e300), st.floats(5e-324, 1e-307)), min_size=16, max_size=16)
    )
    def test_alias_table_with_zeros_never_returns_them(self, w):
        weights = np.array(w).reshape(4, 4)
        flat = build_alias_table(weights).reshape(-1, 3).astype(np.float64)
        assert np.all(np.isfinite(flat))
        if weights.max() == 0:
            assert np.all(flat == 0)
            return
        p = weights.ravel() / weights.max()
        assert_alias_exact(flat, p / p.sum())


def assert_alias_exact(flat: np.ndarray, p: np.ndarray) -> None:
    """Exact probability of each outcome from the table equals p; zero-weight texels never come out."""
    m = flat.shape[0]
    got = np.zeros(m)
    for k in range(m):
        keep = float(np.clip(flat[k, 0], 0, 1))
        got[k] += keep / m
        got[int(flat[k, 1])] += (1 - keep) / m
    assert np.all(got[p == 0] == 0)
    np.testing.assert_allclose(got, p, atol=1e-6)


# --- scans -------------------------------------------------------------------------------------------
class TestScans:
    def test_holes_and_dropout_lines(self):
        g = grating()
        h = g.heights_m.copy()
        h[10:20, 30:50] = np.nan
        h[60] = np.inf
        h[:, 5] = -np.inf
        hf = make_heightfield(h, 25e-9)
        assert np.all(np.isnan(hf.heights_m[~hf.valid]))
        assert hf.invalid_count == 10 * 20 + 128 + 127
        t = build_tables(hf, P)
        assert_tables_finite(t)
        assert t.manifest["scan"]["invalid_count"] == hf.invalid_count and t.spectrum.sum() > 0
        ref = build_tables(g, P)
        # The grating's peak is where it was.
        assert np.unravel_index(np.argmax(t.spectrum), t.spectrum.shape) in {
            np.unravel_index(i, ref.spectrum.shape) for i in np.argsort(ref.spectrum, axis=None)[-4:]
        }

    @pytest.mark.parametrize("scale", [1e9, 1e6])
    def test_heights_in_wrong_unit_refused(self, scale):
        hf = make_heightfield(grating().heights_m * scale, 25e-9)
        with pytest.raises(UserError, match="implausible"):
            build_tables(hf, P)

    @pytest.mark.parametrize("shape", [(128, 128), (127, 101)])
    def test_tilt_and_offset_are_levelled_away(self, shape):
        h0 = grating().heights_m[: shape[0], : shape[1]]
        y, x = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
        base = build_tables(make_heightfield(h0, 25e-9), P)
        for tilt in [(1e-9, 2e-9, 5e-6), (-3e-8, 0.0, -1e-7)]:
            t = build_tables(make_heightfield(h0 + tilt[0] * x + tilt[1] * y + tilt[2], 25e-9), P)
            np.testing.assert_allclose(t.spectrum, base.spectrum, rtol=1e-6, atol=1e-9 * base.spectrum.max())
            assert t.psd_scale_m4["physical"] == pytest.approx(base.psd_scale_m4["physical"], rel=1e-6)

    @pytest.mark.parametrize("holes", [False, True])
    def test_level_plane_is_the_least_squares_plane(self, holes):
        """Both paths of level_plane (complete scan, masked scan) against a design-matrix lstsq."""
        from structcolor.precompute.heightfield import level_plane

        rng = np.random.default_rng(3)
        h = rng.normal(size=(37, 53)) * 1e-9 + 4e-9 * np.arange(53)[None, :] / 53 - 7e-9 * np.arange(37)[:, None] / 37 + 2e-8
        if holes:
            h[rng.random(h.shape) < 0.1] = np.nan
            h[5] = np.nan  # a dropout line
        hf = make_heightfield(h, 25e-9)
        out = level_plane(hf).heights_m
        v = hf.valid
        yy, xx = np.nonzero(v)
        design = np.stack([np.ones(yy.size), xx, yy], axis=1)
        coef = np.linalg.lstsq(design, h[v], rcond=None)[0]
        np.testing.assert_allclose(out[v], h[v] - design @ coef, atol=1e-15)
        assert np.isnan(out[~v]).all() and np.array_equal(np.isnan(out), ~v)

    @pytest.mark.parametrize("shape", [(1, 256), (256, 1), (2, 256), (256, 3), (1, 1), (3, 5)])
    @pytest.mark.parametrize("period", [400e-9, None])
    def test_degenerate_thin_scans_error_or_finite(self, shape, period):
        hf = make_heightfield(np.random.default_rng(0).normal(size=shape) * 1e-8, 25e-9)
        try:
            t = build_tables(hf, P.replace(period_mean_m=period))
        except UserError as exc:  # a single row or column is refused as such before any period is looked for
            assert "period-mean" in str(exc) or ("at least 2 rows" in str(exc) and min(shape) == 1)
        else:
            assert_tables_finite(t)

    def test_non_square_pixels_and_odd_sizes(self):
        g = grating()
        for h, px in [(g.heights_m, (25e-9, 50e-9)), (g.heights_m[:127, :101], 25e-9), (g.heights_m[:99, :], (25e-9, 25e-9))]:
            t = build_tables(make_heightfield(h, px), P)
            assert_tables_finite(t)
            assert t.spectrum.sum() > 0

    def test_8000_square_refused_before_allocating(self):
        huge = np.broadcast_to(np.float32(0.0), (8000, 8000))  # no 8000² buffer behind it
        assert huge.size > MAX_PIXELS
        with pytest.raises(UserError, match="8000x8000"):
            make_heightfield(huge, 1e-9)

    def test_8000_square_npy_refused_by_cli_without_reading_it(self, tmp_path):
        path = tmp_path / "huge.npy"
        m = np.lib.format.open_memmap(path, mode="w+", dtype=np.float64, shape=(8000, 8000))  # sparse file
        del m
        code = (
            "import resource, subprocess, sys;"
            f"r = subprocess.run([{CLI!r}, 'info', {str(path)!r}, '--pixel-size', '5nm'], capture_output=True, text=True);"
            "print(r.returncode); print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.stderr.write(r.stderr)"
        )
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        rc, rss_kb = (int(v) for v in r.stdout.split())
        assert rc == 2 and "huge.npy" in r.stderr and "8000x8000" in r.stderr and r.stderr.count("\n") == 1
        assert rss_kb < 300_000, f"peak RSS {rss_kb} kB: the 512 MB array was read before refusing"


# --- fuzzed NaN/Inf sweep ----------------------------------------------------------------------------
class TestFuzzedSweep:
    @FUZZ
    @given(
        a=unit_upper,
        b=unit_upper,
        lam=st.floats(380.0, 780.0),
        n1=st.floats(1.0, 4.0),
        n2=st.floats(1.0, 4.0),
    )
    def test_reference_values_finite(self, grating_tables, a, b, lam, n1, n2):
        wi, wo = brdf.direction(*a), brdf.direction(*b)
        fac = brdf.diffraction_factor(wi, wo, [lam], n1, n2)
        assert np.all(np.isfinite(fac)) and np.all(fac >= 0)
        f = brdf.fresnel_dielectric(np.sum((wi + wo) ** 2) ** 0.5 / 2, n1, n2)
        assert np.isfinite(f) and 0 <= f <= 1
        # n1 = n2 (which the drawn pair almost never is): no interface, nothing diffracted
        assert np.all(brdf.diffraction_factor(wi, wo, [lam], n1, n1) == 0)
        t = grating_tables
        assert np.all(np.isfinite(brdf.diffraction_per_sr(t, wi, wo, [lam])))
        assert np.isfinite(brdf.specular_per_sr(wi, wo, t.glossy_alpha, n1, n2))
        assert np.all(np.isfinite(brdf.rendered_rgb_per_sr(t, wi, wo, lam_step_nm=40.0)))

    @settings(max_examples=12, deadline=None)
    @given(
        ny=st.integers(8, 48),
        nx=st.integers(8, 48),
        px_nm=st.floats(10.0, 60.0),
        aspect=st.sampled_from([1.0, 0.5, 2.0]),
        rms_nm=st.sampled_from([0.0, 1e-12, 1.0, 50.0]),
        holes=st.booleans(),
        n1=st.floats(1.0, 4.0),
        n2=st.floats(1.0, 4.0),
        sigma_frac=st.sampled_from([0.0, 0.3, 0.6, 0.95]),
        seed=st.integers(0, 2**16),
    )
    def test_tables_finite_on_small_random_scans(self, ny, nx, px_nm, aspect, rms_nm, holes, n1, n2, sigma_frac, seed):
        rng = np.random.default_rng(seed)
        h = rng.normal(size=(ny, nx)) * rms_nm * 1e-9
        if holes:
            h[rng.random((ny, nx)) < 0.2] = np.nan
            h[0, 0] = 0.0
        px = (px_nm * 1e-9, px_nm * 1e-9 * aspect)
        mu = 6 * px_nm * 1e-9
        params = P.replace(period_mean_m=mu, period_std_m=sigma_frac * mu, medium_ior=n1, material_ior=n2, resolution=16, direct_resolution=16)
        try:
            t = build_tables(make_heightfield(h, px), params)
        except UserError as exc:
            assert "period-mean" in str(exc)
            return
        assert_tables_finite(t)
        wi, wo = brdf.direction(60, 0), brdf.direction(20, 180)
        assert np.all(np.isfinite(brdf.brdf_rgb_per_sr(t, wi, wo, LAM)))
        assert np.all(np.isfinite(brdf.rendered_rgb_per_sr(t, wi, wo, lam_step_nm=40.0)))


# --- bad input ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def files(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("bad")
    np.save(d / "ok.npy", grating(64).heights_m)
    raw = (d / "ok.npy").read_bytes()
    (d / "truncated.npy").write_bytes(raw[: len(raw) // 2])
    (d / "corrupt.npy").write_bytes(raw[:10] + b"\xff" * 200)
    (d / "empty.npy").write_bytes(b"")
    (d / "empty.gwy").write_bytes(b"")
    (d / "garbage.gwy").write_bytes(b"GWYPjunk" * 20)
    (d / "text.txt").write_text("1 2 3\n4 five 6\n")
    np.save(d / "three_d.npy", np.zeros((4, 4, 2)))
    return d


class TestBadInput:

    @pytest.mark.parametrize(
        "name, needle",
        [
            ("truncated.npy", "truncated.npy"),
            ("corrupt.npy", "corrupt.npy"),
            ("empty.npy", "empty"),
            ("empty.gwy", "empty"),
            ("garbage.gwy", "garbage.gwy"),
            ("text.txt", "text.txt"),
            ("three_d.npy", "2-D"),
        ],
    )
    def test_damaged_files_exit_2_one_line(self, files, name, needle, cli):
        for cmd in (("info",), ("build", "-o", str(files / "out"))):
            assert_one_line_error(cli(*cmd, str(files / name), "--pixel-size", "25nm"), needle)
        assert not (files / "out").exists()

    def test_wrong_channel_name(self, afm_dir, cli):
        for name in ("SciFiDatasets__GwiddionReader_chip.gwy", "SciFiDatasets__GwiddionReader_chip.gsf"):
            if not (afm_dir / name).is_file():
                pytest.skip(f"{name} missing")
            assert_one_line_error(cli("info", str(afm_dir / name), "--channel", "NoSuchChannel"), "NoSuchChannel")

    @pytest.mark.parametrize(
        "extra, needle",
        [
            (("--period-mean", "400nm", "--period-std", "-1nm"), "--period-std"),
            (("--period-mean", "10nm"), "period-mean"),
            (("--period-mean", "1mm"), "period-mean"),
            (("--period-mean", "400nm", "--material-ior", "9"), "material-ior"),
            (("--period-mean", "400nm", "--medium", "0.5"), "medium"),
            (("--period-mean", "400nm", "--resolution", "8"), "resolution"),
        ],
    )
    def test_bad_parameters_exit_2_naming_them(self, files, extra, needle, cli):
        assert_one_line_error(cli("build", str(files / "ok.npy"), "--pixel-size", "25nm", "-o", str(files / "o2"), *extra), needle)

    def test_failed_rebuild_keeps_old_folder(self, tmp_path, monkeypatch):
        out = tmp_path / "tables"
        old = build_tables(grating(), P)
        write_tables(old, out)
        before = {p.name: p.read_bytes() for p in out.iterdir()}
        new = build_tables(grating(), P.replace(period_std_m=50e-9))
        from structcolor.precompute import table_io  # write_tables' own module

        real = table_io._write_exr
        calls = {"n": 0}

        def flaky(path, data):
            calls["n"] += 1
            if calls["n"] == 3:
                raise OSError("disk full (simulated)")
            real(path, data)

        monkeypatch.setattr(table_io, "_write_exr", flaky)
        with pytest.raises(UserError, match=r"tables/rgb_weights\.exr: cannot write \(disk full \(simulated\)\)"):
            write_tables(new, out)
        assert calls["n"] == 3
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
        assert sorted(p.name for p in tmp_path.iterdir()) == ["tables"]  # no temporary left behind
        back = load_tables(out)
        np.testing.assert_array_equal(back.spectrum, old.spectrum.astype(np.float32))
        assert back.manifest["band"]["period_std_m"] == pytest.approx(100e-9)

    def test_flat_scan_builds_and_writes_via_cli(self, tmp_path, cli):
        """A flat scan has no detected period (NaN): the manifest must still be strict JSON."""
        np.save(tmp_path / "flat.npy", np.zeros((64, 64)))
        out = tmp_path / "tables"
        r = cli("build", str(tmp_path / "flat.npy"), "--pixel-size", "25nm", "--period-mean", "400nm", "-o", str(out), "--json")
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["diffraction_visible"] is False
        back = load_tables(out)
        assert back.manifest["detected"]["period_m"] is None and np.all(back.spectrum == 0)
