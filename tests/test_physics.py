"""The NumPy reference against theory that no one here wrote.

Grating equation, Bessel efficiencies of a sinusoidal phase grating (scipy's
J1), Bennett–Porteus total integrated scatter, reciprocity, and the paper's
air/water claims for T = 190 and 225 nm.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from scipy.special import j1

from structcolor.precompute import brdf
from structcolor.precompute.params import BuildParams
from structcolor.precompute.synthetic import egg_sac_like, random_rough, sinusoidal_grating
from structcolor.precompute.tables import build_tables

# Spectra of ideal gratings: no layer blur, no coherence window, no incoherent-scattering blur.
SHARP = dict(layers_sigma_per_um=0.0, coherence_fwhm_m=float("inf"), resolution=1024, scatter_blur=0.0)


@functools.lru_cache(maxsize=None)
def grating_tables(period_m: float, amplitude_m: float, n1: float = 1.0, size_px: int = 1024, px_per_period: int = 16):
    """Tables of a sinusoidal grating (cached: several tests share one)."""
    hf = sinusoidal_grating(period_m, amplitude_m, size_px=size_px, pixel_m=period_m / px_per_period)
    kw: dict = {}
    params = BuildParams(period_mean_m=period_m, period_std_m=0.1 * period_m, medium_ior=n1, **{**SHARP, **kw})
    return build_tables(hf, params, units="physical")


def first_order_efficiency(tables, wi, lam_nm: float, sign: float = 1.0) -> float:
    """∫ ρ_d cos θo dωo over one diffraction peak (texels on the side ``sign·f_x > 0``).

    Uses the texel-exact change of variables dωo cos θo = (λ/n1)² d²f.
    """
    fxy, psd, cell = tables.nonzero_texels()
    side = sign * fxy[:, 0] > 0
    fxy = fxy[side]
    scale = lam_nm * 1e-9 / tables.n1
    xy = -wi[:2] - scale * fxy
    ok = np.sum(xy * xy, axis=1) < 1
    wo = np.concatenate([xy[ok], np.sqrt(1 - np.sum(xy[ok] ** 2, axis=1))[:, None]], axis=1)
    rho = brdf.diffraction_per_sr(tables, wi, wo, [lam_nm])[:, 0]
    return float(np.sum(rho) * scale * scale * cell)


class TestGratingEquation:
    """Peaks sit where n1 (sin θm − sin θi) = m λ / T says (in plane, m = ±1)."""

    @pytest.mark.parametrize(
        "period_nm, lam_nm, n1, theta_i",
        [(600.0, 500.0, 1.0, 0.0), (600.0, 450.0, 1.33, 30.0), (1000.0, 650.0, 1.0, 45.0), (230.0, 420.0, 1.33, 60.0)],
    )
    def test_peak_direction(self, period_nm, lam_nm, n1, theta_i):
        tables = grating_tables(period_nm * 1e-9, 10e-9, n1)
        wi = brdf.direction(theta_i, 180.0)  # light on the −X side
        # Scan view directions in the XZ plane: x = sin θo cos φo from −1 to 1.
        x = np.linspace(-0.999, 0.999, 20001)
        wo = np.stack([x, np.zeros_like(x), np.sqrt(1 - x * x)], axis=1)
        rho = brdf.diffraction_per_sr(tables, wi, wo, [lam_nm])[:, 0]
        assert rho.max() > 0
        # The spectrum seen along the line (ρ without its smooth factors): its
        # centroid is the peak; the geometry factor would bias a plain argmax.
        psd = rho / np.maximum(brdf.diffraction_factor(wi, wo, [lam_nm], n1, tables.n2)[:, 0], 1e-300)
        # Theory: x_m = sin θi + m λ/(n1 T) (wi_x = −sin θi, so −(wi_x + x) = ∓ λ/(n1 T)).
        predicted = [np.sin(np.radians(theta_i)) + m * lam_nm / (n1 * period_nm) for m in (-1, 1)]
        predicted = [p for p in predicted if abs(p) < 0.98]
        assert predicted
        # Resolution in x: the coarser of the scan's FFT step and the table texel, times λ/n1.
        df = max(max(tables.manifest["scan"]["pixel_size_m"]) and 1.0 / (tables.manifest["scan"]["shape"][1] * tables.manifest["scan"]["pixel_size_m"][1]), tables.texel_per_m)
        tol = 0.5 * df * lam_nm * 1e-9 / n1
        for p in predicted:
            window = np.abs(x - p) < 0.05
            centroid = np.sum(x[window] * psd[window]) / np.sum(psd[window])
            assert abs(centroid - p) < tol, (centroid, p, tol)
            assert psd[window].max() > 1e3 * np.median(psd[~window] + 1e-300)


class TestPhaseGratingEfficiency:
    """First-order efficiency equals R (β/2)², the small-β limit of R J₁²(β)."""

    @pytest.mark.parametrize("amplitude_nm", [5.0, 20.0, 40.0])
    def test_first_order_against_bessel(self, amplitude_nm):
        period, lam, n1 = 5e-6, 500.0, 1.0
        tables = grating_tables(period, amplitude_nm * 1e-9, n1, size_px=512)
        wi = brdf.direction(0.0, 0.0)
        eta = first_order_efficiency(tables, wi, lam)
        sin_m = lam * 1e-9 / (n1 * period)
        cos_m = np.sqrt(1 - sin_m**2)
        beta = 2 * np.pi * n1 / (lam * 1e-9) * (1 + cos_m) * amplitude_nm * 1e-9 / 2
        # Fresnel at the half-vector of the first order.
        r = float(brdf.fresnel_dielectric(np.sqrt((1 + cos_m) / 2), n1, tables.n2))
        first_order_theory = r * (beta / 2) ** 2
        np.testing.assert_allclose(eta, first_order_theory, rtol=0.03)
        # The drift from the full phasor grows as theory says: (β/2)² / J₁(β)².
        drift = (beta / 2) ** 2 / j1(beta) ** 2
        np.testing.assert_allclose(eta / (r * j1(beta) ** 2), drift, rtol=0.03)
        if beta < 0.2:
            assert drift < 1.02

    def test_drift_near_beta_0_6_is_about_ten_percent(self):
        beta = 0.6
        assert 1.08 < (beta / 2) ** 2 / j1(beta) ** 2 < 1.11


def test_bennett_porteus_total_integrated_scatter():
    """TIS = R (4π σ n1/λ)² at normal incidence when all scatter propagates."""
    hf = random_rough(2e-9, 2e-6, size_px=512, pixel_m=100e-9)
    lam = 550.0
    # σ just below μ (σ < μ is the one band rule): the upper edge 1/(μ−σ) lies far above
    # Nyquist, so the band is every frequency above 1/(2μ), as an open band would be.
    params = BuildParams(period_mean_m=20e-6, period_std_m=0.999 * 20e-6, medium_ior=1.0, **SHARP)
    tables = build_tables(hf, params, units="physical")
    wi = brdf.direction(0.0, 0.0)
    tis = first_order_efficiency(tables, wi, lam, 1.0) + first_order_efficiency(tables, wi, lam, -1.0)
    sigma2 = tables.manifest["band"]["band_variance_m2"]
    r = brdf.r0_from_ior(1.0, tables.n2)
    np.testing.assert_allclose(tis, r * (4 * np.pi * np.sqrt(sigma2) / (lam * 1e-9)) ** 2, rtol=0.03)
    # The PSD keeps the scan's variance through the windows (band covers nearly all of it).
    np.testing.assert_allclose(np.sqrt(sigma2), 2e-9, rtol=0.15)


@pytest.mark.parametrize("model", brdf.MODELS)
def test_reciprocity_on_egg_sac_tables(model):
    tables = build_tables(egg_sac_like(size_px=512, extent_m=24e-6), BuildParams(period_mean_m=230e-9, period_std_m=72e-9, medium_ior=1.33), model=model)
    rng = np.random.default_rng(3)
    th = rng.uniform(0, 85, size=(200, 2))
    ph = rng.uniform(-180, 180, size=(200, 2))
    a = brdf.direction(th[:, 0], ph[:, 0])
    b = brdf.direction(th[:, 1], ph[:, 1])
    lam = np.arange(380.0, 781.0, 20.0)
    # The first-order BRDF itself is reciprocal.
    bare = tables.without_blur()
    np.testing.assert_allclose(brdf.diffraction_per_sr(bare, a, b, lam), brdf.diffraction_per_sr(bare, b, a, lam), rtol=1e-12)
    np.testing.assert_allclose(brdf.glossy_per_sr(tables, a, b), brdf.glossy_per_sr(tables, b, a), rtol=1e-12)
    assert np.any(brdf.diffraction_per_sr(bare, a, b, lam) > 0)
    # The scattering blur: the paper's plain blur of the spectrum in s is reciprocal; the default spreads
    # each order about its exit and normalises it over the exits of its own incidence (energy kept per
    # order, hemisphere_blur), which is not: measured on these pairs, over each bright pair's brightest
    # value, median 4.2 %, 90th percentile 23 % (one direction within 15° of the horizon).
    x, y = brdf.diffraction_per_sr(tables, a, b, lam), brdf.diffraction_per_sr(tables, b, a, lam)
    peak = np.maximum(x, y).max(axis=1)
    bright = peak > 0.02 * peak.max()
    rel = np.abs(x - y).max(axis=1)[bright] / peak[bright]
    if model == "paper":
        assert rel.max() <= 1e-12
    else:
        assert np.median(rel) <= 0.06 and 0.0 < rel.max() < 1.0


class TestRayleighRiceFactor:
    """Q against the Fresnel equations and the small-perturbation limits (Stover ch. 5)."""

    @pytest.mark.parametrize("n1, n2", [(1.33, 1.56), (1.0, 1.56), (1.56, 1.33), (1.0, 3.5)])
    @pytest.mark.parametrize("theta", [0.0, 20.0, 45.0, 70.0, 85.0, 89.9])
    def test_specular_q_is_the_fresnel_reflectance(self, n1, n2, theta):
        """At specular Q = (r_s² + r_p²)/2 with r_s, r_p written out here (TIR included: Q = 1)."""
        wi, wo = brdf.direction(theta, 180.0), brdf.direction(theta, 0.0)
        c = np.cos(np.radians(theta))
        st2 = (n1 / n2) ** 2 * (1 - c * c)
        if st2 >= 1:
            expected = 1.0
        else:
            ct = np.sqrt(1 - st2)
            rs = (n1 * c - n2 * ct) / (n1 * c + n2 * ct)
            rp = (n1 * ct - n2 * c) / (n1 * ct + n2 * c)
            expected = 0.5 * (rs * rs + rp * rp)
        np.testing.assert_allclose(brdf.rayleigh_rice_q(wi, wo, n1, n2), expected, rtol=1e-9, atol=1e-15)

    def test_equal_indices_scatter_nothing(self):
        a, b = brdf.direction([10, 60, 89.9], [0, 50, 170]), brdf.direction([80, 30, 89.9], [90, -40, 10])
        assert np.all(brdf.rayleigh_rice_q(a, b, 1.4, 1.4) == 0.0)
        assert np.all(brdf.direct_geometry(a, b, 1.4, 1.4, "rayleigh-rice") == 0.0)

    def test_normal_incidence_matches_kirchhoff_and_is_azimuth_free(self):
        """Near normal incidence and exit both models give 16π²(n1/λ)⁴ R PSD (the scalar limit)."""
        wi = brdf.direction(0.0, 0.0)
        wo = brdf.direction(1e-3, [0.0, 45.0, 90.0, 200.0])
        rr = brdf.direct_geometry(wi, wo, 1.33, 1.56, "rayleigh-rice")
        r = brdf.r0_from_ior(1.33, 1.56)
        np.testing.assert_allclose(rr, 4 * r, rtol=1e-6)
        # Kirchhoff with the exact Fresnel would be F q⁴/(4 ci co) -> 4R; Schlick at θh = 0 is R0 = R too.
        np.testing.assert_allclose(brdf.direct_geometry(wi, wo, 1.33, 1.56, "paper"), 4 * r, rtol=1e-5)
        wo2 = brdf.direction(50.0, [0.0, 45.0, 90.0, 200.0])
        q = brdf.rayleigh_rice_q(wi, wo2, 1.33, 1.56)
        np.testing.assert_allclose(q, q[0], rtol=1e-12)

    @pytest.mark.parametrize("theta, kirchhoff_over_rcwa", [(45.0, 1.13), (60.0, 1.53), (75.0, 4.8), (85.0, 108.0), (88.0, 2766.0)])
    def test_grazing_retro_reflection_stays_bounded(self, theta, kirchhoff_over_rcwa):
        """At exact retro-reflection Rayleigh–Rice's g = 4 ci co Q falls to 0 at grazing (Q ≤ 2), while the
        Kirchhoff factor grows as 1/cos²: their ratio is what DESIGN.md §1 measured for Kirchhoff/RCWA
        with grcwa (1.13, 1.53, 4.8, 108, 2766 at 45–88°, water over 1.56)."""
        w = brdf.direction(theta, 0.0)
        g_rr = float(brdf.direct_geometry(w, w, 1.33, 1.56, "rayleigh-rice"))
        g_k = float(brdf.direct_geometry(w, w, 1.33, 1.56, "paper"))
        assert 0.0 < g_rr <= 8.0 * np.cos(np.radians(theta)) ** 2
        np.testing.assert_allclose(g_k / g_rr, kirchhoff_over_rcwa, rtol=0.07)


def test_paper_model_weights_lambda_minus_two():
    """The paper's formula ``(w/λ)² (G * D_m)(n1 u/λ, n1 v/λ) · F/(R0 w²)`` carries λ⁻² (the w² cancels),
    small-perturbation theory λ'⁻⁴ (``16π²/λ'⁴``).  Both read the same PSD at the same frequency
    ``n1 (u, v)/λ`` and their angular factors are λ-free, so on the same tables the paper's
    diffraction over the default's is ∝ λ² at every direction pair (DESIGN.md §1: the λ⁻⁴ weight
    made the paper model's flanks blue-only)."""
    hf = random_rough(2e-9, 2e-6, size_px=256, pixel_m=100e-9)
    params = BuildParams(period_mean_m=20e-6, period_std_m=0.999 * 20e-6, medium_ior=1.33, **{**SHARP, "resolution": 256})
    rr = build_tables(hf, params, units="physical")
    paper = rr.with_model("paper")
    rng = np.random.default_rng(5)
    a = brdf.direction(rng.uniform(0, 80, 40), rng.uniform(-180, 180, 40))
    b = brdf.direction(rng.uniform(0, 80, 40), rng.uniform(-180, 180, 40))
    lam = np.array([400.0, 450.0, 500.0, 600.0, 700.0])
    d_rr = brdf.diffraction_per_sr(rr, a, b, lam)
    d_paper = brdf.diffraction_per_sr(paper, a, b, lam)
    ok = np.all(d_rr > 0, axis=1)
    assert ok.sum() >= 20  # the rough surface scatters everywhere: most pairs see power at every λ
    ratio = d_paper[ok] / d_rr[ok]
    np.testing.assert_allclose(ratio / ratio[:, :1], np.broadcast_to((lam / lam[0]) ** 2, ratio.shape), rtol=1e-9)
    # Not λ⁻⁴ in disguise: the 700/400 nm ratio is (7/4)² = 3.06, not 1.
    assert np.all(ratio[:, -1] / ratio[:, 0] > 3.0)


