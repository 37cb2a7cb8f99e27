/* SPDX-FileCopyrightText: 2026 structcolor authors
 *
 * SPDX-License-Identifier: GPL-3.0-or-later */

/* structcolor_formulas.h: the formulas the shader shares with the NumPy reference
 * (precompute/brdf.py), one OSL function per NumPy twin.  Pure functions of their
 * arguments (no textures, no shader globals), so that tests/osl/formula_probe.osl
 * can render each one as emission over a strip of inputs and
 * tests/test_shader_formulas.py compares the strip with its twin.
 *
 * Cycles compiles a text datablock with only its own include path: addon/material.py
 * (shader_source) inlines this file where osl/structcolor.osl includes it, so a .blend
 * carries one self-contained shader text; the extension zip ships the file itself. */

#ifndef STRUCTCOLOR_FORMULAS_H
#define STRUCTCOLOR_FORMULAS_H

#define SC_PI 3.14159265358979
#define SC_COS_EPS 1e-6

/* Exact unpolarised dielectric reflectance n1 -> n2 (brdf.fresnel_dielectric). */
float sc_fresnel_dielectric(float cos_in, float n1, float n2)
{
  if (n1 == n2) {
    return 0.0; /* no interface: exactly 0, also at grazing where the formula is 0/0 */
  }
  float c = clamp(cos_in, 0.0, 1.0);
  float eta = n1 / n2;
  float sin_t2 = eta * eta * (1.0 - c * c);
  if (sin_t2 >= 1.0) {
    return 1.0;
  }
  float ct = sqrt(max(1.0 - sin_t2, 0.0));
  float rs_den = n1 * c + n2 * ct;
  float rp_den = n2 * c + n1 * ct;
  float rs = (rs_den > 0.0) ? (n1 * c - n2 * ct) / rs_den : 1.0;
  float rp = (rp_den > 0.0) ? (n2 * c - n1 * ct) / rp_den : 1.0;
  return 0.5 * (rs * rs + rp * rp);
}

float sc_fresnel_schlick(float cos_h, float r0)
{
  float m = 1.0 - clamp(cos_h, 0.0, 1.0);
  float m2 = m * m;
  return r0 + (1.0 - r0) * m2 * m2 * m;
}

float sc_beckmann_d(float cos_m, float alpha)
{
  float c = clamp(cos_m, SC_COS_EPS, 1.0);
  float c2 = c * c;
  float tan2 = (1.0 - c2) / c2;
  return exp(-tan2 / (alpha * alpha)) / (SC_PI * alpha * alpha * c2 * c2);
}

/* Walter et al.'s rational fit of the Beckmann Smith Lambda (as in Cycles). */
float sc_smith_lambda_beckmann(float cos_n, float alpha)
{
  float c = clamp(cos_n, SC_COS_EPS, 1.0);
  float tan2 = (1.0 - c * c) / (c * c);
  float a = 1.0 / max(alpha * sqrt(tan2), 1e-30);
  if (a >= 1.6) {
    return 0.0;
  }
  return (1.0 - 1.259 * a + 0.396 * a * a) / (3.535 * a + 2.181 * a * a);
}

/* sqrt(x) of a real x as a complex number (re, im) in a vector's first two components. */
vector sc_csqrt(float x)
{
  return (x >= 0.0) ? vector(sqrt(x), 0.0, 0.0) : vector(0.0, sqrt(-x), 0.0);
}

float sc_cabs2(vector a)
{
  return a[0] * a[0] + a[1] * a[1];
}

/* What Q needs of one direction when eps = (n2/n1)^2 > 1 (real square roots):
 * (1/(cos + b), 1/(eps cos + b), b), b = sqrt(eps - sin^2).  The lobes compute
 * the viewer's once per shading point. */
vector sc_rr_side(float cos_t, float eps)
{
  float c = clamp(cos_t, 0.0, 1.0);
  float b = sqrt(eps - 1.0 + c * c);
  return vector(1.0 / (c + b), 1.0 / (eps * c + b), b);
}

/* Q for eps > 1 from both directions' sc_rr_side terms: the four amplitudes of
 * the general form below, with cos(phi) = c/ss and sin(phi) = d/ss taken into
 * one division by ss^2 (no complex numbers, one division instead of six). */
