"""Every render/brdf option is validated with its range before anything runs; one parser for every verb.

In-process (``cli.main``): each bad value exits 2 with one line on stderr naming the option, and
nothing is built or rendered.
"""

from __future__ import annotations

import numpy as np
import pytest

from structcolor.cli import main
from structcolor.precompute.errors import UserError
from structcolor.precompute.params import BuildParams
from structcolor.precompute.synthetic import egg_sac_like
from structcolor.precompute.tables import build_tables, write_tables
from structcolor.precompute.validate import check_folder_target, check_number, check_output_file

TINY = BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9, resolution=32, direct_resolution=16)


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    return write_tables(build_tables(egg_sac_like(size_px=128, extent_m=6e-6), TINY), tmp_path_factory.mktemp("opt") / "tables")


def _one_line(capsys, argv: list[str], needle: str, prefix: str) -> str:
    assert main([str(a) for a in argv]) == 2
    out, err = capsys.readouterr()
    assert err.count("\n") == 1, err
    assert err.startswith(f"{prefix}: ") and not err.startswith("structcolor structcolor"), err
    assert needle in err, err
    return err


# --- parser rules shared by every verb ---------------------------------------------------------------


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["brdf", "{t}", "--wi", "-5,180", "--wo", "0,0"], "--wi: θ = -5°"),
        (["brdf", "{t}", "--wi", "5,180", "--wo", "-.5,0"], "--wo: θ = -0.5°"),
        (["slice", "{t}", "--wi", "-5,180", "-o", "x.png"], "--wi: θ = -5°"),
        (["info", "x.npy", "--pixel-size", "-5nm"], "--pixel-size: '-5nm'"),
        (["build", "-o", "{tmp}/b", "--period-mean", "-230nm"], "period-mean"),
    ],
)
def test_negative_values_parse_and_are_named(capsys, tables, tmp_path, argv, needle):
    argv = [a.format(t=tables, tmp=tmp_path) for a in argv]
    err = _one_line(capsys, argv, needle, "structcolor")
    assert "expected one argument" not in err


def test_parser_errors_are_one_line_prefixed_with_the_verb(capsys):
    _one_line(capsys, ["build"], "-o/--output", "structcolor build")
    _one_line(capsys, ["frobnicate"], "invalid choice", "structcolor")


