"""The incoherent-scattering blur on the hemisphere (precompute/hemisphere_blur.py), held to what it must be.

* Its kernel's mass inside the unit disk is ``Z`` (2-D quadrature, not the code's 1-D formula).
* One order's energy is kept, wherever it leaves: the blurred BRDF integrated over the outgoing
  projected disk (2-D quadrature) equals the order's first-order efficiency
  (``brdf.diffraction_efficiency``, the quantity tests/test_rcwa.py holds to RCWA), also at
  sin θo = 0.97 and 0.995, where a plain blur loses a third and more across the horizon.
* An order past the horizon (evanescent) carries nothing, exactly; the paper model's plain blur
  does leak it (the control).
* The width is one angle for every wavelength: the angular profile of one order has σ = α at 420
  and at 700 nm (the paper's ``G * D`` at ``(u/λ, v/λ)``).
* The direct path's first-order angular factor equals the order-by-order sum on a flat spectrum
  and at the horizon (where the kernel meets it) within its stated accuracy.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from structcolor.precompute import brdf
from structcolor.precompute import hemisphere_blur as hb
from structcolor.precompute.params import BuildParams
from structcolor.precompute.synthetic import egg_sac_like
from structcolor.precompute.tables import build_tables

ALPHA = 0.0631  # the default: the glossy's Beckmann α (Blinn–Phong 500)


def _disk_grid(centre: np.ndarray, half: float, n: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Points of a square grid about ``centre`` inside the unit disk, and the cell area."""
    x = centre[0] + np.linspace(-half, half, n)
    y = centre[1] + np.linspace(-half, half, n)
    xx, yy = np.meshgrid(x, y)
    inside = xx * xx + yy * yy < 1.0
    return xx[inside], yy[inside], float((x[1] - x[0]) * (y[1] - y[0]))


@pytest.mark.parametrize("r", [0.0, 0.8, 0.9, 0.95, 0.97, 0.99, 0.999])
def test_propagating_mass_is_the_kernels_part_inside_the_disk(r):
    xx, yy, cell = _disk_grid(np.array([r, 0.0]), 7 * ALPHA, 1401)
    mass = float(np.sum(hb.gaussian_2d((xx - r) ** 2 + yy**2, ALPHA)) * cell)
    assert float(hb.propagating_mass(r, ALPHA)) == pytest.approx(mass, abs=5e-4)
    assert float(hb.propagating_mass(1.0, ALPHA)) == 0.0 and float(hb.propagating_mass(1.2, ALPHA)) == 0.0


@pytest.fixture(scope="module")
def egg_water():
    return build_tables(egg_sac_like(size_px=256, extent_m=12e-6),
                        BuildParams(period_mean_m=230e-9, period_std_m=72e-9, medium_ior=1.33, resolution=64,
                                    units="physical"))


def _one_texel(t, k: int):
    """The tables with the power of texel k (flat index) only: one first-order component."""
    spec = np.zeros_like(t.spectrum)
    i, j = np.unravel_index(k, spec.shape)
    spec[i, j] = t.spectrum[i, j]
    one = dataclasses.replace(t, spectrum=spec, blur_cache={})
    assert one.blur_alpha == pytest.approx(ALPHA, rel=1e-3)
    (f,), _, _ = one.nonzero_texels()
    return one, f


@pytest.fixture(scope="module")
def one_order(egg_water):
    """The brightest texel of a water egg-sac build (period ≈ 220 nm)."""
    return _one_texel(egg_water, int(np.argmax(egg_water.spectrum)))


@pytest.fixture(scope="module")
def long_order(egg_water):
    """The powered texel nearest a 300 nm period (its first order reaches both ends of the visible)."""
    fxy, _, _ = egg_water.nonzero_texels()
    c = np.linspace(-egg_water.f_max_per_m, egg_water.f_max_per_m, egg_water.resolution + 1)
    centres = 0.5 * (c[1:] + c[:-1])
    fr = np.hypot(centres[None, :], centres[:, None])
    fr = np.where(egg_water.spectrum > 0.1 * egg_water.spectrum.max(), fr, np.inf)
    return _one_texel(egg_water, int(np.argmin(np.abs(fr - 1.0 / 300e-9))))