float sc_rayleigh_rice_q_real(vector wi, vector wo, vector ti, vector to, float eps)
{
  float e1 = eps - 1.0;
  float c = -(wi[0] * wo[0] + wi[1] * wo[1]);
  float d = wi[0] * wo[1] - wi[1] * wo[0];
  float ss2 = c * c + d * d;
  float bi = ti[2];
  float bo = to[2];
  if (ss2 < 1e-24) {
    /* normal incidence or exit: phi is arbitrary, cos(phi) = 1, sin(phi) = 0 */
    float a_ss = ti[0] * to[0];
    float a_pp = (bo * bi - eps * sqrt(ss2)) * ti[1] * to[1];
    return 0.5 * e1 * e1 * (a_ss * a_ss + a_pp * a_pp);
  }
  float a_ss = c * ti[0] * to[0];
  float a_sp = d * bo * ti[0] * to[1];
  float a_ps = d * bi * ti[1] * to[0];
  float a_pp = (bo * bi * c - eps * ss2) * ti[1] * to[1];
  return 0.5 * e1 * e1 * (a_ss * a_ss + a_sp * a_sp + a_ps * a_ps + a_pp * a_pp) / ss2;
}

/* Unpolarised Rayleigh-Rice polarisation factor Q = (Q_ss + Q_sp + Q_ps + Q_pp)/2
 * of the interface n1 -> n2, eps = (n2/n1)^2 (brdf.rayleigh_rice_q). */
float sc_rayleigh_rice_q(vector wi, vector wo, float n1, float n2)
{
  float eps = (n2 / n1) * (n2 / n1);
  float e1 = eps - 1.0;
  if (e1 == 0.0) {
    return 0.0; /* no index contrast: nothing scatters, exactly */
  }
  if (eps > 1.0) {
    return sc_rayleigh_rice_q_real(wi, wo, sc_rr_side(wi[2], eps), sc_rr_side(wo[2], eps), eps);
  }
  /* n2 < n1: complex square roots beyond the critical angle. */
  float ci = clamp(wi[2], 0.0, 1.0);
  float co = clamp(wo[2], 0.0, 1.0);
  vector bi = sc_csqrt(eps - (1.0 - ci * ci));
  vector bo = sc_csqrt(eps - (1.0 - co * co));
  /* sin_i sin_o cos(phi), sin_i sin_o sin(phi); phi = 0 at the specular direction. */
  float c = -(wi[0] * wo[0] + wi[1] * wo[1]);
  float d = wi[0] * wo[1] - wi[1] * wo[0];
  float ss = sqrt(c * c + d * d);
  float cp = 1.0;
  float sp = 0.0;
  if (ss >= 1e-12) {
    cp = c / ss;
    sp = d / ss;
  }
  float dsi = max(sc_cabs2(vector(ci + bi[0], bi[1], 0.0)), 1e-30);
  float dso = max(sc_cabs2(vector(co + bo[0], bo[1], 0.0)), 1e-30);
  float dpi = max(sc_cabs2(vector(eps * ci + bi[0], bi[1], 0.0)), 1e-30);
  float dpo = max(sc_cabs2(vector(eps * co + bo[0], bo[1], 0.0)), 1e-30);
  /* bo * bi * cos(phi) - eps * ss, complex. */
  vector num_pp = vector((bo[0] * bi[0] - bo[1] * bi[1]) * cp - eps * ss, (bo[0] * bi[1] + bo[1] * bi[0]) * cp, 0.0);
  float e2 = e1 * e1;
  float q_ss = e2 * cp * cp / (dsi * dso);
  float q_sp = e2 * sc_cabs2(bo) * sp * sp / (dsi * dpo);
  float q_ps = e2 * sc_cabs2(bi) * sp * sp / (dpi * dso);
  float q_pp = e2 * sc_cabs2(num_pp) / (dpi * dpo);
  return 0.5 * (q_ss + q_sp + q_ps + q_pp);
}

/* Glossy highlight (brdf.specular_per_sr), local frame, 1/sr: exact dielectric
 * Fresnel (model 0) or Schlick (model 1) at wo.h. */
float sc_specular(vector wi, vector wo, float alpha, float n1, float n2, int model)
{
  if (wi[2] <= 0.0 || wo[2] <= 0.0) {
    return 0.0;
  }
  vector s = wi + wo;
  float q = sqrt(max(dot(s, s), 1e-30));
  float cos_i = clamp(wi[2], 0.0, 1.0);
  float cos_o = clamp(wo[2], 0.0, 1.0);
  float g = 1.0 / (1.0 + sc_smith_lambda_beckmann(cos_i, alpha) +
                   sc_smith_lambda_beckmann(cos_o, alpha));
  float r0 = ((n1 - n2) / (n1 + n2)) * ((n1 - n2) / (n1 + n2));
  float fres = (model == 1) ? sc_fresnel_schlick(q / 2.0, r0) :
                              ((n1 == n2) ? 0.0 : sc_fresnel_dielectric(q / 2.0, n1, n2));
  return sc_beckmann_d(s[2] / q, alpha) * g * fres /
         (4.0 * max(cos_i, SC_COS_EPS) * max(cos_o, SC_COS_EPS));
}

