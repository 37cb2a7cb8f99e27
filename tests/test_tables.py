"""Tables: alias sampling, spectral weights, atomic writes, cache, real files end to end."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from structcolor.precompute import brdf
from structcolor.precompute.colour_tables import rgb_weights, rgb_weights_exact
from structcolor.precompute.errors import UserError
from structcolor.precompute.params import BuildParams
from structcolor.precompute.readers import read_scan
from structcolor.precompute.synthetic import egg_sac_like
from structcolor.precompute.tables import (
    alias_buckets,
    build_alias_table,
    build_tables,
    cache_key,
    load_tables,
    tables_up_to_date,
    write_tables,
)

ROOT = Path(__file__).resolve().parents[1]
EGG = BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9, resolution=256)


@pytest.fixture(scope="module")
def egg_tables():
    return build_tables(egg_sac_like(size_px=768, extent_m=36e-6), EGG)


class TestAliasTable:
    def test_samples_follow_weights_and_never_zeros(self):
        rng = np.random.default_rng(0)
        w = rng.random((16, 16)) ** 4
        w[3:6, 2:9] = 0.0
        table = build_alias_table(w)
        n = w.size
        u1, u2 = rng.random(400_000), rng.random(400_000)
        k = np.minimum((u1 * n).astype(int), n - 1)
        flat = table.reshape(n, 3)
        keep = u2 < flat[k, 0]
        picked = np.where(keep, k, flat[k, 1].astype(int))
        counts = np.bincount(picked, minlength=n)
        p = (w / w.sum()).ravel()
        assert counts[p == 0].sum() == 0
        expected = p * picked.size
        big = expected > 50
        # Poisson: 5 standard deviations per bin.
        assert np.all(np.abs(counts[big] - expected[big]) < 5 * np.sqrt(expected[big]))
        np.testing.assert_allclose(flat[:, 2], p, rtol=1e-6, atol=1e-12)

    def test_outcome_probabilities_are_exact(self, egg_tables):
        """alias.exr's buckets (threshold, texel, alias texel): P(k) = (Σ_{b: texel_b = k} threshold_b
        + Σ_{b: alias_b = k} (1 − threshold_b)) / M equals w_k / Σw."""
        flat = egg_tables.alias.reshape(-1, 3).astype(np.float64)
        m = flat.shape[0]
        p = np.zeros(m)
        np.add.at(p, flat[:, 1].astype(np.int64), flat[:, 0])
        np.add.at(p, flat[:, 2].astype(np.int64), 1.0 - flat[:, 0])
        p /= m
        w = egg_tables.spectrum.ravel() / egg_tables.spectrum.sum()
        np.testing.assert_allclose(p, w, atol=1e-7 * w.max() + 1e-12)
        assert p[w == 0].max() == 0.0

    def test_buckets_are_a_shuffle_of_the_texel_table(self, egg_tables):
        """Each texel owns one bucket, in an order with no trace of the grid: consecutive buckets
        (one shading point's draws) are independent texels, not neighbours in frequency."""
        per_texel = build_alias_table(egg_tables.spectrum).reshape(-1, 3)
        flat = egg_tables.alias.reshape(-1, 3)
        own = flat[:, 1].astype(np.int64)
        assert np.array_equal(np.sort(own), np.arange(own.size))
        np.testing.assert_array_equal(flat[:, 0], per_texel[own, 0])
        np.testing.assert_array_equal(flat[:, 2], per_texel[own, 1])
        # Texel distance between consecutive buckets: that of two independent uniform texels
        # (mean |Δrow| = N/3 on an N grid), not the 0 or 1 of the grid order.
        n = egg_tables.resolution
        d_row = np.abs(np.diff(own // n))
        assert abs(d_row.mean() / (n / 3) - 1.0) < 0.02
        # Consecutive buckets' powers are uncorrelated (the grid order correlates them strongly).
        w = egg_tables.spectrum.ravel()[own]
        assert abs(np.corrcoef(w[:-1], w[1:])[0, 1]) < 0.01
        assert np.corrcoef(egg_tables.spectrum.ravel()[:-1], egg_tables.spectrum.ravel()[1:])[0, 1] > 0.5

    def test_all_zero_weights_give_empty_table(self):
        table = build_alias_table(np.zeros((4, 4)))
        assert np.all(table == 0)

    def test_alias_indices_are_exact_in_float32(self, egg_tables):
        idx = egg_tables.alias[..., 1:]
        assert np.all(idx == np.round(idx)) and idx.max() < egg_tables.resolution**2

    def test_empty_table_gives_empty_buckets(self):
        assert np.all(alias_buckets(build_alias_table(np.zeros((4, 4)))) == 0)


class TestSpectralWeights:
    def test_white_preserving_and_non_negative(self):
        w = rgb_weights()
        assert w.min() >= 0.0
        np.testing.assert_allclose(w.sum(axis=0), 1.0, rtol=1e-12)

    def test_exact_weights_reproduce_d65_white(self):
        np.testing.assert_allclose(rgb_weights_exact().sum(axis=0), 1.0, rtol=1e-12)

    def test_monochromatic_hues(self):
        w = rgb_weights([450.0, 530.0, 620.0])
        assert np.argmax(w[0]) == 2 and np.argmax(w[1]) == 1 and np.argmax(w[2]) == 0


class TestWriteAndCache:
    def test_round_trip_and_manifest(self, egg_tables, tmp_path):
        out = write_tables(egg_tables, tmp_path / "t")
        manifest = json.loads((out / "manifest.json").read_text())
        for key in ("scan", "params", "band", "grid", "normalisation", "shading", "medium", "diffraction_visible", "cache_key"):
            assert key in manifest
        assert set(manifest["normalisation"]["psd_scale_m4"]) == {"relative", "physical"}
        loaded = load_tables(out)
        np.testing.assert_allclose(loaded.spectrum, egg_tables.spectrum, rtol=1e-6)
        for name in ("spectrum", "alias", "direct"):
            arr = getattr(loaded, name)
            assert np.all(np.isfinite(arr))
        assert not list(tmp_path.glob(".t.tmp-*"))

    def test_cache_key_changes_with_any_parameter(self):
        hf = egg_sac_like(size_px=64, extent_m=6e-6)
        base = cache_key(hf.content_hash(), EGG)
        assert cache_key(hf.content_hash(), EGG) == base
        assert cache_key(hf.content_hash(), EGG.replace(medium_ior=1.0)) != base
        assert cache_key(hf.content_hash(), EGG.replace(filter="gaussian")) != base
        other = hf.replace(heights_m=hf.heights_m * 2)
        assert cache_key(other.content_hash(), EGG) != base

    def test_up_to_date_detects_missing_file(self, egg_tables, tmp_path):
        out = write_tables(egg_tables, tmp_path / "t")
        key = egg_tables.manifest["cache_key"]
        assert tables_up_to_date(out, key)
        assert not tables_up_to_date(out, "0" * 64)
        (out / "alias.exr").unlink()
        assert not tables_up_to_date(out, key)

    def test_replacing_keeps_a_complete_folder(self, egg_tables, tmp_path):
        out = write_tables(egg_tables, tmp_path / "t")
        write_tables(egg_tables, out)
        assert sorted(p.name for p in out.iterdir()) == sorted(
            ["manifest.json", "spectrum.exr", "alias.exr", "rgb_weights.exr", "direct.exr"]
        )
        assert [p.name for p in tmp_path.iterdir()] == ["t"]  # no temporary, no old copy, no lock file

    def test_killed_build_leaves_no_partial_folder(self, tmp_path):
        """SIGKILL a build in the middle of writing: the target is absent or complete."""
        target = tmp_path / "tables"
        code = (
            "import sys, time; sys.path.insert(0, %r); import _bootstrap; _bootstrap.load()\n"
            "import structcolor.precompute.tables as t, structcolor.precompute.table_io as tio\n"
            "from structcolor.precompute.synthetic import egg_sac_like\n"
            "from structcolor.precompute.params import BuildParams\n"
            "tab = t.build_tables(egg_sac_like(size_px=256, extent_m=12e-6), BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9, resolution=128))\n"
            "orig = tio._write_exr\n"
            "def slow(path, data):\n"
            "    orig(path, data); print('wrote', path.name, flush=True); time.sleep(30)\n"
            "tio._write_exr = slow\n"
            "print('key', tab.manifest['cache_key'], flush=True)\n"
            "t.write_tables(tab, %r)\n"
        ) % (str(ROOT), str(target))
        proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
        try:
            tag, key = proc.stdout.readline().split()
            assert tag == "key" and len(key) == 64
            line = proc.stdout.readline()
            assert line.startswith("wrote")
        finally:
            proc.kill()
            proc.wait()
        assert not target.exists()
        leftovers = list(tmp_path.iterdir())
        # Killed after the first texture: only the hidden temporary folder remains, and it is never
        # mistaken for tables, not even under the key it was being built with.
        assert len(leftovers) == 1 and leftovers[0].name.startswith(".tables.tmp-"), leftovers
        assert not tables_up_to_date(leftovers[0], key)


class TestReferenceValues:
    def test_no_nan_over_random_directions(self, egg_tables):
        rng = np.random.default_rng(1)
        th = rng.uniform(0, 90, (500, 2))
        ph = rng.uniform(-180, 180, (500, 2))
        wi, wo = brdf.direction(th[:, 0], ph[:, 0]), brdf.direction(th[:, 1], ph[:, 1])
        rgb = brdf.brdf_rgb_per_sr(egg_tables, wi, wo, np.arange(380.0, 781.0, 10.0))
        assert np.all(np.isfinite(rgb)) and rgb.min() >= 0

    @pytest.mark.parametrize("wi_deg, wo_deg", [((60.0, 0.0), (60.0, 0.0)), ((70.0, 20.0), (40.0, -10.0))])
    def test_order_blur_converges_in_its_quadrature(self, egg_tables, wi_deg, wo_deg):
        """The lobes' expectation (the order-by-order blur at 4 nm, texel centres, as
        bench/path_agreement.py takes it) within 1 % of the material's (1 nm) and of 1 nm with 2² points
        per texel (the shader jitters inside the texel): the quadrature is not what separates the paths."""
        wi, wo = brdf.direction(*wi_deg), brdf.direction(*wo_deg)
        base = brdf.rendered_diffraction_rgb_per_sr(egg_tables, wi, wo, lam_step_nm=4.0)
        exact = brdf.material_rgb_per_sr(egg_tables, wi, wo) - brdf.glossy_rgb_per_sr(egg_tables, wi, wo)
        fine = brdf.rendered_diffraction_rgb_per_sr(egg_tables, wi, wo, lam_step_nm=1.0, texel_subsamples=2)
        assert exact.min() > 0
        np.testing.assert_allclose(base, exact, rtol=0.01)
        np.testing.assert_allclose(base, fine, rtol=0.01)


def _afm_files(afm_dir: Path) -> list[Path]:
    return sorted(p for p in afm_dir.iterdir() if p.is_file() and p.name != "MANIFEST.md")


def test_every_real_file_builds_finite_tables(afm_dir, tmp_path):
    """Each instrument file that reads builds tables (detected period) with no NaN/Inf."""
    built = 0
    for path in _afm_files(afm_dir):
        try:
            hf = read_scan(path, pixel_size_m=10e-9)
        except UserError:
            continue  # formats not supported are covered by test_readers
        params = BuildParams(medium_ior=1.33, resolution=128, direct_resolution=64)
        try:
            tables = build_tables(hf, params)
        except UserError as exc:
            # No clear period: the error says why in one line, and the preset band
            # (what the panel keeps) builds instead.
            assert "\n" not in str(exc) and "no clear period" in str(exc), str(exc)
            try:
                tables = build_tables(hf, params.replace(period_mean_m=230e-9, period_std_m=72e-9))
            except UserError as exc2:
                assert "\n" not in str(exc2)
                continue
        for arr in (tables.spectrum, tables.alias, tables.direct):
            assert np.all(np.isfinite(arr)), path.name
        out = write_tables(tables, tmp_path / path.stem)
        assert (out / "manifest.json").is_file()
        built += 1
    assert built >= 12


def test_direct_table_matches_spectral_sum(egg_tables):
    """Issue 9: L(s) at the shipped resolution is within mean ΔE2000 0.5 of the 1 nm sum."""
    import sys

    sys.path.insert(0, str(ROOT / "bench"))
    from direct_table import table_error

    err = table_error(egg_tables, 256, thetas=(60.0,))
    assert err["mean_delta_e2000"] <= 0.5, err


def test_direct_table_probes_minus_n1_s_over_lambda():
    """L(s) reads PSD(−n1 s/λ), as brdf.probed_frequency_per_m and the lobes (s = −λ f/n1).

    One bright texel at f = (+fx, +fy) off the axes: its colour must land at s_x, s_y < 0 only.
    A real scan's spectrum is point-symmetric, so only an asymmetric one tells the signs apart.
    """
    from structcolor.precompute.tables import build_direct_table

    n, f_max = 64, 6e6
    spec = np.zeros((n, n))
    c = -f_max + (np.arange(n) + 0.5) * 2 * f_max / n
    i, j = int(np.argmin(np.abs(c - 2.5e6))), int(np.argmin(np.abs(c - 1.5e6)))  # f_y ≈ 2.5, f_x ≈ 1.5 /µm
    spec[i, j] = 1.0
    lut = build_direct_table(spec, f_max, 1.0, 1.0, resolution=64).sum(axis=-1)
    s = -2.0 + (np.arange(64) + 0.5) * 4.0 / 64
    sy, sx = np.meshgrid(s, s, indexing="ij")
    assert lut.sum() > 0
    assert lut[(sx > 0) | (sy > 0)].sum() == 0.0
    # And the NumPy reference probes that texel there (λ = 550 nm: s = −λ f; retro pair wi = wo = s/2).
    half = -550e-9 * np.array([c[j], c[i]]) / 2
    w = np.array([half[0], half[1], np.sqrt(1 - half @ half)])
    assert brdf.probed_frequency_per_m(w, w, [550.0], 1.0)[0] == pytest.approx([c[j], c[i]])


class TestRelativeUnitsRule:
    """Relative units: the diffraction just saturates the planar reflectance (issue 14)."""

    @pytest.fixture(scope="class")
    @staticmethod
    def egg(egg_1536):
        return build_tables(egg_1536, BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9, resolution=256,
                                                        direct_resolution=128))

    def test_peak_equals_planar_specular_peak(self, egg) -> None:
        """The paper model keeps issue 14's rule (peak = planar peak); the default model's scale yields to
        the energy cap (issue 12) by the factor the manifest records (peak_over_planar)."""
        from structcolor.precompute.brdf import direct_diffraction_rgb_per_sr, direction, specular_per_sr

        paper = build_tables(egg_sac_like(), BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9, resolution=256,
                                                          direct_resolution=128, model="paper"))
        # A finer retro-reflection grid than the rule's own, through the BRDF of the direct path.
        tt, pp = np.meshgrid(np.linspace(0.0, 60.0, 241), np.linspace(0.0, 360.0, 721), indexing="ij")
        w = direction(tt, pp)
        n = np.array([0.0, 0.0, 1.0])
        for t in (paper, egg):
            peak = direct_diffraction_rgb_per_sr(t, w, w).max()
            planar = float(specular_per_sr(n, n, t.glossy_alpha, t.n1, t.n2, t.model))
            info = t.manifest["normalisation"]["relative_peak"]
            assert peak == pytest.approx(planar * info["peak_over_planar"], rel=0.02)
        # Beyond the searched cone the diffraction may exceed it (grazing), never inside.
        assert paper.manifest["normalisation"]["relative_peak"]["rule"] == "diffraction peak = planar peak"
        assert paper.manifest["normalisation"]["relative_peak"]["peak_over_planar"] == pytest.approx(1.0)
        rel = egg.manifest["normalisation"]["relative_peak"]
        assert rel["rule"].startswith("energy cap") and 0.01 < rel["peak_over_planar"] < 0.2  # 0.052 measured
        assert "saturates the planar reflectance" in egg.manifest["normalisation"]["description"]["relative"]
        assert "Energy wins" in egg.manifest["normalisation"]["description"]["relative"]

    def test_physical_units_one_switch_away(self, egg, egg_1536) -> None:
        phys = build_tables(egg_1536, BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9, resolution=256,
                                                        direct_resolution=128, units="physical"))
        s = egg.psd_scale_m4
        assert phys.psd_scale_m4 == pytest.approx(s)
        ratio = s["physical"] / s["relative"]
        np.testing.assert_allclose(phys.direct, egg.direct * ratio, rtol=1e-5, atol=1e-12 * egg.direct.max())
        # 10 nm RMS folds under water: relative units (energy-capped: σ 22.7 nm) are brighter than band-RMS ones.
        assert 2 < s["relative"] / (1e-16 / (np.pi * np.diff(np.square(egg.manifest["band"]["band_per_m"]))[0])) < 300


