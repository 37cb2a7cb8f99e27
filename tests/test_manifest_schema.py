"""One manifest schema, strictly checked: damaged manifests and swapped files are one line, exit 2.

Each case edits a real table folder the way a damaged copy or a hostile edit would
(hashes rewritten where the edit is to a table file, so only the content check can
tell), then runs ``structcolor brdf`` on it: the answer is exit 2 with one line that
names the field or file and the ``structcolor build`` command that rebuilds it, or,
for a field nothing reads, the unchanged result.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from structcolor.precompute import manifest_schema
from structcolor.precompute.manifest_schema import FIELDS, ManifestError, check_manifest, parse_manifest

BRDF = ("--wi", "60,180", "--wo", "30,180", "--json")


@pytest.fixture(scope="module")
def square_tables(tmp_path_factory) -> Path:
    """A small egg-sac build, spectrum and direct table 64 texels a side."""
    from structcolor.precompute.params import BuildParams
    from structcolor.precompute.synthetic import egg_sac_like
    from structcolor.precompute.tables import build_tables, write_tables

    d = tmp_path_factory.mktemp("square") / "tables"
    hf = egg_sac_like(size_px=128, extent_m=10e-6)
    write_tables(build_tables(hf, BuildParams(period_mean_m=230e-9, period_std_m=72e-9, medium_ior=1.33, resolution=64,
                                              direct_resolution=32)), d)
    m = json.loads((d / "manifest.json").read_text())
    assert m["grid"]["resolution"] == m["direct"]["resolution"] == 64 and m["diffraction_visible"]
    return d


def _square(d: Path, role: str) -> None:
    """Cut the direct table to its scale-1 level, 64², as a one-level table would be (a swap then keeps every shape)."""
    from structcolor.precompute.table_io import _write_exr, read_exr

    m = json.loads((d / "manifest.json").read_text())
    levels = m["direct"]["blur_levels"]
    n = m["direct"]["resolution"]
    k = levels.index(1.0)
    _write_exr(d / m["files"][role], read_exr(d / m["files"][role])[k * n:(k + 1) * n])


@pytest.fixture()
def tables(square_tables, tmp_path) -> Path:
    d = tmp_path / "tables"
    shutil.copytree(square_tables, d)
    return d


def _edit(d: Path, dotted: str, value: object) -> None:
    m = json.loads((d / "manifest.json").read_text())
    node = m
    *parents, last = dotted.split(".")
    for p in parents:
        node = node[p]
    node[last] = value
    (d / "manifest.json").write_text(json.dumps(m))


def _rehash(d: Path) -> None:
    """Rewrite the manifest's sizes and SHA-256 to match the files as they are now."""
    m = json.loads((d / "manifest.json").read_text())
    for name in m["files"].values():
        blob = (d / name).read_bytes()
        m["integrity"]["sha256"][name] = hashlib.sha256(blob).hexdigest()
        m["integrity"]["bytes"][name] = len(blob)
    (d / "manifest.json").write_text(json.dumps(m))


def _one_line(r, *needles: str) -> str:
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr
    assert "structcolor build" in lines[0], lines[0]
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


# --- the cases the fault run found ----------------------------------------------------------------
@pytest.mark.parametrize(
    "dotted, value, field",
    [
        ("direct.s_max", 1e30, "direct.s_max"),
        ("direct.s_max", 1e308, "direct.s_max"),
        ("normalisation.psd_scale_m4.relative", 0.0, "normalisation.psd_scale_m4.relative"),
        ("diffraction_visible", False, "diffraction_visible"),
        ("shading.r0", "abc", "shading.r0"),
        ("params", None, "params"),
        ("shading", None, "shading"),
        ("params.medium_ior", "1.33", "params.medium_ior"),
        ("params.resolution", 64.0, "params.resolution"),
        ("grid.resolution", True, "grid.resolution"),
        ("band.band_m", [1e-7], "band.band_m"),
    ],
)
def test_damaged_manifest_field_is_one_line_naming_it(cli, tables, dotted, value, field):
    """Each used to render black, garbage or end as 'internal error' exit 1 (TypeError, ValueError)."""
    _edit(tables, dotted, value)
    _one_line(cli("brdf", tables, *BRDF), f"'{field}'", "manifest.json")


def test_swapped_alias_and_direct_with_rewritten_hashes(cli, tables):
    """Hashes rewritten: the shape (several blur levels) or, cut to one level, the content tells
    (used to render mean_rgb [0.0018, 9814, 9059])."""
    _edit(tables, "files.alias", "direct.exr")
    _edit(tables, "files.direct", "alias.exr")
    m = json.loads((tables / "manifest.json").read_text())
    m["integrity"] = {"sha256": {k: v for k, v in m["integrity"]["sha256"].items()},
                      "bytes": {k: v for k, v in m["integrity"]["bytes"].items()}}
    (tables / "manifest.json").write_text(json.dumps(m))
    _rehash(tables)
    _one_line(cli("brdf", tables, *BRDF), "damaged table file")
    _square(tables, "alias")  # the file the alias role now names: 64 x 64 x 3, like an alias table
    _rehash(tables)
    _one_line(cli("brdf", tables, *BRDF), "direct.exr", "not a alias table")


