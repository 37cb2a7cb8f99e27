"""Deep structures leave first-order theory: the build, ``info``, the manifest and the panel say so.

The limit (``precompute.first_order.FIRST_ORDER_LIMIT``) is measured against
RCWA (grcwa) in ``bench/first_order.py validity``; the RCWA case below holds
it there: one grating on either side of it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from structcolor.precompute import brdf
from structcolor.precompute.first_order import FIRST_ORDER_LIMIT, first_order_check, rayleigh_parameter
from structcolor.precompute.synthetic import sinusoidal_grating

PERIOD_M = 450e-9
PIXEL = "28.125nm"  # 16 px per period


def _grating_file(tmp_path: Path, depth_nm: float) -> Path:
    path = tmp_path / f"grating{depth_nm:.0f}.npy"
    np.save(path, sinusoidal_grating(PERIOD_M, depth_nm * 1e-9, size_px=512).heights_m)
    return path


def _build(cli, tmp_path: Path, depth_nm: float, *extra: str):
    out = tmp_path / f"t{depth_nm:.0f}"
    r = cli("build", str(_grating_file(tmp_path, depth_nm)), "--pixel-size", PIXEL, "--period-mean", "450nm",
            "--period-std", "45nm", "--medium", "air", "--resolution", "128", "-o", str(out), "--json", *extra)
    assert r.returncode == 0, r.stderr
    return r, out


@pytest.mark.parametrize("units", ["physical", "relative"])
def test_deep_grating_build_is_outside_first_order_shallow_is_not(cli, tmp_path, units):
    """60 nm deep (band RMS 21.2 nm, 4π σ/380 nm = 0.70): outside; 15 nm (0.18): within, no note."""
    deep, deep_dir = _build(cli, tmp_path, 60.0, "--units", units)
    fo = json.loads(deep.stdout)["first_order"]
    assert fo["within"] is False and fo["rayleigh_parameter"] == pytest.approx(rayleigh_parameter(60e-9 / 8**0.5, 1.0), rel=1e-3)
    notes = [line for line in deep.stderr.splitlines() if "first order" in line]
    assert len(notes) == 1 and "outside first order" in notes[0] and "0.70" in notes[0], deep.stderr
    # the furnace (1.037 F at 60°, 700 nm in physical units) decides the note's second half
    assert fo["albedo_bound_holds"] is (fo["albedo_over_fresnel"] <= 1.02)
    assert ("the albedo bound holds" in notes[0]) is fo["albedo_bound_holds"]
    assert units == "relative" or not fo["albedo_bound_holds"]
    manifest = json.loads((deep_dir / "manifest.json").read_text())
    assert manifest["first_order"]["within"] is False and manifest["first_order"]["limit"] == FIRST_ORDER_LIMIT
    cached, _ = _build(cli, tmp_path, 60.0, "--units", units)  # a cache hit says it too
    assert json.loads(cached.stdout)["cached"] and "outside first order" in cached.stderr

    shallow, _ = _build(cli, tmp_path, 15.0, "--units", units)
    fo = json.loads(shallow.stdout)["first_order"]
    assert fo["within"] is True and fo["rayleigh_parameter"] < 0.2
    assert "outside first order" not in shallow.stderr, shallow.stderr
    # a note only where the furnace fails (relative units scale this sharp grating to the energy cap)
    assert shallow.stderr.count("first order") == (0 if fo["albedo_bound_holds"] else 1), shallow.stderr
    if units == "physical":
        assert fo["albedo_bound_holds"] is True and shallow.stderr == ""


def test_info_says_the_scan_is_outside_first_order(cli, tmp_path):
    deep = cli("info", str(_grating_file(tmp_path, 60.0)), "--pixel-size", PIXEL, "--json")
    assert deep.returncode == 0, deep.stderr
    fo = json.loads(deep.stdout)["first_order"]
    assert fo["within"] is False and fo["band_rms_m"] == pytest.approx(60e-9 / 8**0.5, rel=0.01)
    assert deep.stderr.count("outside first order") == 1
    shallow = cli("info", str(_grating_file(tmp_path, 15.0)), "--pixel-size", PIXEL, "--json")
    assert json.loads(shallow.stdout)["first_order"]["within"] is True and "outside first order" not in shallow.stderr


def test_albedo_bound_is_the_furnace_of_the_tables(tmp_path):
    """first_order.albedo_over_fresnel is the white furnace of tests/test_physics.py (its own quadrature of
    the glossy) on the tables' sampled incidences; a 60 nm grating in physical units exceeds F + 2 % and
    says so; the paper model is never held to the bound."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from test_physics import glossy_albedo

    from structcolor.precompute import first_order as fo
    from structcolor.precompute.params import BuildParams
    from structcolor.precompute.tables import build_tables

    params = BuildParams(period_mean_m=PERIOD_M, period_std_m=0.1 * PERIOD_M, medium_ior=1.0, resolution=128)
    hf = sinusoidal_grating(PERIOD_M, 60e-9, size_px=256)
    phys = build_tables(hf, params, units="physical")
    check = phys.manifest["first_order"]
    lam = np.array(fo.FURNACE_LAM_NM)
    worst = 0.0
    for theta in (30.0, 60.0):  # where the uniform-cos θo quadrature resolves the lobe
        fres = float(brdf.fresnel_dielectric(np.cos(np.radians(theta)), 1.0, phys.n2))
        for phi in fo.FURNACE_PHI_DEG:
            wi = brdf.direction(theta, phi)
            total = glossy_albedo(phys, wi, lam_nm=lam, units="physical") + brdf.diffraction_efficiency(phys, wi, lam, "physical")
            worst = max(worst, float(np.max(total / fres)))
    assert check["albedo_at"]["theta_deg"] in (30.0, 60.0)
    assert check["albedo_over_fresnel"] == pytest.approx(worst, rel=2e-3)
    assert check["albedo_over_fresnel"] > fo.ALBEDO_BOUND and check["albedo_bound_holds"] is False
    assert "albedo bound does not hold" in fo.first_order_note(check, 21.2e-9)
    paper = build_tables(hf, params, units="relative", model="paper").manifest["first_order"]
    assert paper["albedo_bound_holds"] is False and paper["albedo_over_fresnel"] is None


