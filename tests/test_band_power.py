"""The layer blur keeps the band's power: physical units stay the scan's heights.

The paper's multi-layer consolidation blurs the power spectrum (σ_m = 0.41
cycles/µm) and band-passes it again.  On a sharp grating the blur is wider
than a ±10 % band, so the second band-pass used to cut most of the power: a
shallow 450 nm sinusoid kept 0.42 of its band variance (band RMS 3.42 nm
against the scan's 5.30 nm) and diffracted 0.32–0.60× what the unblurred
build does.  References: the closed-form RMS of a sinusoid, the unblurred
build, and RCWA (grcwa).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from structcolor.precompute import brdf
from structcolor.precompute.params import BuildParams
from structcolor.precompute.synthetic import sinusoidal_grating
from structcolor.precompute.tables import build_tables

PERIOD_M, DEPTH_M = 450e-9, 15e-9  # a shallow grating: k σ ≪ 1, first order holds (tests/test_first_order.py)
#: (θi, λ nm) where the first orders leave the hemisphere off grazing.
GEOMETRIES = [(0.0, 400.0), (30.0, 500.0), (60.0, 600.0), (45.0, 450.0)]


@functools.lru_cache(maxsize=None)
def _tables(layers_sigma_per_um: float, filt: str = "ideal", shipped: bool = False):
    """Physical-unit tables of the grating; ``shipped``: the coherence window and scattering blur as shipped, else off."""
    hf = sinusoidal_grating(PERIOD_M, DEPTH_M, size_px=512)  # 32 whole periods
    rest = {} if shipped else {"coherence_fwhm_m": float("inf"), "scatter_blur": 0.0}
    params = BuildParams(period_mean_m=PERIOD_M, period_std_m=0.1 * PERIOD_M, medium_ior=1.0, material_ior=1.56,
                         layers_sigma_per_um=layers_sigma_per_um, filter=filt, resolution=512, **rest)
    return build_tables(hf, params, units="physical")


def _efficiency(tables, theta: float, lam: float) -> float:
    return float(brdf.diffraction_efficiency(tables, brdf.direction(theta, 0.0), [lam])[0])


@pytest.mark.parametrize("filt", ["ideal", "gaussian"])
def test_default_layer_blur_keeps_the_band_rms(filt):
    """Band RMS of the default build = the sinusoid's A/(2√2) (ideal band) and = the unblurred build's (any filter)."""
    default = BuildParams().layers_sigma_per_um
    assert default > 0
    blurred, sharp = _tables(default, filt), _tables(0.0, filt)
    rms = blurred.manifest["band"]["band_rms_m"]
    assert rms == pytest.approx(sharp.manifest["band"]["band_rms_m"], rel=1e-9)
    if filt == "ideal":
        assert rms == pytest.approx(DEPTH_M / (2.0 * math.sqrt(2.0)), rel=0.01)
    # what the glossy loses is the same surface's scatter
    assert brdf.scattered_variance_m2(blurred, "physical") == pytest.approx(brdf.scattered_variance_m2(sharp, "physical"), rel=1e-6)


def test_manifest_says_what_the_layer_blur_kept():
    blurred, sharp = _tables(BuildParams().layers_sigma_per_um), _tables(0.0)
    kept = blurred.manifest["band"]["layer_blur_kept"]
    assert 0.2 < kept < 0.8  # what the blur alone would have left of this sharp grating's band
    assert sharp.manifest["band"]["layer_blur_kept"] == 1.0
    assert "without the blur" in blurred.manifest["band"]["power"]


@pytest.mark.parametrize("shipped", [False, True])
@pytest.mark.parametrize("theta, lam", GEOMETRIES)
def test_default_layer_blur_keeps_the_diffracted_power(theta, lam, shipped):
    """Diffraction efficiency of the default layer blur within 10 % of the ``--layers-sigma 0`` build
    (measured 0.954–1.017×), the other options off or as shipped."""
    blurred = _efficiency(_tables(BuildParams().layers_sigma_per_um, shipped=shipped), theta, lam)
    sharp = _efficiency(_tables(0.0, shipped=shipped), theta, lam)
    assert sharp > 0 and abs(blurred / sharp - 1.0) <= 0.10, blurred / sharp


def test_default_layer_blur_matches_rcwa():
    """The blurred build's efficiency against an independent solver (30°, 500 nm): within 10 %."""
    pytest.importorskip("grcwa")
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from first_order import rcwa_reflection

    ref, _ = rcwa_reflection(PERIOD_M, DEPTH_M, 30.0, 500.0, 1.0, 1.56)
    got = _efficiency(_tables(BuildParams().layers_sigma_per_um), 30.0, 500.0)
    assert abs(got / ref - 1.0) <= 0.10, got / ref
    assert np.isfinite(got)