@pytest.mark.parametrize(
    "name, change, needle",
    [
        ("spectrum.exr", lambda a: a * 2.0, "not a spectrum table"),
        ("rgb_weights.exr", lambda a: a[..., ::-1].copy(), "not a rgb_weights table"),
        ("alias.exr", lambda a: a[..., [0, 2, 1]].copy(), "not a alias table"),  # texel and alias swapped
    ],
)
def test_foreign_content_with_rewritten_hash_is_refused(cli, tables, name, change, needle):
    """A file of the right channel and shape but other content, its hash rewritten to match."""
    from structcolor.precompute.table_io import _write_exr, read_exr

    _write_exr(tables / name, change(read_exr(tables / name)))
    _rehash(tables)
    _one_line(cli("brdf", tables, *BRDF), name, needle)


def test_deeply_nested_manifest_is_one_line(cli, tables):
    """Used to end as a RecursionError, exit 1."""
    text = (tables / "manifest.json").read_text()
    (tables / "manifest.json").write_text(text[:-1] + ', "x": ' + "[" * 100000 + "]" * 100000 + "}")
    _one_line(cli("brdf", tables, *BRDF), "nested")


def test_nan_in_manifest_is_refused(cli, tables):
    text = (tables / "manifest.json").read_text().replace('"seconds": ', '"seconds": NaN, "was": ', 1)
    (tables / "manifest.json").write_text(text)
    _one_line(cli("brdf", tables, *BRDF), "NaN")


def test_an_intact_folder_still_loads(cli, tables):
    r = cli("brdf", tables, *BRDF)
    assert r.returncode == 0 and all(math.isfinite(x) for x in json.loads(r.stdout)["rgb_rendered_per_sr"]), r.stderr


# --- the schema itself -----------------------------------------------------------------------------
def _leaves(node: object, prefix: str = "") -> set[str]:
    if isinstance(node, dict) and node:
        return set().union(*(_leaves(v, f"{prefix}{k}.") for k, v in node.items()))
    return {prefix.rstrip(".")}


def test_every_field_a_build_writes_is_declared(square_tables):
    """Adding a manifest field is one line in FIELDS: this fails until it is there."""
    m = json.loads((square_tables / "manifest.json").read_text())
    notes = ("normalisation.relative_peak", "first_order.albedo_at")  # free-form tables, checked as a whole
    written = {f for f in _leaves(m) if not f.startswith(("integrity.", "params.", *(n + "." for n in notes)))}
    declared = set(FIELDS) | {"structcolor_tables"}
    assert written - declared == set(), "fields written but not in manifest_schema.FIELDS"
    assert {f for f in FIELDS if f not in written and f not in notes} == set(), "FIELDS that no build writes"


def test_parse_refuses_what_no_build_writes():
    with pytest.raises(ValueError, match="nested"):
        parse_manifest(b"[" * (manifest_schema.MAX_DEPTH + 1) + b"]" * (manifest_schema.MAX_DEPTH + 1))
    with pytest.raises(ValueError, match="Infinity"):
        parse_manifest(b'{"a": Infinity}')
    with pytest.raises(ValueError, match="more than"):
        parse_manifest(b" " * (manifest_schema.MAX_BYTES + 1))
    with pytest.raises(ValueError, match="UTF-8"):
        parse_manifest(b'{"a": "\xff"}')
    assert parse_manifest(b'{"a": "[[[[[[[[[[[[{"}') == {"a": "[[[[[[[[[[[[{"}  # brackets in strings do not count


def test_every_declared_field_refuses_a_wrong_type(square_tables):
    """Each FIELDS entry on its own: a value of another JSON type is a ManifestError naming it."""
    good = json.loads((square_tables / "manifest.json").read_text())
    check_manifest(good)
    for dotted in FIELDS:
        original = manifest_schema._lookup(good, dotted)
        wrong = [{"x": 1}, [[1]], "text" if not isinstance(original, str) else 12.5]
        for bad in wrong:
            m = json.loads(json.dumps(good))
            node = m
            *parents, last = dotted.split(".")
            for p in parents:
                node = node[p]
            node[last] = bad
            if dotted in ("normalisation.relative_peak", "first_order.albedo_at") and isinstance(bad, dict):
                continue  # free-form notes: any small table of numbers is one
            with pytest.raises(ManifestError) as e:
                check_manifest(m)
            assert e.value.field.split(".")[0] == dotted.split(".")[0], (dotted, bad, str(e.value))


def test_every_field_damaged_gives_one_line_or_the_same_result(cli, tables, tmp_path):
    """Every declared field set to null, text, −1, 0, 1e308, a list, true: brdf refuses in one line,
    or (a field nothing reads) gives the unchanged numbers."""
    ref = cli("brdf", tables, *BRDF)
    assert ref.returncode == 0, ref.stderr
    same = refused = 0
    for dotted in FIELDS:
        for bad in (None, "abc", -1, 0, 1e308, [1, 2], True):
            d = tmp_path / "case"
            shutil.rmtree(d, ignore_errors=True)
            shutil.copytree(tables, d)
            _edit(d, dotted, bad)
            r = cli("brdf", d, *BRDF)
            if r.returncode == 0:
                assert json.loads(r.stdout) == json.loads(ref.stdout), (dotted, bad)
                same += 1
            else:
                _one_line(r)
                refused += 1
    assert refused > 6 * len(FIELDS)  # nearly every edit is caught; the rest change nothing