/* What the glossy keeps of the specular reflection against a white light (brdf.specular_loss_rgb):
 * 1 - TIS, TIS = (4 pi n1 sigma / lambda)^2 cos_i cos_o averaged over each channel's weights, which
 * is exact as TIS is linear in 1/lambda^2 (<(1 um/lambda)^2> per channel: brdf.inv_lambda2_rgb);
 * cos_i cos_o (not cos_o^2) keeps the glossy reciprocal; sigma^2 the spectrum's height variance
 * (times the Diffraction weight), clamped to [0, 1]. */
#define SC_INV_LAM2_UM2 color(2.83923850, 3.46730782, 4.89477608)
color sc_specular_keep(float cos_i, float cos_o, float sigma2_m2, float n1)
{
  float a = 4.0 * SC_PI * n1;
  float cc = clamp(cos_i, 0.0, 1.0) * clamp(cos_o, 0.0, 1.0);
  color keep = color(1.0) - (a * a * cc * max(sigma2_m2, 0.0) * 1e12) * SC_INV_LAM2_UM2;
  return clamp(keep, color(0.0), color(1.0));
}

/* The lambda-free angular factor g of rho_d (brdf.direct_geometry):
 * model 0 4 cos_i cos_o Q; model 1 F_Schlick(q/2) q^4 / (4 cos_i cos_o). */
float sc_diffraction_geometry(vector wi, vector wo, float n1, float n2, int model)
{
  if (wi[2] <= 0.0 || wo[2] <= 0.0) {
    return 0.0;
  }
  float ci = clamp(wi[2], 0.0, 1.0);
  float co = clamp(wo[2], 0.0, 1.0);
  if (model == 1) {
    vector s = wi + wo;
    float q2 = dot(s, s);
    float r0 = ((n1 - n2) / (n1 + n2)) * ((n1 - n2) / (n1 + n2));
    return sc_fresnel_schlick(sqrt(q2) / 2.0, r0) * q2 * q2 /
           (4.0 * max(ci, SC_COS_EPS) * max(co, SC_COS_EPS));
  }
  return 4.0 * ci * co * sc_rayleigh_rice_q(wi, wo, n1, n2);
}

/* Reference wavelength (nm) of the paper model's lambda^-2 weight (brdf.PAPER_REF_NM). */
#define SC_PAPER_REF_NM 550.0

/* The wavenumber whose square the lobes' weight carries (brdf.spectral_prefactor over
 * 4 pi^2 kk^2, the (lambda/n1)^2 of the lobe's solid angle taken out): kk = n1/lambda (1/m)
 * for Rayleigh-Rice's lambda^-4, the fixed n1/lambda_ref for the paper's lambda^-2. */
float sc_lobe_wavenumber(float kk, float n1, int model)
{
  return (model == 1) ? n1 / (SC_PAPER_REF_NM * 1e-9) : kk;
}

/* Everything in rho_d but g and the PSD (brdf.spectral_prefactor): 4 pi^2 (n1/lambda)^4
 * = 4 pi^2 kk^4, kk = n1/lambda in 1/m; the paper (model 1): 4 pi^2 kk^2 (n1/lambda_ref)^2. */
float sc_diffraction_prefactor(float kk, float n1, int model)
{
  if (model == 1) {
    float kw = sc_lobe_wavenumber(kk, n1, model);
    return 4.0 * SC_PI * SC_PI * kk * kk * kw * kw;
  }
  return 4.0 * SC_PI * SC_PI * kk * kk * kk * kk;
}

/* The scattering blur on the hemisphere (precompute/hemisphere_blur.py): a Gaussian of sigma
 * alpha in the projected disk about each order's exit.  sc_propagating_mass: the part of it
 * inside the unit disk, Phi((1 - r)/alpha - alpha/2), 0 at and beyond the horizon
 * (hemisphere_blur.propagating_mass). */
float sc_propagating_mass(float r, float alpha)
{
  if (r >= 1.0) {
    return 0.0;
  }
  float x = (1.0 - r) / alpha - 0.5 * alpha;
  return 0.5 * erfc(-x * 0.70710678118654752);
}

/* Width of the horizon band, in alpha, of hemisphere_blur.blurred_geometry (HORIZON_BAND_ALPHAS). */
#define SC_HORIZON_BAND_ALPHAS 3.5