class TestPaperClaims:
    """Dhillon 2021: T = 190 nm shows no visible diffraction in air; in water only
    blue-green from a minimum incidence; T = 225 nm reaches further."""

    def test_190nm_in_air_has_no_visible_diffraction(self):
        tables = grating_tables(190e-9, 10e-9, 1.0, 2048, 8)
        assert tables.manifest["diffraction_visible"] is False

    def test_190nm_in_water_diffracts_blue_green_only(self):
        tables = grating_tables(190e-9, 10e-9, 1.33, 2048, 8)
        assert tables.manifest["diffraction_visible"] is True
        lo, hi = tables.manifest["medium"]["reachable_nm"]
        # λ_max = 2 n1 T = 505 nm (grazing in, grazing out).
        assert lo == 380.0 and 495.0 < hi < 515.0

    @pytest.mark.parametrize("period_nm, lam_nm, theta_min_deg", [(190.0, 400.0, 35.7), (190.0, 450.0, 51.3), (230.0, 500.0, 39.4)])
    def test_minimum_incidence_in_water(self, period_nm, lam_nm, theta_min_deg):
        tables = grating_tables(period_nm * 1e-9, 10e-9, 1.33, 4096, 8)
        x = np.linspace(-0.9999, 0.9999, 40001)
        wo = np.stack([x, np.zeros_like(x), np.sqrt(1 - x * x)], axis=1)

        def reaches(theta_i: float) -> bool:
            wi = brdf.direction(theta_i, 0.0)
            psd = brdf.diffraction_per_sr(tables, wi, wo, [lam_nm])[:, 0] / np.maximum(
                brdf.diffraction_factor(wi, wo, [lam_nm], 1.33, tables.n2)[:, 0], 1e-300
            )
            # The grating's line, not the window's leakage: 1 % of the peak texel.
            return bool(np.any(psd > 1e-2 * tables.spectrum.max() * tables.psd_scale_m4["physical"]))

        assert not reaches(theta_min_deg - 2.0)
        assert reaches(theta_min_deg + 2.0)

    def test_225nm_reaches_further_than_190nm_in_air(self):
        t225 = grating_tables(225e-9, 10e-9, 1.0, 2048, 8)
        assert t225.manifest["diffraction_visible"] is True
        assert 440.0 < t225.manifest["medium"]["reachable_nm"][1] < 460.0

    @staticmethod
    @functools.lru_cache(maxsize=None)
    def _egg_band(mu_nm: float, sigma_nm: float, n1: float, model: str):
        """The egg-sac-like scan (quasi-periodic folds, 36 µm) band-passed at μ ± σ."""
        hf = egg_sac_like(size_px=768, extent_m=36e-6)
        return build_tables(hf, BuildParams(period_mean_m=mu_nm * 1e-9, period_std_m=sigma_nm * 1e-9, medium_ior=n1,
                                            model=model, resolution=256, direct_resolution=64))

    @pytest.mark.parametrize("model", ["paper", "rayleigh-rice"])
    def test_quasi_periodic_190nm_band_is_dark_in_air(self, model):
        """The tube's flanks (retro-reflection, light at the camera) of one surface, physical units.

        Retro-reflection diffracts λ = 2 n1 T sin θ: a 190 ± 19 nm band (10 % period jitter) reaches at most
        2 · 209 nm = 418 nm in air (deep violet, where the eye is nearly blind) and 556 nm in water.  With
        5–10 % jitter a violet lobe is 10–100× weaker than in water: "no colour in air" for the
        periodic part.  Measured: air/water luminance ≤ 0.034 (paper) / 0.028 (default) over 45–88°.  The
        egg sac's own 230 ± 72 nm band (μ + σ = 302 nm: up to 604 nm in air) fails the same bound, 0.85–1.6×
        from 65° on (docs/models_tube.png).
        """
        theta = np.array([45.0, 55.0, 65.0, 75.0, 80.0, 85.0, 88.0])
        w = brdf.direction(theta, np.zeros_like(theta))
        lum = np.array([0.2126, 0.7152, 0.0722])

        def flank_luminance(mu_nm: float, sigma_nm: float, n1: float) -> np.ndarray:
            t = self._egg_band(mu_nm, sigma_nm, n1, model)
            diffraction = brdf.material_rgb_per_sr(t, w, w, "physical") - brdf.glossy_rgb_per_sr(t, w, w, "physical")
            return diffraction @ lum

        water, air = flank_luminance(190.0, 19.0, 1.33), flank_luminance(190.0, 19.0, 1.0)
        assert np.all(water[2:] > 0) and water[-1] > 1e3 * air[0]  # water: blue-green from 65° on
        assert np.all(air <= 0.1 * water), air / water
        # to 55°: λ ≤ 2 · 209 nm · sin θ < 380 nm, the blur's Gaussian tail only (measured ≤ 1.1e-9 of water's peak)
        assert np.all(air[:2] < 1e-8 * water.max())
        wide_water, wide_air = flank_luminance(230.0, 72.0, 1.33), flank_luminance(230.0, 72.0, 1.0)
        assert np.all(wide_air[2:] > 0.5 * wide_water[2:])  # the check can fail: the broad band colours air

    @pytest.mark.parametrize("model", ["paper", "rayleigh-rice"])
    def test_relative_units_do_not_amplify_the_violet_tail_in_air(self, model):
        """Relative units set the diffraction peak at retro-reflection within 60° to the planar peak; a
        190 ± 19 nm band in air reaches there only λ ≤ 2 · 209 nm · sin 60° = 362 nm (grating equation), so the
        rule falls back to band-RMS units instead of scaling the blur's violet tail up ~10⁸× (format 9: the
        paper model's air flanks at 10⁴–10⁵× the planar peak).  Water and the 230 ± 72 nm band keep their rule."""
        from structcolor.precompute.reach import retro_reach_visible

        assert not retro_reach_visible(1 / 209e-9, 1.0, 60.0)
        assert retro_reach_visible(1 / 209e-9, 1.33, 60.0) and retro_reach_visible(1 / 302e-9, 1.0, 60.0)
        air = self._egg_band(190.0, 19.0, 1.0, model)
        assert air.manifest["normalisation"]["relative_peak"]["rule"].startswith("fallback")
        for other in (self._egg_band(190.0, 19.0, 1.33, model), self._egg_band(230.0, 72.0, 1.0, model)):
            assert not other.manifest["normalisation"]["relative_peak"]["rule"].startswith("fallback")
        theta = np.linspace(0.0, 88.0, 45)
        w = brdf.direction(theta, np.zeros_like(theta))
        n = brdf.direction(0.0, 0.0)
        planar = float(brdf.glossy_rgb_per_sr(air, n, n, "relative").max())
        diffraction = brdf.material_rgb_per_sr(air, w, w, "relative") - brdf.glossy_rgb_per_sr(air, w, w, "relative")
        assert diffraction.max() < 0.2 * planar  # measured ≤ 0.10 (paper, blue, 88°); format 9: ~10⁵

    def test_reach_summary_quotes_the_limits(self):
        """The user-facing line: λ_max = 2 n1 T and θi,min = asin(λ/(n1 T) − 1) (51.3° at 450 nm)."""
        import re

        from structcolor.precompute.tables import reach_summary

        t = grating_tables(190e-9, 10e-9, 1.33, 2048, 8)
        text = reach_summary(t.manifest["medium"], 1.33)
        lam_max, theta = (float(v) for v in re.findall(r"(\d+)(?: nm diffract|°)", text))
        assert 495.0 < lam_max < 515.0 and 48.0 < theta < 54.0, text
        air = grating_tables(190e-9, 10e-9, 1.0, 2048, 8)
        assert reach_summary(air.manifest["medium"], 1.0).startswith("No visible diffraction")
        # A 1 µm grating lets every visible wavelength through at any incidence.
        assert reach_summary(grating_tables(1e-6, 10e-9, 1.0, 512, 8).manifest["medium"], 1.0) is None