@pytest.mark.parametrize("size_px, resolution", [(256, 512), (1024, 128), (1000, 300)], ids=["texels-finer", "texels-coarser", "incommensurate"])
def test_resampling_keeps_a_gratings_power(size_px, resolution):
    """FFT bins → table grid by area overlap: the table holds the grating's variance A²/8 exactly
    (copying the nearest bin lost 6.4 % of it, DESIGN.md §1), texels finer or coarser than the bins."""
    from structcolor.precompute.synthetic import sinusoidal_grating

    period, amplitude = 230e-9, 20e-9
    hf = sinusoidal_grating(period, amplitude, size_px=size_px, pixel_m=period / 16)
    # A band wide enough to hold the Blackman–Harris main lobe (±4 bins) of the smallest scan.
    params = BuildParams(medium_ior=1.33, period_mean_m=period, period_std_m=0.3 * period, layers_sigma_per_um=0.0, coherence_fwhm_m=float("inf"),
                         resolution=resolution, direct_resolution=64)
    for blur in (0.0, None):  # without and with the scattering blur (it keeps the power inside the grid)
        t = build_tables(hf, params.replace(scatter_blur=blur), units="physical")
        variance = t.spectrum.sum() * t.texel_per_m**2 * t.psd_scale_m4["physical"]
        np.testing.assert_allclose(variance, amplitude**2 / 8, rtol=1e-6)


