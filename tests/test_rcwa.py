"""The diffraction efficiency against an independent solver: RCWA (grcwa) on shallow gratings.

The paper's regime (DESIGN.md §1): T = 190–230 nm, water over n2 = 1.56,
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