@pytest.mark.parametrize("layers_sigma", [0.41, 0.0])
def test_window_order_does_not_change_the_spectrum(layers_sigma):
    """Coherence window before the band-pass (one FFT) equals the paper's order (three FFTs).

    The window's transform (~1/65 µm wide) is far narrower than the band: only
    texels at the band edges move, so the integral and the L1 difference stay
    below 0.5 %.
    """
    from structcolor.precompute.spectrum import compute_spectrum

    hf = egg_sac_like(size_px=768, extent_m=36e-6)
    params = BuildParams(medium_ior=1.33, layers_sigma_per_um=layers_sigma, resolution=256)
    fast = compute_spectrum(hf, params, 230e-9, 72e-9).psd_m4
    exact = compute_spectrum(hf, params, 230e-9, 72e-9, exact_window_order=True).psd_m4
    assert exact.sum() > 0
    assert abs(fast.sum() / exact.sum() - 1) < 5e-3
    assert np.abs(fast - exact).sum() / exact.sum() < 5e-3


def test_fft_backend_does_not_change_the_spectrum(monkeypatch):
    """scipy.fft where installed, numpy.fft inside Blender: the same spectrum to rounding."""
    from structcolor.precompute import spectrum

    pytest.importorskip("scipy")
    assert spectrum._fft is not np.fft  # the default backend here is scipy's
    hf = egg_sac_like(size_px=384, extent_m=18e-6)
    params = BuildParams(medium_ior=1.33, resolution=128)
    with_default = spectrum.compute_spectrum(hf, params, 230e-9, 72e-9).psd_m4
    monkeypatch.setattr(spectrum, "_fft", np.fft)
    with_numpy = spectrum.compute_spectrum(hf, params, 230e-9, 72e-9).psd_m4
    assert with_numpy.sum() > 0
    np.testing.assert_allclose(with_default, with_numpy, rtol=1e-9, atol=1e-12 * with_numpy.max())


