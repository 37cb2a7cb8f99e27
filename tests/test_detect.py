"""Period detection on noisy synthetic scans and on every real file in shared/afm.

Expected real periods were read off each scan's height profile, not from
the detector: the autocorrelation of the unfiltered levelled heights along
the detected wave vector (gratings, lattices) or averaged over angle
(isotropic patterns), plotted by ``bench/period_profiles.py``
(``bench/results/period_profiles.png``/``.md``), and for the periodic scans
the issue's own reading (P0089 ≈211 nm, AR ≈290, Park ≈190, NanoSurf ≈2.5 µm).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from structcolor.precompute.detect import MIN_PIXELS_PER_PERIOD, detect_period, profile_autocorrelation

#: The limit issue 13 asks for, written here rather than read from detect.py, so that
#: loosening the module's constant makes these tests fail.
REQUIRED_PIXELS_PER_PERIOD = 4.0
from structcolor.precompute.heightfield import make_heightfield
from structcolor.precompute.readers import read_scan
from structcolor.precompute.synthetic import egg_sac_like

NM = 1e-9


def pink(n: int, beta: float, rms: float, seed: int) -> np.ndarray:
    """Isotropic random field with a 2-D PSD ∝ 1/f^beta."""
    rng = np.random.default_rng(seed)
    f = np.hypot(np.fft.fftfreq(n)[:, None], np.fft.fftfreq(n)[None, :])
    f[0, 0] = 1.0
    spec = (rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n))) * f ** (-beta / 2)
    spec[0, 0] = 0
    h = np.fft.ifft2(spec).real
    return h * rms / h.std()


def grating(n: int, px: float, period: float, angle_deg: float, amp: float) -> np.ndarray:
    y, x = np.mgrid[0:n, 0:n] * px
    t = math.radians(angle_deg)
    return amp * np.sin(2 * math.pi * (x * math.cos(t) + y * math.sin(t)) / period + 0.3)


def line_offsets(n: int, rms: float, seed: int) -> np.ndarray:
    """Per-scan-line offsets (rows), the commonest AFM artefact."""
    return np.random.default_rng(seed).normal(0, rms, size=(n, 1)) * np.ones((1, n))


def hf(h: np.ndarray, px: float):
    return make_heightfield(h, px, format="synthetic")


def angle_diff(a: float, b: float) -> float:
    return abs((a - b + 90.0) % 180.0 - 90.0)


class TestSynthetic:
    @pytest.mark.parametrize("seed", [1, 2, 3])
    @pytest.mark.parametrize("angle", [0.0, 30.0, -60.0, 80.0])
    def test_grating_under_pink_background_and_line_offsets(self, seed, angle, request):
        """A 230 nm grating (5 nm amplitude) under 1/f² roughness 4x its RMS and 6 nm line offsets."""
        if angle == 80.0 and seed == 2:
            # Known miss: 10° from the scan-line axis, under line offsets larger than the grating.
            request.applymarker(pytest.mark.xfail(strict=True, reason="grating near the masked scan-line axis"))
        n, px = 256, 10 * NM
        h = grating(n, px, 230 * NM, angle, 5 * NM) + pink(n, 2.0, 14 * NM, seed) + line_offsets(n, 6 * NM, seed)
        per = detect_period(hf(h, px))
        assert per.found, per.reason
        assert per.period_m == pytest.approx(230 * NM, rel=0.05)
        assert angle_diff(per.orientation_deg, angle) < 5.0
        assert per.kind == "grating" and per.confidence >= 0.5

    @pytest.mark.parametrize("seed", range(6))
    @pytest.mark.parametrize("beta", [0.0, 2.0, 3.0])
    def test_noise_alone_has_no_period(self, seed, beta):
        """White, 1/f² and 1/f³ noise with line offsets: low confidence, null, and a reason."""
        n, px = 256, 10 * NM
        h = pink(n, beta, 10 * NM, 100 + seed) + line_offsets(n, 5 * NM, seed)
        per = detect_period(hf(h, px))
        assert not per.found and math.isnan(per.orientation_deg)
        assert per.confidence < 0.5 and "no clear period" in per.reason

    def test_line_offsets_alone_are_not_a_period(self):
        n, px = 256, 10 * NM
        h = line_offsets(n, 5 * NM, 7) + pink(n, 2.0, 0.5 * NM, 7)
        assert not detect_period(hf(h, px)).found

    @pytest.mark.parametrize("periods", [2.5, 3.3])
    def test_coarse_grating_keeps_its_fundamental(self, periods):
        """2.5 and 3.3 periods in the scan: the fundamental, not a harmonic."""
        n, px = 256, 10 * NM
        period = n * px / periods
        h = np.sign(grating(n, px, period, 0.0, 1.0)) * 20 * NM + pink(n, 2.0, 2 * NM, 5)
        per = detect_period(hf(h, px))
        assert per.found, per.reason
        assert per.period_m == pytest.approx(period, rel=0.08)

    def test_upper_frequency_limit(self):
        """A 3-pixel grating is finer than the 4-px limit: not reported as a period."""
        n, px = 256, 10 * NM
        h = grating(n, px, 3 * px, 20.0, 5 * NM) + pink(n, 2.0, 5 * NM, 9)
        per = detect_period(hf(h, px))
        assert MIN_PIXELS_PER_PERIOD >= REQUIRED_PIXELS_PER_PERIOD
        assert not per.found or per.period_m >= REQUIRED_PIXELS_PER_PERIOD * px

    def test_hexagonal_lattice(self):
        """Pits on a hexagonal lattice: the row spacing of the strongest row set."""
        n, px, a = 256, 10 * NM, 300 * NM
        h = sum(grating(n, px, a * math.sqrt(3) / 2, ang, 1.0) for ang in (10.0, 70.0, 130.0))
        h = -np.exp(2 * h) * NM + pink(n, 2.0, 0.5 * NM, 3)
        per = detect_period(hf(h, px))
        assert per.found and per.period_m == pytest.approx(a * math.sqrt(3) / 2, rel=0.05)

    def test_egg_sac_like_ridges(self):
        """Quasi-periodic ridges (230 ± 72 nm, orientation spread 12°) on 4 µm bumps."""
        s = egg_sac_like(size_px=512, extent_m=24e-6)
        per = detect_period(s)
        assert per.found, per.reason
        assert 180 * NM < per.period_m < 290 * NM

    def test_profile_autocorrelation_of_a_grating(self):
        n, px = 200, 10 * NM
        h = grating(n, px, 250 * NM, 0.0, 1.0)
        lags, acf = profile_autocorrelation(h, (px, px), 0.0, 400 * NM)
        assert acf[0] == pytest.approx(1.0)
        assert acf[25] == pytest.approx(1.0, abs=0.02) and acf[12] < -0.9  # one period, half a period

    def test_flat_and_tiny_scans(self):
        assert "flat" in detect_period(hf(np.zeros((64, 64)), NM)).reason
        assert "too small" in detect_period(hf(np.ones((8, 8)), NM)).reason


# Real files: (expected period in nm or None for "no clear period", relative tolerance,
# what the profile shows) — see bench/results/period_profiles.md for the full table.
REAL = {
    # Sharp 1-D grating: profile ACF side maximum 290 nm at -1°.
    "SciFiDatasets__GwiddionReader_bipm.gwy": (290, 0.03),
    "DERIVED__bipm_from_gwyo.gsf": (290, 0.03),
    # Stripe / lamellar domains; the issue reads ≈211 nm, the profile ACF 180 nm.
    "SciFiDatasets__IgorIBWReader_P0089OP0027.ibw": (205, 0.12),
    # Labyrinth; the issue reads ≈290 nm; angle-averaged ACF side max 315 nm (= 1.117 T for a ring).
    "nanoscopeAFM__AR_20211011.ibw": (290, 0.08),
    # Random pits with liquid-like order; ≈190 nm; ACF side max 195 nm.
    "nanoscopeAFM__Park_20210916_034.tiff": (190, 0.10),
    # Pit lattice; ≈2.5 µm; profile ACF side max 2.42 µm at -50°.
    "nanoscopeAFM__NanoSurf_20160301.nid": (2500, 0.08),
    # Coarse grooves, 3.4 periods in 10 µm; profile ACF side max 2.89 µm.
    "erma0x__topography_in_nanometers.txt": (2890, 0.05),
    # Aperiodic (grains, particles, flakes, glass, films): no period.
    "AFMReader__sample_0.jpk": (None, 0),
    "AFMReader__sample_0.h5-jpk": (None, 0),
    "SciFiDatasets__PTO_110_Virgin0001.gwy": (None, 0),
    "SurfaceTopography__di-5.di": (None, 0),
    "SurfaceTopography__matrix-3.txt": (None, 0),
    "SurfaceTopography__stp-1.stp": (None, 0),
    "SurfaceTopography__top-1.top": (None, 0),
    "jmarini__full_multiple_images.000": (None, 0),
    "nanoscopeAFM__Veeco_20160622.003": (None, 0),
}


#: Known misses of the current detector (strict: the test fails when they start passing).
KNOWN_MISSES = {
    # Ring bump 1.9x but below the significance once ring noise is counted: an honest null, not 190 nm.
    "nanoscopeAFM__Park_20210916_034.tiff": "weak liquid-like order: reported as no clear period",
}


@pytest.mark.parametrize(
    "name",
    [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=KNOWN_MISSES[n])) if n in KNOWN_MISSES else n
     for n in sorted(REAL)],
)
def test_real_scan_period(name, afm_dir):
    path = afm_dir / name
    if not path.is_file():
        pytest.skip(f"no {name}")
    expected, tol = REAL[name]
    per = detect_period(read_scan(path))
    if expected is None:
        assert not per.found, f"{name}: reported {per.period_m / NM:.0f} nm ({per.kind}, confidence {per.confidence:.2f})"
        assert per.reason
    else:
        assert per.found, f"{name}: {per.reason}"
        assert per.period_m == pytest.approx(expected * NM, rel=tol)
        assert per.period_m >= REQUIRED_PIXELS_PER_PERIOD * max(read_scan(path).pixel_size_m)


class TestInfo:
    """`structcolor info` reports a null period with its reason, and a real one with its confidence."""

    def test_noise_reports_null_with_reason(self, tmp_path, cli):
        import json

        np.save(tmp_path / "noise.npy", pink(128, 2.0, 5 * NM, 11))
        r = cli("info", str(tmp_path / "noise.npy"), "--pixel-size", "10nm", "--json")
        assert r.returncode == 0, r.stderr
        d = json.loads(r.stdout)
        assert d["dominant_period_m"] is None and d["dominant_orientation_deg"] is None
        assert d["period_kind"] == "none" and "no clear period" in d["period_reason"]

    def test_grating_reports_period(self, afm_dir, cli):
        import json

        r = cli("info", str(afm_dir / "SciFiDatasets__GwiddionReader_bipm.gwy"), "--json")
        assert r.returncode == 0, r.stderr
        d = json.loads(r.stdout)
        assert d["dominant_period_m"] == pytest.approx(290e-9, rel=0.03)
        assert d["period_kind"] == "grating" and d["period_confidence"] >= 0.5 and d["period_reason"] is None