def _incidence_for_exit(one, f: np.ndarray, lam_nm: float, sin_o: float) -> tuple[np.ndarray, np.ndarray]:
    """wi whose order of frequency f leaves at radius sin_o of the projected disk (c = −wi_xy − (λ/n1) f)."""
    u = f / np.linalg.norm(f)
    shift = lam_nm * 1e-9 / one.n1 * f  # (λ/n1) f
    c = -sin_o * u  # the exit, on the line through the origin along −f
    wi_xy = -c - shift
    assert wi_xy @ wi_xy < 1.0, "no incidence reaches that exit"
    return np.array([*wi_xy, math.sqrt(1.0 - wi_xy @ wi_xy)]), c


@pytest.mark.parametrize("sin_o", [0.5, 0.9, 0.97, 0.995])
def test_one_order_keeps_its_energy(one_order, sin_o):
    one, f = one_order
    lam = 1.45 * one.n1 / np.linalg.norm(f) * 1e9  # |(λ/n1) f| = 1.45: an incidence reaches each exit radius
    assert 380 < lam < 780
    wi, c = _incidence_for_exit(one, f, lam, sin_o)
    eta = float(brdf.diffraction_efficiency(one, wi, [lam])[0])
    assert eta > 0
    xx, yy, cell = _disk_grid(c, 6.5 * ALPHA, 261)
    wo = np.stack([xx, yy, np.sqrt(1.0 - xx * xx - yy * yy)], axis=1)
    rho = np.array([brdf.blurred_diffraction_per_sr(one, wi, w, [lam])[0] for w in wo])
    assert np.all(np.isfinite(rho)) and rho.min() >= 0.0
    energy = float(np.sum(rho) * cell)  # ∫ ρ cos θo dωo = ∫ ρ d²(ωo_xy)
    assert energy == pytest.approx(eta, rel=0.02), (energy / eta, sin_o)
    if sin_o >= 0.97:
        # the control: the kernel without its normalisation loses a good part across the horizon
        z = float(hb.propagating_mass(sin_o, ALPHA))
        assert energy * z < 0.8 * eta


def test_an_order_past_the_horizon_carries_nothing(one_order):
    one, f = one_order
    lam = 1.45 * one.n1 / np.linalg.norm(f) * 1e9
    u = f / np.linalg.norm(f)
    shift = lam * 1e-9 / one.n1 * f
    c = -1.02 * u  # just past the horizon: evanescent
    wi_xy = -c - shift
    wi = np.array([*wi_xy, math.sqrt(1.0 - wi_xy @ wi_xy)])
    assert float(brdf.diffraction_efficiency(one, wi, [lam])[0]) == 0.0
    xx, yy, _ = _disk_grid(c, 4 * ALPHA, 41)
    wo = np.stack([xx, yy, np.sqrt(1.0 - xx * xx - yy * yy)], axis=1)
    assert wo.shape[0] > 100
    rho = np.array([brdf.blurred_diffraction_per_sr(one, wi, w, [lam])[0] for w in wo])
    assert np.all(rho == 0.0)
    # the paper's plain blur G * D spreads the evanescent order into the disk (the check can fail)
    paper = one.with_model("paper")
    leak = np.array([brdf.blurred_diffraction_per_sr(paper, wi, w, [lam])[0] for w in wo[:200]])
    assert leak.max() > 0.0


@pytest.mark.parametrize("lam", [420.0, 700.0])
def test_width_is_one_angle_for_every_wavelength(long_order, lam):
    """Along a line through one order's exit the profile is a Gaussian of σ = α at any λ (the
    blur's width in frequency is n1 α/λ: 1.67× wider at 420 nm than at 700 nm)."""
    one, f = long_order
    wi_xy = 0.8 * f / np.linalg.norm(f) - lam * 1e-9 / one.n1 * f  # exit at radius 0.8
    assert wi_xy @ wi_xy < 1.0
    wi = np.array([*wi_xy, math.sqrt(1.0 - wi_xy @ wi_xy)])
    c = -wi_xy - lam * 1e-9 / one.n1 * f
    v = np.array([-c[1], c[0]]) / np.linalg.norm(c)  # across the exit's radius: the obliquity is flat there
    t = np.linspace(-3 * ALPHA, 3 * ALPHA, 121)
    pts = c[None, :] + t[:, None] * v[None, :]
    wo = np.concatenate([pts, np.sqrt(1.0 - np.sum(pts * pts, axis=1))[:, None]], axis=1)
    rho = np.array([brdf.blurred_diffraction_per_sr(one, wi, w, [lam])[0] for w in wo])
    sigma = math.sqrt(np.sum(rho * t * t) / np.sum(rho))
    assert sigma == pytest.approx(ALPHA, rel=0.05)