# --- energy: a white furnace in NumPy --------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def _furnace_tables(n1: float, units: str):
    return build_tables(egg_sac_like(size_px=512, extent_m=24e-6), BuildParams(period_mean_m=230e-9, period_std_m=72e-9, medium_ior=n1),
                        units=units)


def glossy_albedo(tables, wi, n_theta: int = 600, n_phi: int = 360, lam_nm=None, units=None):
    """∫ glossy · cos θo dωo over the hemisphere (midpoint rule in cos θo and φo, fine enough for α ≈ 0.06).

    With ``lam_nm``: the glossy less its scatter loss (brdf.specular_loss, default model), one value per λ.
    """
    mu = (np.arange(n_theta) + 0.5) / n_theta  # cos θo, uniform: dω cos θo = μ dμ dφ
    ph = (np.arange(n_phi) + 0.5) / n_phi * 2 * np.pi
    m, p = np.meshgrid(mu, ph, indexing="ij")
    s = np.sqrt(1 - m * m)
    wo = np.stack([s * np.cos(p), s * np.sin(p), m], axis=-1).reshape(-1, 3)
    f = brdf.glossy_per_sr(tables, wi, wo)
    dw = (1.0 / n_theta) * (2 * np.pi / n_phi)
    if lam_nm is None:
        return float(np.sum(f * wo[:, 2]) * dw)
    keep = brdf.specular_loss(brdf.scattered_variance_m2(tables, units), wi, wo, lam_nm, tables.n1)
    return np.sum((f * wo[:, 2])[:, None] * keep, axis=0) * dw