def test_help_and_unknown_command_list_render_and_demo(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for verb in ("info", "build", "brdf", "slice", "render", "demo"):
        assert f"    {verb} " in out
    err = _one_line(capsys, ["frobnicate"], "invalid choice", "structcolor")
    assert "'render'" in err and "'demo'" in err


@pytest.mark.parametrize(
    "spec, needle",
    [
        ("380:780:inf", "finite"),
        ("380:780:nan", "finite"),
        ("380:780:1e-6", "below 0.1 nm"),
        ("380:780:0", "positive step"),
        ("300:780:5", "within 380:780"),
        ("380:780", "START:STOP:STEP"),
    ],
)
def test_brdf_wavelengths_are_bounded(capsys, tables, spec, needle):
    _one_line(capsys, ["brdf", tables, "--wi", "60,180", "--wo", "30,180", "--wavelengths", spec], f"--wavelengths: ", "structcolor")
    _one_line(capsys, ["brdf", tables, "--wi", "60,180", "--wo", "30,180", "--wavelengths", spec], needle, "structcolor")


def test_brdf_finest_step_runs(capsys, tables):
    assert main(["brdf", str(tables), "--wi", "60,180", "--wo", "30,180", "--wavelengths", "380:780:0.1", "--json"]) == 0
    import json

    d = json.loads(capsys.readouterr().out)
    assert len(d["wavelength_nm"]) == 4001 and np.all(np.isfinite(d["diffraction_per_sr"]))


# --- render ------------------------------------------------------------------------------------------


RENDER_CASES = [
    (["--sun", "45,180"], "--sun: '45,180' needs θ,φ,STRENGTH"),
    (["--sun", "45,180,-1"], "--sun strength: -1.0 must be >= 0"),
    (["--sun", "45,180,nan"], "--sun: '45,180,nan' needs 3 finite"),
    (["--sun", "95,180,3"], "--sun: θ = 95°"),
    (["--point-at-camera", "nan"], "--point-at-camera: nan must be a finite number"),
    (["--point-at-camera", "inf"], "--point-at-camera: inf must be a finite number"),
    (["--point-at-camera", "-5"], "--point-at-camera: -5 must be >= 0"),
    (["--point-at-camera", "1e39"], "larger than a light can hold"),
    (["--samples", "0"], "--samples: 0 is outside [1, 16777216]"),
    (["--samples", "100000000"], "--samples: 100000000 is outside [1, 16777216]"),
    (["--samples", "2147483648"], "--samples: 2147483648 is outside"),
    (["--samples", "many"], "--samples: 'many' is not a number"),
    (["--seed", "1099511627776"], "--seed: 1099511627776 is outside [0, 2147483647]"),
    (["--seed", "-1"], "--seed: -1 is outside"),
    (["--lobes", "1.5"], "--lobes: 1.5 must be a whole number"),
    (["--lobes", "64"], "--lobes: 64 is outside [0, 48]"),
    (["--lobe-roughness", "nan"], "--lobe-roughness: nan must be a finite number"),
    (["--lobe-roughness", "0"], "--lobe-roughness: 0 is outside (0, 1]"),
    (["--camera", "-5,180"], "--camera: θ = -5°"),
    (["--resolution", "0x10"], "--resolution: 0x10"),
    (["--hdri", "{tmp}/nope.hdr"], "--hdri: '{tmp}/nope.hdr': no such file"),
    (["--hdri", "{tmp}/fake.hdr"], "is not an image Blender can read"),
    (["--cache", "{tmp}/a_file"], "--cache: '{tmp}/a_file' is a file, not a folder"),
    (["-o", "{tmp}/a_file/x.png"], "-o: '{tmp}/a_file' is a file"),
    (["-o", "{tmp}"], "must end in .png or .exr"),
    (["-o", "{tmp}/dir.png"], "is a folder"),
    (["--medium", "oil"], "medium: 'oil'"),
    (["--period-mean", "190"], "--period-mean: 190 m is outside the valid range 1 nm … 1 mm; a bare number is metres: did you mean 190nm?"),
    (["--period-mean", "190nm", "--period-std", "200nm"], "--period-std: σ = 200 nm must be below the period mean μ = 190 nm"),
    (["--period-std", "-3nm"], "--period-std: -3 nm is outside the valid range"),
    (["--period-mean", "190nm"], "holds built tables; give the scan file to band-pass it"),
    (["--bogus"], "unrecognized arguments: --bogus"),
]


@pytest.mark.parametrize("extra, needle", RENDER_CASES, ids=[" ".join(c[0]) for c in RENDER_CASES])
def test_render_option_is_checked_before_rendering(capsys, tables, tmp_path, extra, needle):
    pytest.importorskip("bpy")
    (tmp_path / "fake.hdr").write_text("not an image")
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "dir.png").mkdir()
    extra = [e.format(tmp=tmp_path) for e in extra]
    argv = ["render", str(tables), "-o", str(tmp_path / "out.png"), "--resolution", "4x4", "--samples", "1"]
    # later options win: the case's own value replaces the defaults above
    _one_line(capsys, argv + extra, needle.format(tmp=tmp_path), "structcolor render")
    assert not (tmp_path / "out.png").exists()


def test_render_limits_are_cycles_own():
    bpy = pytest.importorskip("bpy")
    from structcolor.addon import render_cli

    props = bpy.context.scene.cycles.bl_rna.properties
    assert props["samples"].hard_max == render_cli.CYCLES_MAX_SAMPLES and props["samples"].hard_min == 1
    assert props["seed"].hard_max == render_cli.CYCLES_MAX_SEED and props["seed"].hard_min == 0


def test_render_usage_error_is_one_line(capsys):
    pytest.importorskip("bpy")
    _one_line(capsys, ["render"], "-o/--output", "structcolor render")
    _one_line(capsys, ["demo", "--samples"], "--samples", "structcolor demo")


def test_render_with_valid_limits_runs(capsys, tables, tmp_path):
    """The largest seed and a zero-strength light are valid: a tiny render with them succeeds."""
    pytest.importorskip("bpy")
    out = tmp_path / "ok.exr"
    rc = main(["render", str(tables), "-o", str(out), "--resolution", "4x4", "--samples", "1",
               "--seed", "2147483647", "--sun", "45,180,0", "--point-at-camera", "0", "--json"])
    assert rc == 0, capsys.readouterr().err
    assert out.is_file()


# --- the helpers ---------------------------------------------------------------------------------------


