"""The diffraction efficiency against an independent solver: RCWA (grcwa) on shallow gratings.

The paper's regime: T = 190–230 nm, water over n2 = 1.56,
back-scatter at 45–85°, depth 10–30 nm, TE/TM mean.  ``brdf.diffraction_efficiency``
(the ``efficiency`` verb) of the default Rayleigh–Rice model must agree
within 10 %; the paper's Kirchhoff/Stam factor overestimates there, more
so toward grazing.  The first order exits obliquely in every case (the
Bessel test in test_physics.py sits at 5.7°, where the obliquity factor is
1.005 and cannot tell the models apart).  bench/rcwa.py runs the full table.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

pytest.importorskip("grcwa")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import rcwa  # noqa: E402

CASES = [
    ("sinusoid", 230.0, 20.0, 60.0, 450.0),  # sin θo = −0.61
    ("lamellar", 230.0, 30.0, 45.0, 420.0),  # sin θo = −0.67
    ("lamellar", 190.0, 10.0, 75.0, 420.0),  # sin θo = −0.70
    ("lamellar", 230.0, 20.0, 85.0, 480.0),  # grazing incidence, sin θo = −0.57
]


@pytest.mark.slow
@pytest.mark.parametrize("kind, period_nm, depth_nm, theta_deg, lam_nm", CASES)
def test_efficiency_matches_rcwa(kind, period_nm, depth_nm, theta_deg, lam_nm):
    ref = rcwa.rcwa_diffracted_fraction(kind, period_nm * 1e-9, depth_nm * 1e-9, theta_deg, lam_nm)
    assert 1e-5 < ref < 1e-2  # a shallow grating: a weak first order, as in the paper
    rr = rcwa.structcolor_fraction(kind, period_nm * 1e-9, depth_nm * 1e-9, theta_deg, lam_nm, "rayleigh-rice")
    assert abs(rr / ref - 1.0) <= 0.10, (rr, ref, rr / ref)
    paper = rcwa.structcolor_fraction(kind, period_nm * 1e-9, depth_nm * 1e-9, theta_deg, lam_nm, "paper")
    # The Kirchhoff factor is what the default replaced.  The paper model weights by the paper's λ⁻²
    # (equal to λ⁻⁴ at λ_ref = 550 nm, a convention of its physical units): compare its angular
    # factor with the λ⁻⁴ weight restored, (λ_ref/λ)².
    from structcolor.precompute.brdf import PAPER_REF_NM

    kirchhoff = paper * (PAPER_REF_NM / lam_nm) ** 2
    assert kirchhoff / ref > 1.10, kirchhoff / ref


#: Default builds against RCWA's ideal gratings (bench/rcwa.py --defaults): every option as a user gets it
#: (coherence window, scattering blur, resolution) but ``--layers-sigma 0``, since an ideal grating has
#: one layer; exits up to |sin θo| = 0.97, water and air.
NO_LAYER_CASES = [
    # medium n1, T nm, depth nm, θi, λ nm
    (1.33, 230.0, 20.0, 60.0, 450.0),  # sin θo = −0.61
    (1.33, 190.0, 10.0, 75.0, 420.0),  # −0.70
    (1.33, 230.0, 20.0, 88.0, 450.0),  # grazing in, −0.47 out
    (1.33, 190.0, 10.0, 45.0, 419.0),  # −0.95 out: the tube's flanks
    (1.0, 600.0, 10.0, 0.0, 580.0),  # air, normal incidence, −0.967
    (1.0, 300.0, 30.0, 80.0, 570.0),  # air, −0.915
]
#: The full default build (layer blur 0.41 cycles/µm too) where the periods it spreads the line over still
#: propagate; near grazing exits half of them do not (bench/rcwa.py --defaults: 0.45–0.56×).
DEFAULT_CASES = [(1.33, 230.0, 20.0, 60.0, 450.0), (1.33, 230.0, 20.0, 88.0, 450.0), (1.33, 230.0, 30.0, 45.0, 420.0)]


@pytest.mark.slow
@pytest.mark.parametrize("build, n1, period_nm, depth_nm, theta_deg, lam_nm",
                         [("no-layers", *c) for c in NO_LAYER_CASES] + [("default", *c) for c in DEFAULT_CASES])
def test_default_build_efficiency_matches_rcwa(build, n1, period_nm, depth_nm, theta_deg, lam_nm):
    """What a user's build diffracts, with the scattering blur on, against RCWA: within 10 %, also where the
    order leaves within 15° of the horizon (the blur keeps each order's energy there)."""
    so = rcwa.first_order_sin(theta_deg, lam_nm, period_nm, n1)
    assert 0.4 < abs(so) <= 0.97
    ref = rcwa.rcwa_diffracted_fraction("sinusoid", period_nm * 1e-9, depth_nm * 1e-9, theta_deg, lam_nm, n1)
    got = rcwa.structcolor_fraction("sinusoid", period_nm * 1e-9, depth_nm * 1e-9, theta_deg, lam_nm,
                                    "rayleigh-rice", n1, build)
    assert abs(got / ref - 1.0) <= 0.10, (got, ref, got / ref)


@pytest.mark.slow
def test_evanescent_order_diffracts_nothing():
    """An order past the horizon (air, T = 300 nm, 30°, 500 nm: sin θo = −1.17): RCWA gives it nothing,
    and so does a build with the scattering blur on (the blur spreads only orders that propagate; what is
    left is the scan window's leakage, 10⁻¹¹ of the order's efficiency where it propagates), and the
    default build (with the layer blur's spread of periods, 210–390 nm) at 700 nm, where every period of
    the band is evanescent, exactly."""
    assert rcwa.first_order_sin(30.0, 500.0, 300.0, 1.0) < -1.0
    ref = rcwa.rcwa_diffracted_fraction("sinusoid", 300e-9, 30e-9, 30.0, 500.0, 1.0)
    assert abs(ref) < 1e-12
    prop = rcwa.structcolor_fraction("sinusoid", 300e-9, 30e-9, 30.0, 400.0, "rayleigh-rice", 1.0, "no-layers")
    assert prop > 1e-3  # at 400 nm it propagates (sin θo = −0.83)
    got = rcwa.structcolor_fraction("sinusoid", 300e-9, 30e-9, 30.0, 500.0, "rayleigh-rice", 1.0, "no-layers")
    assert 0.0 <= got <= 1e-9 * prop
    assert rcwa.structcolor_fraction("sinusoid", 300e-9, 30e-9, 30.0, 700.0, "rayleigh-rice", 1.0, "default") == 0.0


def test_efficiency_cli_json(tmp_path, cli):
    """``structcolor efficiency DIR --wi θ,φ --wavelengths SPEC --units physical --json`` (in-process)."""
    import json

    from structcolor.precompute.tables import write_tables

    d = write_tables(rcwa.grating_tables("lamellar", 230e-9, 20e-9), tmp_path / "t")
    r = cli("efficiency", str(d), "--wi", "60,0", "--wavelengths", "420,450,480", "--units", "physical", "--json")
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["wavelength_nm"] == [420.0, 450.0, 480.0] and res["units"] == "physical" and res["model"] == "rayleigh-rice"
    direct = rcwa.structcolor_fraction("lamellar", 230e-9, 20e-9, 60.0, 450.0, "rayleigh-rice")
    assert res["diffracted_fraction"][1] == pytest.approx(direct, rel=1e-6) and direct > 0
    bad = cli("efficiency", str(d), "--wi", "95,0")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--wi" in bad.stderr