FURNACE_THETAS = (0.0, 30.0, 60.0, 75.0, 85.0, 89.0, 89.9)
FURNACE_LAM = np.array([400.0, 450.0, 500.0, 600.0, 700.0])


@pytest.mark.parametrize("n1", [1.0, 1.33])
@pytest.mark.parametrize("units", ["relative", "physical"])
def test_directional_albedo_bounded_by_fresnel(n1, units):
    """White furnace, default model: what the surface reflects at incidence θi (glossy less its scatter
    loss + all diffraction) stays within the interface's Fresnel reflectance F(θi) + 2 % up to 89.9°,
    both media, both units, at four azimuths of the grating.

    The glossy loses the total integrated scatter (brdf.specular_loss); relative units are capped where
    that loss reaches 1 (tables.relative_energy_cap_m4).  Before both, glossy + diffraction reached
    1.024 F at 30° in water (physical) and 1.9–6.5 F (relative).  The Rayleigh–Rice diffraction falls to
    nothing at grazing incidence (≤ 1e-3 F at 89.9°) instead of growing as 1/cos θi like the Kirchhoff
    factor (the paper model, physical units: 0.29 F at 89.9° in air).  Figures: bench/furnace.py.
    """
    t = _furnace_tables(n1, units)
    assert brdf.diffraction_efficiency(t, brdf.direction(60.0, 0.0), FURNACE_LAM).max() > 0
    for theta in FURNACE_THETAS:
        fres = float(brdf.fresnel_dielectric(np.cos(np.radians(theta)), n1, t.n2))
        for phi in (0.0, 30.0, 60.0, 90.0):
            wi = brdf.direction(theta, phi)
            glossy = glossy_albedo(t, wi, lam_nm=FURNACE_LAM, units=units)
            diff = brdf.diffraction_efficiency(t, wi, FURNACE_LAM)
            assert np.all(np.isfinite(diff)) and np.all(glossy >= 0)
            assert np.all(glossy + diff <= 1.02 * fres), (theta, phi, (glossy + diff) / fres)
            if theta >= 89.9:
                assert np.all(diff <= 1e-3 * fres), (theta, diff / fres)
    paper = t.with_model("paper")
    grazing = brdf.diffraction_efficiency(paper, brdf.direction(89.9, 0.0), FURNACE_LAM).max()
    assert grazing > 10 * brdf.diffraction_efficiency(t, brdf.direction(89.9, 0.0), FURNACE_LAM).max()