/* g(wi, c) at the exit c = (cx, cy) of the projected disk, 0 at and beyond the horizon. */
float sc_geometry_at(vector wi, float cx, float cy, float n1, float n2, int model)
{
  float r2 = cx * cx + cy * cy;
  if (r2 >= 1.0) {
    return 0.0;
  }
  return sc_diffraction_geometry(wi, vector(cx, cy, sqrt(1.0 - r2)), n1, n2, model);
}

/* The direct path's angular factor (hemisphere_blur.blurred_geometry): (hbar, vx, vy) with the
 * diffraction L_a(s) hbar + v . grad L_a(s), the order-by-order blur of h(c) = g(wi, c)/Z(c) to
 * first order in the kernel.  Away from the horizon hbar = g(wi, wo), v = alpha^2 grad h by central
 * differences over alpha/2; near it the kernel's mean and radial first moment along wo's radial
 * line (eight Gauss-Legendre nodes over r' in [r - 4 alpha, 1] in u = sqrt(1 - r')) and the
 * differences across the radius, blended in over the band's last alpha. */
vector sc_blurred_geometry(vector wi, vector wo, float n1, float n2, int model, float alpha)
{
  float g0 = sc_diffraction_geometry(wi, wo, n1, n2, model);
  if (!(alpha > 0.0) || wo[2] <= 0.0) {
    return vector(g0, 0.0, 0.0);
  }
  float r = hypot(wo[0], wo[1]);
  float eps = 0.5 * alpha;
  float vx = 0.0;
  float vy = 0.0;
  if (r + eps < 1.0) {
    float a2 = alpha * alpha / (2.0 * eps);
    vx = a2 * (sc_geometry_at(wi, wo[0] + eps, wo[1], n1, n2, model) - sc_geometry_at(wi, wo[0] - eps, wo[1], n1, n2, model));
    vy = a2 * (sc_geometry_at(wi, wo[0], wo[1] + eps, n1, n2, model) - sc_geometry_at(wi, wo[0], wo[1] - eps, n1, n2, model));
  }
  float wb = clamp((SC_HORIZON_BAND_ALPHAS + 1.0) - (1.0 - r) / alpha, 0.0, 1.0);
  if (!(wb > 0.0)) {
    return vector(g0, vx, vy);
  }
  float xs[8] = { -0.9602898564975362, -0.7966664774136267, -0.525532409916329, -0.18343464249564978,
                  0.18343464249564978, 0.525532409916329, 0.7966664774136267, 0.9602898564975362 };
  float ws[8] = { 0.10122853629037706, 0.22238103445337443, 0.3137066458778869, 0.36268378337836166,
                  0.36268378337836166, 0.3137066458778869, 0.22238103445337443, 0.10122853629037706 };
  float lo = max(r - 4.0 * alpha, 0.0);
  float u_max = sqrt(1.0 - min(lo, 1.0));
  float dx = wo[0] / max(r, 1e-30);
  float dy = wo[1] / max(r, 1e-30);
  float hbar = 0.0;
  float mom = 0.0;
  for (int k = 0; k < 8; k++) {
    float u = 0.5 * u_max * (xs[k] + 1.0);
    float rp = 1.0 - u * u;
    float z = max(sc_propagating_mass(rp, alpha), 1e-30);
    float t = (r - rp) / alpha;
    float kern = exp(-0.5 * t * t) / (alpha * 2.50662827463100050);
    float f = 0.5 * u_max * ws[k] * kern * sc_geometry_at(wi, rp * dx, rp * dy, n1, n2, model) / z * 2.0 * u;
    hbar += f;
    mom += f * t;
  }
  float radial = -alpha * mom;
  float tang = -vx * dy + vy * dx; /* across the radius: the differences */
  float bx = radial * dx - tang * dy;
  float by = radial * dy + tang * dx;
  return vector((1.0 - wb) * g0 + wb * hbar, (1.0 - wb) * vx + wb * bx, (1.0 - wb) * vy + wb * by);
}

/* Cone falloff of a spot light as Cycles applies it: smoothstep over the blend band,
 * spot = (cos of the half angle, blend width in cos = (1 - cos half) * blend, unused);
 * cos_axis: cos of the angle between the spot's axis and the direction to the point
 * (Cycles' spot_attenuation; addon/lights.py drives spot from spot_size and spot_blend). */
float sc_spot_falloff(float cos_axis, vector spot)
{
  return smoothstep(0.0, 1.0, (cos_axis - spot[0]) / max(spot[1], 1e-6));
}

#endif /* STRUCTCOLOR_FORMULAS_H */
