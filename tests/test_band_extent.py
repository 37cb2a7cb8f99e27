"""The band the shader's lobes may land in (BandLow/BandHigh) is written by the build, not recomputed by the add-on."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from structcolor.precompute.spectrum import power_band_per_m, table_axis
from structcolor.precompute.tables import read_exr


def test_one_texel_by_hand():
    """A lone texel at centre (f_x, f_y) = (0.75, 0.25) of a 4² grid over ±1: |f| = √0.625 ∓ half its diagonal."""
    s = np.zeros((4, 4))
    s[2, 3] = 1.0
    lo, hi = power_band_per_m(s, 1.0)
    half_diag = 0.5 * math.sqrt(2.0) / 2.0
    assert lo == pytest.approx(math.sqrt(0.625) - half_diag, rel=1e-12)
    assert hi == pytest.approx(math.sqrt(0.625) + half_diag, rel=1e-12)
    assert power_band_per_m(np.zeros((4, 4)), 1.0) == (0.0, 0.0)


def test_ring_of_power_and_float32_underflow():
    """A ring at 1/T: the extent brackets 1/T within a texel; a value float32 stores as 0 has no power."""
    n, f_max, f0 = 64, 10e6, 4e6
    c = table_axis(n, f_max)
    r = np.hypot(c[None, :], c[:, None])
    texel = 2 * f_max / n
    s = np.where(np.abs(r - f0) < texel, 1.0, 0.0)
    s[0, 0] = 1e-50  # below float32's smallest subnormal: the table file holds 0 there
    lo, hi = power_band_per_m(s, f_max)
    assert f0 - 2 * texel <= lo < f0 < hi <= f0 + 2 * texel


@pytest.fixture()
def tables(small_egg_tables):
    return small_egg_tables


def test_manifest_records_the_band_of_the_written_spectrum(tables):
    m = json.loads((tables / "manifest.json").read_text())
    spec = read_exr(tables / m["files"]["spectrum"])
    lo, hi = m["grid"]["power_band_per_m"]
    assert 0 < lo < 1 / m["band"]["band_m"][1] <= 1 / m["band"]["band_m"][0] < hi  # holds the pass band
    assert (lo, hi) == power_band_per_m(spec, m["grid"]["f_max_per_m"])


def test_material_reads_the_band_from_the_manifest(tables, tmp_path):
    bpy = pytest.importorskip("bpy")
    from structcolor.addon import material as scm
    from structcolor.addon import scene_setup as ss

    scene = ss.new_scene()
    ob = ss.add_mesh(scene, "plane")
    m = json.loads((tables / "manifest.json").read_text())
    sn = scm.script_node(scm.apply_material(ob, str(tables), mode="lobes", base_alpha=0.0))
    got = (sn.inputs["BandLow"].default_value, sn.inputs["BandHigh"].default_value)
    assert got == pytest.approx(m["grid"]["power_band_per_m"], rel=1e-6)
    # A table folder written before the field (same format otherwise): the add-on gets the same band.
    old = tmp_path / "old"
    old.mkdir()
    for f in tables.iterdir():
        (old / f.name).write_bytes(f.read_bytes())
    del m["grid"]["power_band_per_m"]
    (old / "manifest.json").write_text(json.dumps(m))
    sn = scm.script_node(scm.apply_material(ob, str(old), name="old", mode="lobes", base_alpha=0.0))
    assert (sn.inputs["BandLow"].default_value, sn.inputs["BandHigh"].default_value) == pytest.approx(got, rel=1e-6)
    assert bpy.data.materials.get("old") is not None