def test_check_number():
    assert check_number("3", "x", 0, 5, integer=True) == 3
    assert check_number(0.5, "x", 0.0, 1.0, lo_open=True) == 0.5
    for bad, needle in [("nan", "finite"), ("inf", "finite"), ("-1", r"outside \[0, 5\]"), ("2.5", "whole"), ("", "not a number")]:
        with pytest.raises(UserError, match=needle):
            check_number(bad, "x", 0, 5, integer=True)
    with pytest.raises(UserError, match=r"x: 0 is outside \(0, 1\]"):
        check_number(0, "x", 0, 1, lo_open=True)


def test_path_checks(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    assert check_folder_target(tmp_path / "new" / "deeper", "--cache") == tmp_path / "new" / "deeper"
    with pytest.raises(UserError, match="is a file"):
        check_folder_target(f / "sub", "--cache")
    assert check_output_file(tmp_path / "a" / "b.png", "-o", (".png",)).name == "b.png"
    with pytest.raises(UserError, match="is a folder"):
        check_output_file(tmp_path, "-o", ("",))


# --- readers' messages ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "content, needle",
    [
        (bytes(range(256)) * 4, "no NumPy header"),  # numpy would call it a pickle and mention allow_pickle
        (None, "holds Python objects"),
    ],
)
def test_random_npy_says_what_it_is(capsys, tmp_path, content, needle):
    path = tmp_path / "h.npy"
    if content is None:
        np.save(path, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    else:
        path.write_bytes(content)
    err = _one_line(capsys, ["info", path, "--pixel-size", "5nm"], needle, "structcolor")
    assert "allow_pickle" not in err


def test_tifffile_log_lines_are_captured(afm_dir, tmp_path):
    """A cut Park TIFF: tifffile logs several warnings on its way to the error; only our one line is printed.

    A subprocess: in-process, pytest's logging plugin would swallow the records and the test could not fail.
    """
    import subprocess
    from pathlib import Path

    data = (afm_dir / "nanoscopeAFM__Park_20210916_034.tiff").read_bytes()
    cut = tmp_path / "cut.tiff"
    cut.write_bytes(data[:2000])
    cli = Path(__file__).resolve().parents[1] / "structcolor"
    r = subprocess.run([str(cli), "info", str(cut)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("structcolor: cut.tiff:"), r.stderr


def test_output_paths_of_slice_build_and_demo_are_checked_first(capsys, tables, tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    _one_line(capsys, ["slice", tables, "--wi", "60,180", "-o", a_file / "s.png"], f"-o: '{a_file}' is a file", "structcolor")
    _one_line(capsys, ["slice", tables, "--wi", "60,180", "-o", tmp_path], "must end in .png", "structcolor")
    _one_line(capsys, ["build", "-o", a_file], f"-o: '{a_file}' is a file, not a folder", "structcolor")
    _one_line(capsys, ["demo", "-o", a_file], f"-o: '{a_file}' is a file, not a folder", "structcolor")
    assert main(["slice", str(tables), "--wi", "60,180", "-o", str(tmp_path / "new" / "s.png"), "--size", "8"]) == 0
    assert (tmp_path / "new" / "s.png").is_file()


def test_a_refusing_system_is_one_line(capsys, tables, tmp_path, monkeypatch):
    """Disk full while writing: one line naming the file and the cause, exit 2, no traceback."""
    import errno

    from structcolor.precompute import slices

    def full(path, image):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(slices, "write_png", full)
    assert main(["slice", str(tables), "--wi", "60,180", "-o", str(tmp_path / "s.png"), "--size", "8"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "disk full" in err and "s.png" in err


def test_render_band_options_build_the_embedded_scan_at_that_band(tmp_path):
    """``render --period-mean/--period-std`` band-pass the embedded scan (bench/model_images.py's 190 nm
    band); μ alone takes σ = 30 % of μ, as for any scan whose μ alone is known."""
    from structcolor.addon import render_cli
    from structcolor.precompute.tables import verify_tables

    cache = str(tmp_path / "cache")
    both = verify_tables(render_cli.prepare_tables(None, "air", cache, "paper", 190e-9, 19e-9))
    assert both["band"]["period_mean_m"] == 190e-9 and both["band"]["period_std_m"] == 19e-9
    assert both["params"]["model"] == "paper" and both["shading"]["n1"] == 1.0
    alone = verify_tables(render_cli.prepare_tables(None, "air", cache, "paper", 190e-9))
    assert alone["band"]["period_std_m"] == pytest.approx(57e-9)