@pytest.mark.parametrize("wo_deg", [30.0, 60.0, 75.0, 80.0, 85.0, 89.0])
def test_direct_angular_factor_is_the_kernel_average(wo_deg):
    """blurred_geometry's h̄ against a 2-D quadrature of ``g(ωi, ĉ)/Z(c)`` over the kernel (what the
    order-by-order sum gives on a flat spectrum): within 2.6 %; far from the horizon it is g itself."""
    n1, n2 = 1.33, 1.56
    wi = brdf.direction(20.0, 150.0)
    wo = brdf.direction(wo_deg, 10.0)

    def g(a, b):
        return brdf.direct_geometry(a, b, n1, n2)

    mean, v = hb.blurred_geometry(wi, wo, g, ALPHA)
    xx, yy, cell = _disk_grid(wo[:2], 6 * ALPHA, 801)
    c = np.stack([xx, yy, np.sqrt(1.0 - xx * xx - yy * yy)], axis=1)
    w = hb.gaussian_2d((xx - wo[0]) ** 2 + (yy - wo[1]) ** 2, ALPHA) * cell
    r = np.hypot(xx, yy)
    quad = float(np.sum(w * g(wi, c) / np.maximum(hb.propagating_mass(r, ALPHA), 1e-30)))
    assert float(mean) == pytest.approx(quad, rel=0.026)
    if wo_deg <= 30.0:
        assert float(mean) == pytest.approx(float(g(wi, wo)), rel=1e-12)
    # v = α² ∇h: h's first moment over the kernel (quadrature), within 25 % of its size (v enters the
    # direct path as a first-order correction: measured 0 % far from the horizon, 13–20 % in the band)
    mom = -np.array([np.sum(w * (xx - wo[0]) * g(wi, c) / np.maximum(hb.propagating_mass(r, ALPHA), 1e-30)),
                     np.sum(w * (yy - wo[1]) * g(wi, c) / np.maximum(hb.propagating_mass(r, ALPHA), 1e-30))])
    assert np.linalg.norm(np.asarray(v) + mom) <= 0.25 * np.linalg.norm(mom) + 1e-6 * quad * ALPHA


def test_level_blend_is_linear_in_log_scale():
    scales = hb.level_scales(2.0)
    assert scales == pytest.approx([0.5, 2**-0.5, 1.0, 2**0.5, 2.0])
    assert hb.level_blend(1.0, scales) == (2, 2, 0.0)
    k0, k1, w = hb.level_blend(1.2, scales)
    assert (k0, k1) == (2, 3) and w == pytest.approx(math.log(1.2, math.sqrt(2)))
    assert hb.level_blend(0.1, scales) == (0, 0, 0.0) and hb.level_blend(3.0, scales) == (4, 4, 0.0)


@pytest.fixture(scope="module")
def grating_450_air():
    """A sharp 450 nm sinusoid in air, one layer (``--layers-sigma 0``), the shipped scattering blur."""
    from structcolor.precompute.synthetic import sinusoidal_grating

    return build_tables(sinusoidal_grating(450e-9, 20e-9, size_px=1024),
                        BuildParams(period_mean_m=450e-9, medium_ior=1.0, resolution=512, units="physical",
                                    layers_sigma_per_um=0.0))


@pytest.mark.parametrize("lam0", [450.0, 550.0, 650.0])
def test_blurred_spectral_peak_sits_on_the_grating_equation(grating_450_air, lam0):
    """At fixed geometry (θi = 45°, the back-scattered first order's θo from λ0 = T (sin θi + sin θo)) the
    blurred BRDF's spectrum peaks within 5 nm of λ0 (1 nm steps; measured 2–3 nm blue: the λ⁻⁴ weight on the
    blurred line): the blur is one angle for every λ, so it broadens the line without moving it."""
    t = grating_450_air
    so = lam0 / 450.0 - math.sin(math.radians(45.0))
    wi, wo = brdf.direction(45.0, 0.0), brdf.direction(math.degrees(math.asin(so)), 0.0)
    lam = np.arange(380.0, 781.0, 1.0)
    rho = brdf.blurred_diffraction_per_sr(t, wi, wo, lam)
    assert rho.max() > 0
    assert abs(lam[np.argmax(rho)] - lam0) <= 5.0, lam[np.argmax(rho)]
    direct = brdf.diffraction_per_sr(t, wi, wo, lam)  # the direct path's per-λ form peaks there too
    assert abs(lam[np.argmax(direct)] - lam0) <= 5.0, lam[np.argmax(direct)]