def test_glossy_albedo_matches_a_fine_grid():
    """The furnace's Gauss–Hermite glossy albedo against a fine (θo, φo) grid about the lobe, 0–89°."""
    from structcolor.precompute.first_order import glossy_directional_albedo
    from structcolor.precompute.params import BuildParams
    from structcolor.precompute.tables import build_tables

    t = build_tables(sinusoidal_grating(PERIOD_M, 15e-9, size_px=128), BuildParams(
        period_mean_m=PERIOD_M, period_std_m=0.1 * PERIOD_M, medium_ior=1.33, resolution=64), units="physical")
    for theta in (0.0, 45.0, 75.0, 89.0):
        wi = brdf.direction(theta, 0.0)
        got = glossy_directional_albedo(t, wi, np.array([1e6]), "physical")[0]  # λ = 1 mm: nothing lost
        tho = np.radians(np.linspace(max(theta - 30.0, 0.0), 90.0, 1200))
        half = 180.0 if theta < 30.0 else 30.0  # about the normal the lobe spans every azimuth
        pho = np.radians(180.0 + np.linspace(-half, half, 1000))
        tt, pp = np.meshgrid(tho, pho, indexing="ij")
        wo = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)], axis=-1).reshape(-1, 3)
        dw = (tho[1] - tho[0]) * (pho[1] - pho[0]) * np.sin(tt).ravel()
        ref = float(np.sum(brdf.glossy_per_sr(t, wi, wo) * wo[:, 2] * dw))
        assert got == pytest.approx(ref, rel=0.01), (theta, got, ref)


def test_limit_brackets_rcwa():
    """One grating (air, T 600 nm, 60 nm deep, 30°) at two wavelengths: 4π σ/λ = 0.38 (700 nm) is within
    10 % of RCWA, 0.44 (600 nm) is beyond it; the limit lies between."""
    pytest.importorskip("grcwa")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    import first_order as bench

    ratios = {}
    for lam in (700.0, 600.0):
        row = bench.validity_row("air", 600.0, 60.0, 30.0, lam)
        ratios[round(row["rayleigh"], 3)] = row["rr_over_rcwa"]
    (g_in, r_in), (g_out, r_out) = sorted(ratios.items())
    assert g_in < FIRST_ORDER_LIMIT <= g_out
    assert abs(r_in - 1.0) <= 0.10 < abs(r_out - 1.0), ratios


def test_panel_says_outside_first_order(tmp_path, user_dir):
    bpy = pytest.importorskip("bpy")
    from types import SimpleNamespace

    import structcolor
    from structcolor.addon import panels, state
    from structcolor.precompute.params import BuildParams
    from structcolor.precompute.tables import build_tables, write_tables

    bpy.ops.wm.read_homefile(use_factory_startup=True)
    structcolor.register()
    try:
        s = bpy.context.scene.structcolor
        params = BuildParams(period_mean_m=PERIOD_M, period_std_m=0.1 * PERIOD_M, medium_ior=1.0, resolution=128)
        for depth, outside in ((60e-9, True), (15e-9, False)):
            d = write_tables(build_tables(sinusoidal_grating(PERIOD_M, depth, size_px=256), params), tmp_path / f"p{depth:g}")
            state.show_tables(s, d)
            s.scan_loaded, s.tables_ready = True, True
            log: list = []
            sys.path.insert(0, str(Path(__file__).resolve().parent))
            from test_addon import _FakeLayout

            panels.draw_main(_FakeLayout(log), SimpleNamespace(scene=bpy.context.scene, space_data=None))
            labels = " ".join(text for kind, text in log if kind == "label")
            assert ("outside first order" in labels) is outside, labels
    finally:
        structcolor.unregister()
        bpy.ops.wm.read_homefile(use_factory_startup=True)


def test_furnace_on_coarse_blocks_equals_the_full_sum(monkeypatch):
    """The furnace sums 512² tables over 4 × 4 blocks: the same largest ratio as over every texel (1e-3)."""
    from structcolor.precompute import first_order as fo
    from structcolor.precompute.params import BuildParams
    from structcolor.precompute.tables import build_tables

    t = build_tables(sinusoidal_grating(PERIOD_M, 30e-9, size_px=256), BuildParams(
        period_mean_m=PERIOD_M, period_std_m=0.1 * PERIOD_M, medium_ior=1.0, resolution=512), units="physical")
    assert fo._furnace_tables(t).resolution == fo.FURNACE_MAX_RESOLUTION < t.resolution
    coarse = fo.white_furnace(t, "physical")
    monkeypatch.setattr(fo, "FURNACE_MAX_RESOLUTION", 512)
    full = fo.white_furnace(t, "physical")
    assert coarse["albedo_over_fresnel"] == pytest.approx(full["albedo_over_fresnel"], rel=1e-3)
    assert (coarse["theta_deg"], coarse["lambda_nm"]) == (full["theta_deg"], full["lambda_nm"])