def test_paper_tables_carry_the_paper_weight_on_both_paths():
    """Paper-model tables: the direct table L(s) and the lobes' expectation estimate material_rgb_per_sr,
    which carries the paper's λ⁻² weight (its colour is redder than λ⁻⁴'s by the λ² of each channel:
    R/B grows; the angular factors are λ-free and cancel in R/B)."""
    params = BuildParams(period_mean_m=230e-9, period_std_m=72e-9, resolution=256, direct_resolution=128, medium_ior=1.33)
    paper = build_tables(egg_sac_like(), params.replace(model="paper"))
    rr = build_tables(egg_sac_like(), params)
    assert paper.manifest["structcolor_tables"] >= 9  # 9: the paper's own weight
    for (ti, pi), (to, po) in [((45, 0), (45, 0)), ((60, 0), (60, 0)), ((70, 30), (70, 30)), ((55, 10), (50, -5))]:
        wi, wo = brdf.direction(ti, pi), brdf.direction(to, po)
        ref = brdf.material_rgb_per_sr(paper, wi, wo) - brdf.glossy_rgb_per_sr(paper, wi, wo)
        assert ref.min() > 1e-3
        # measured: direct within 1.6 % (the scattering blur applied on the table's grid: 2 texels per σ at
        # direct_resolution 128), the lobes' expectation (4 nm) within 1 % of the 1 nm sum
        np.testing.assert_allclose(brdf.direct_diffraction_rgb_per_sr(paper, wi, wo), ref, rtol=0.02)
        np.testing.assert_allclose(brdf.rendered_diffraction_rgb_per_sr(paper, wi, wo, 4.0), ref, rtol=0.01)
        ref_rr = brdf.material_rgb_per_sr(rr, wi, wo) - brdf.glossy_rgb_per_sr(rr, wi, wo)
        # the λ² of red over blue weighted by where the spectrum reaches: 1.12 (45°, where red only gets the
        # band's blurred long end) to 1.73 (70°) measured
        assert (ref[0] / ref[2]) / (ref_rr[0] / ref_rr[2]) > 1.08