def test_furnace_needs_the_scatter_loss():
    """Without the glossy's scatter loss the bound fails (the test above can fail): 1.02 F exceeded
    at 30° in water (physical units), where the diffraction takes 1.9 % of F."""
    t = _furnace_tables(1.33, "physical")
    wi = brdf.direction(30.0, 0.0)
    fres = float(brdf.fresnel_dielectric(np.cos(np.radians(30.0)), 1.33, t.n2))
    lossless = glossy_albedo(t, wi) + brdf.diffraction_efficiency(t, wi, FURNACE_LAM)
    with_loss = glossy_albedo(t, wi, lam_nm=FURNACE_LAM, units="physical") + brdf.diffraction_efficiency(t, wi, FURNACE_LAM)
    assert lossless.max() > 1.02 * fres
    assert with_loss.max() <= 1.0 * fres


def test_specular_loss_is_bennett_porteus_and_rgb_exact():
    """specular_loss is 1 − (4π n1 σ cos θ/λ)² (Bennett–Porteus) and its RGB form is the channel
    average of the spectral one against white D65 light (TIS is linear in λ⁻²)."""
    from structcolor.precompute.colour_tables import integrate_rgb, wavelengths_nm

    sigma2 = (8e-9) ** 2
    wi, wo = brdf.direction(40.0, 190.0), brdf.direction(40.0, 10.0)  # the mirror pair
    lam = wavelengths_nm(1.0)
    keep = brdf.specular_loss(sigma2, wi, wo, lam, 1.33)
    expect = 1.0 - (4 * np.pi * 1.33 * 8e-9 * np.cos(np.radians(40.0)) / (lam * 1e-9)) ** 2
    np.testing.assert_allclose(keep, expect, rtol=1e-12)
    np.testing.assert_allclose(brdf.specular_loss_rgb(sigma2, wi, wo, 1.33), integrate_rgb(keep, lam), rtol=1e-9)
    assert np.all(brdf.specular_loss(1e-12, wi, wo, lam, 1.0) == 0.0)  # σ = 1 µm: clamped, never negative


def test_relative_scale_is_capped_by_energy():
    """Relative units: the peak rule (diffraction peak = planar peak) yields to the energy cap, and the
    manifest says so and by how much (bench/relative_cap.py lists real scans)."""
    from structcolor.precompute.tables import relative_energy_cap_m4

    for n1 in (1.0, 1.33):
        t = _furnace_tables(n1, "relative")
        info = t.manifest["normalisation"]["relative_peak"]
        assert info["rule"].startswith("energy cap") and info["peak_rule_scale_m4"] > t.psd_scale_m4["relative"]
        assert 0 < info["peak_over_planar"] < 1
        var_unit = t.spectrum.sum() * t.texel_per_m**2
        assert t.psd_scale_m4["relative"] == pytest.approx(relative_energy_cap_m4(var_unit, n1), rel=1e-12)
        # at the cap, the total integrated scatter at normal incidence and 380 nm is 1
        assert float(brdf.specular_loss(brdf.scattered_variance_m2(t), brdf.direction(0.0, 0.0), brdf.direction(0.0, 0.0), [380.0], n1)[0]) == pytest.approx(0.0, abs=1e-9)
