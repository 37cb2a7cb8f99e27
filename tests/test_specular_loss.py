"""The glossy's scatter loss: reciprocal, Bennett–Porteus at the mirror pair, and RCWA's zeroth order.

The glossy highlight keeps ``1 − (4π n1 σ/λ)² cos θi cos θo`` of the specular
reflection (``brdf.specular_loss``).  With ``cos² θo`` instead the glossy was
0.3–3.3 % non-reciprocal near the highlight.  RCWA (grcwa) gives the drop of
the zeroth order of shallow gratings, the independent reference for what the
specular beam loses; ``bench/first_order.py specular`` tabulates 0–80°
(bench/README.md).
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np
import pytest

from structcolor.precompute import brdf
from structcolor.precompute.params import BuildParams
from structcolor.precompute.synthetic import egg_sac_like
from structcolor.precompute.tables import build_tables


@functools.lru_cache(maxsize=None)
def _tables(n1: float, units: str):
    return build_tables(egg_sac_like(size_px=256, extent_m=12e-6), BuildParams(period_mean_m=230e-9, period_std_m=72e-9,
                                                                               medium_ior=n1, resolution=128), units=units)


@pytest.mark.parametrize("n1", [1.0, 1.33])
@pytest.mark.parametrize("units", ["relative", "physical"])
def test_glossy_is_reciprocal_near_the_highlight(n1, units):
    """glossy_rgb_per_sr(wi, wo) = glossy_rgb_per_sr(wo, wi) on rings 1–8° about the mirror direction, 0–85°."""
    t = _tables(n1, units)
    assert brdf.scattered_variance_m2(t, units) > 0
    rng = np.random.default_rng(5)
    th_i = rng.uniform(0.0, 85.0, 200)
    ph_i = rng.uniform(-180.0, 180.0, 200)
    wi = brdf.direction(th_i, ph_i)
    wo = brdf.direction(np.clip(th_i + rng.uniform(-8.0, 8.0, 200), 0.0, 89.0), ph_i + 180.0 + rng.uniform(-8.0, 8.0, 200))
    fwd, back = brdf.glossy_rgb_per_sr(t, wi, wo, units), brdf.glossy_rgb_per_sr(t, wo, wi, units)
    assert fwd.max() > 1.0  # the highlight is in the sample
    np.testing.assert_allclose(fwd, back, rtol=1e-12, atol=1e-15 * fwd.max())


#: (n1, T nm, depth nm, λ nm): shallow sinusoids whose orders leave away from grazing (bench/README.md's table).
GRATINGS = [(1.0, 600.0, 30.0, 450.0), (1.33, 450.0, 30.0, 550.0)]


@pytest.mark.parametrize("n1, period_nm, depth_nm, lam", GRATINGS)
def test_loss_matches_rcwa_zeroth_order_at_0_to_40_degrees(n1, period_nm, depth_nm, lam):
    """At the mirror pair the loss is within 15 % of RCWA's zeroth-order drop 1 − R0/R_flat at 0, 20, 40°
    (measured 0.87–1.13×; beyond 50° the cos² law falls below RCWA's drop: 0.2–0.6× at 70–80°)."""
    pytest.importorskip("grcwa")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from first_order import rcwa_reflection

    sigma2 = (depth_nm * 1e-9) ** 2 / 8.0  # a sinusoid of peak-to-peak A has RMS A/(2√2)
    for theta in (0.0, 20.0, 40.0):
        _, r0 = rcwa_reflection(period_nm * 1e-9, depth_nm * 1e-9, theta, lam, n1)
        _, flat = rcwa_reflection(period_nm * 1e-9, 0.0, theta, lam, n1)
        drop = 1.0 - r0 / flat
        loss = 1.0 - float(brdf.specular_loss(sigma2, brdf.direction(theta, 0.0), brdf.direction(theta, 180.0), [lam], n1)[0])
        assert 0.01 < drop < 0.2
        assert abs(loss / drop - 1.0) <= 0.15, (theta, loss, drop)
