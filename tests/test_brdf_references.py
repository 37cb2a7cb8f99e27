"""The reference BRDF's parts held to references written from their definitions, not from brdf.py (issue 16).

- Microfacet distributions: the projected microfacet area equals the macro-surface,
  ``∫ D(h) cos θh dω_h = 1`` (Walter et al. 2007, eq. 4).
- Smith Λ of Beckmann against the exact erf form, and both distributions' Λ against
  its definition as an integral over the 1-D slope distribution (Heitz 2014, eqs. 72, 80, 86).
- Exact Fresnel against Fresnel's sine and tangent laws, the Brewster angle (r_p = 0,
  θi + θt = 90°, so F = ½ cos² 2θB), and energy R + T = 1 from the transmission amplitudes.
- The glossy lobe with F = 1: reciprocal, and its directional albedo ≤ 1 and near 1 for
  a smooth surface (D, G and the 1/(4 cos θi cos θo) Jacobian compose to a nearly lossless lobe).
- The grating equation: a sinusoidal grating of period T diffracts λ where
  ``n1 T |sin θi − sin θo| = λ`` (the first order, in the plane of incidence).

References
----------
Walter, B. et al. (2007). Microfacet models for refraction through rough surfaces. EGSR.
Heitz, E. (2014). Understanding the masking-shadowing function in microfacet-based BRDFs. JCGT 3(2).
Hecht, E. (2017). Optics, 5th ed., §4.6.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from structcolor.precompute import brdf
from structcolor.precompute.params import BuildParams
from structcolor.precompute.synthetic import sinusoidal_grating
from structcolor.precompute.tables import build_tables

ALPHAS = [0.02, 0.1, 0.3, 0.7]
MEDIA = [(1.0, 1.56), (1.33, 1.56), (1.56, 1.0), (1.0, 4.0)]


def _hemisphere_theta(n: int = 400_001) -> np.ndarray:
    return np.linspace(0.0, 0.5 * np.pi, n)


# --- microfacet distributions ----------------------------------------------------------------------


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("dist", ["beckmann", "ggx"])
def test_distribution_projects_to_unit_area(dist, alpha):
    """∫ D(θ) cos θ dω = 2π ∫ D cos θ sin θ dθ = 1 (the microfacets cover the surface once)."""
    th = _hemisphere_theta()
    d = brdf.beckmann_D(np.cos(th), alpha) if dist == "beckmann" else brdf.ggx_D(np.cos(th), alpha)
    area = 2.0 * np.pi * np.trapezoid(d * np.cos(th) * np.sin(th), th)
    # GGX's tail beyond the horizon is cut by the hemisphere: ∫ over θ < 90° is exactly 1 anyway
    assert area == pytest.approx(1.0, abs=2e-4), area


# --- Smith Λ ----------------------------------------------------------------------------------------


def _lambda_beckmann_erf(cos_t: float, alpha: float) -> float:
    """Heitz 2014 eq. 80: Λ = (erf(a) − 1)/2 + exp(−a²)/(2a√π), a = 1/(α tan θ)."""
    a = cos_t / (alpha * math.sqrt(1.0 - cos_t * cos_t))
    return 0.5 * (math.erf(a) - 1.0) + math.exp(-a * a) / (2.0 * a * math.sqrt(math.pi))


def _lambda_by_definition(cos_t: float, alpha: float, dist: str) -> float:
    """Heitz 2014 eq. 72: Λ(μ) = (1/μ) ∫_μ^∞ (q − μ) P2(q) dq, μ = cot θ, P2 the 1-D slope density."""
    mu = cos_t / math.sqrt(1.0 - cos_t * cos_t)
    if dist == "beckmann":
        p2 = lambda q: math.exp(-q * q / alpha**2) / (alpha * math.sqrt(math.pi))  # noqa: E731
    else:
        p2 = lambda q: 1.0 / (2.0 * alpha * (1.0 + q * q / alpha**2) ** 1.5)  # noqa: E731
    val, _ = integrate.quad(lambda q: (q - mu) * p2(q), mu, math.inf, epsabs=1e-13, epsrel=1e-10)
    return val / mu


THETAS = [5.0, 30.0, 60.0, 75.0, 85.0, 89.0]


@pytest.mark.parametrize("alpha", ALPHAS)
def test_beckmann_lambda_matches_exact_erf_form(alpha):
    """The module's Λ is Walter's rational fit (as Cycles): G1 = 1/(1 + Λ) within 0.4 % of the exact form."""
    for th in THETAS:
        c = math.cos(math.radians(th))
        exact = _lambda_beckmann_erf(c, alpha)
        assert exact == pytest.approx(_lambda_by_definition(c, alpha, "beckmann"), rel=1e-7, abs=1e-12)
        fit = float(brdf.smith_G(c, 1.0, alpha, "beckmann"))  # Λ(normal) = 0: G = G1(θ)
        assert fit == pytest.approx(1.0 / (1.0 + exact), rel=4e-3), (alpha, th)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_ggx_lambda_matches_its_definition(alpha):
    for th in THETAS:
        c = math.cos(math.radians(th))
        g = float(brdf.smith_G(c, 1.0, alpha, "ggx"))
        assert g == pytest.approx(1.0 / (1.0 + _lambda_by_definition(c, alpha, "ggx")), rel=1e-7), (alpha, th)


def test_smith_g_is_height_correlated():
    """G2 = 1/(1 + Λ(i) + Λ(o)) (Heitz eq. 99), not the separable G1·G1."""
    alpha, ci, co = 0.5, math.cos(math.radians(80.0)), math.cos(math.radians(85.0))
    li, lo = _lambda_beckmann_erf(ci, alpha), _lambda_beckmann_erf(co, alpha)
    g2 = float(brdf.smith_G(ci, co, alpha, "beckmann"))
    assert g2 == pytest.approx(1.0 / (1.0 + li + lo), rel=6e-3)
    assert abs(g2 - 1.0 / ((1.0 + li) * (1.0 + lo))) > 0.1 * g2  # the separable form is distinguishable here


# --- exact Fresnel ----------------------------------------------------------------------------------


def _snell(theta_i: np.ndarray, n1: float, n2: float) -> np.ndarray:
    return np.arcsin(n1 * np.sin(theta_i) / n2)


def _critical(n1: float, n2: float) -> float:
    """The critical angle (rad); 90° where there is none (n1 ≤ n2)."""
    return math.asin(n2 / n1) if n1 > n2 else 0.5 * math.pi


def _transmitting(lo_deg: float, hi_deg: float, num: int, n1: float, n2: float) -> tuple[np.ndarray, np.ndarray]:
    """Incidence angles in [lo, hi]° short of the critical angle, and their refraction angles (rad)."""
    ti = np.radians(np.linspace(lo_deg, hi_deg, num))
    ti = ti[ti < _critical(n1, n2) - 1e-3]
    return ti, _snell(ti, n1, n2)


@pytest.mark.parametrize("n1, n2", MEDIA)
def test_fresnel_matches_sine_and_tangent_laws(n1, n2):
    """r_s = −sin(θi − θt)/sin(θi + θt), r_p = tan(θi − θt)/tan(θi + θt) (Hecht eqs. 4.42, 4.43)."""
    crit = _critical(n1, n2)
    ti, tt = _transmitting(0.5, 89.5, 500, n1, n2)
    rs = -np.sin(ti - tt) / np.sin(ti + tt)
    rp = np.tan(ti - tt) / np.tan(ti + tt)
    np.testing.assert_allclose(brdf.fresnel_dielectric(np.cos(ti), n1, n2), 0.5 * (rs**2 + rp**2), rtol=1e-9, atol=1e-15)
    # beyond the critical angle: total internal reflection
    if n1 > n2:
        assert np.all(brdf.fresnel_dielectric(np.cos(np.radians(np.linspace(math.degrees(crit) + 0.1, 90, 50))), n1, n2) == 1.0)


@pytest.mark.parametrize("n1, n2", MEDIA)
def test_fresnel_at_brewster_angle_keeps_only_s(n1, n2):
    """At tan θB = n2/n1 the p-wave is not reflected: θi + θt = 90°, r_s = cos 2θB, F = ½ cos² 2θB."""
    tb = math.atan(n2 / n1)
    assert math.degrees(tb + float(_snell(np.array(tb), n1, n2))) == pytest.approx(90.0)
    f = float(brdf.fresnel_dielectric(math.cos(tb), n1, n2))
    assert f == pytest.approx(0.5 * math.cos(2.0 * tb) ** 2, rel=1e-9)


@pytest.mark.parametrize("n1, n2", MEDIA)
def test_fresnel_conserves_energy_with_transmission(n1, n2):
    """R = 1 − T, T from the transmission amplitudes t_s, t_p (Hecht eqs. 4.44, 4.45, 4.62)."""
    ti, tt = _transmitting(0.0, 89.0, 300, n1, n2)
    ci, ct = np.cos(ti), np.cos(tt)
    ts = 2 * n1 * ci / (n1 * ci + n2 * ct)
    tp = 2 * n1 * ci / (n2 * ci + n1 * ct)
    trans = (n2 * ct) / (n1 * ci) * 0.5 * (ts**2 + tp**2)
    np.testing.assert_allclose(brdf.fresnel_dielectric(ci, n1, n2) + trans, 1.0, rtol=1e-12)


# --- the glossy lobe ------------------------------------------------------------------------------


def _albedo(wi: np.ndarray, alpha: float, n_theta: int = 1500, n_phi: int = 720) -> float:
    """∫ f(wi, wo) cos θo dωo over the hemisphere with F = 1 (Schlick, R0 → 1), midpoint rule."""
    th = (np.arange(n_theta) + 0.5) * (0.5 * np.pi / n_theta)
    ph = (np.arange(n_phi) + 0.5) * (2.0 * np.pi / n_phi)
    wo = brdf.direction(np.degrees(th)[:, None], np.degrees(ph)[None, :])
    f = brdf.specular_per_sr(wi, wo, alpha, 1.0, 1e12, model="paper")
    dw = (0.5 * np.pi / n_theta) * (2.0 * np.pi / n_phi) * np.sin(th)[:, None]
    return float(np.sum(f * np.cos(th)[:, None] * dw))


@pytest.mark.parametrize("theta_i", [0.0, 30.0, 60.0])
def test_glossy_albedo_with_unit_fresnel_is_nearly_one(theta_i):
    """Single-scattering microfacet lobe: loses only what masking removes (≤ 1 %, α = 0.1, θi ≤ 60°),
    more as α grows, never gains.  A missing 1/4 or cos factor would be off by far."""
    wi = brdf.direction(theta_i, 0.0)
    smooth = _albedo(wi, 0.1)
    assert 0.99 <= smooth <= 1.0 + 2e-3, smooth
    rough = _albedo(wi, 0.5, n_theta=400, n_phi=240)
    assert 0.85 <= rough < smooth, rough


def test_glossy_is_reciprocal():
    rng = np.random.default_rng(7)
    wi = brdf.direction(rng.uniform(0, 88, 200), rng.uniform(0, 360, 200))
    wo = brdf.direction(rng.uniform(0, 88, 200), rng.uniform(0, 360, 200))
    for model in brdf.MODELS:
        a = brdf.specular_per_sr(wi, wo, 0.2, 1.33, 1.56, model)
        np.testing.assert_allclose(a, brdf.specular_per_sr(wo, wi, 0.2, 1.33, 1.56, model), rtol=1e-12)


# --- the grating equation ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def grating_400():
    """A 400 nm sinusoidal grating (k along x), a narrow band about it (σ = 4 nm), in water."""
    hf = sinusoidal_grating(400e-9, 20e-9, size_px=256)
    return build_tables(hf, BuildParams(medium_ior=1.33, period_mean_m=400e-9, period_std_m=4e-9, resolution=256, direct_resolution=32))


@pytest.mark.parametrize("theta_i", [20.0, 45.0, 70.0])
@pytest.mark.parametrize("lam_nm", [450.0, 550.0, 650.0])
def test_first_order_obeys_grating_equation(grating_400, theta_i, lam_nm):
    """Over viewing directions in the plane of incidence, the PSD part of ρ_d (ρ_d over its
    λ-smooth factor) peaks where n1 T |sin θi + sin θo| = λ (θo signed along the plane; the
    other order, −λ, is evanescent for these pairs); the mirror direction gets nothing."""
    t = grating_400
    wi = brdf.direction(theta_i, 0.0)
    x = np.linspace(-0.999, 0.999, 8001)  # wo's x component, sin θo signed along the plane
    wo = np.stack([x, np.zeros_like(x), np.sqrt(1.0 - x * x)], axis=-1)
    rho = brdf.diffraction_per_sr(t, wi, wo, [lam_nm])[:, 0]
    psd = rho / np.maximum(brdf.diffraction_factor(wi, wo, [lam_nm], t.n1, t.n2)[:, 0], 1e-300)
    assert rho.max() > 0
    k = lam_nm * 1e-9 / (t.n1 * 400e-9)
    assert abs(-k - wi[0]) > 1.0  # the −1 order is evanescent: one peak only
    x_peak = x[np.argmax(psd)]
    assert x_peak == pytest.approx(k - wi[0], abs=0.015 * k), (x_peak, k - wi[0])
    mirror = np.array([-wi[0], 0.0, wi[2]])
    assert np.all(brdf.diffraction_per_sr(t, wi, mirror, [lam_nm]) == 0.0)
