"""The command line: JSON interfaces other parts rely on, and one-line errors with exit 2.

In-process through ``cli.main`` (the ``cli`` fixture, conftest.py); the user errors also run
the real ``structcolor`` script, which is what a user's shell sees (entry point, exit status).
"""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from structcolor.cli import main

ROOT = Path(__file__).resolve().parents[1]
CLI = str(ROOT / "structcolor")


def run(*args: str) -> subprocess.CompletedProcess:
    """The real script in a subprocess."""
    return subprocess.run([CLI, *args], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def table_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "tables"
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        rc = main(["build", "-o", str(out), "--period-mean", "230nm", "--period-std", "72nm", "--medium", "water", "--resolution", "256", "--json"])
    assert rc == 0
    data = json.loads(stdout.getvalue())
    assert data["diffraction_visible"] is True
    assert data["band_m"][0] == pytest.approx(158e-9) and data["band_m"][1] == pytest.approx(302e-9)
    return out


def test_info_json_on_real_file(afm_dir, cli):
    r = cli("info", str(afm_dir / "SciFiDatasets__GwiddionReader_chip.gsf"), "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    for key in ("format", "channel", "shape", "pixel_size_m", "height_min_m", "height_max_m", "invalid_count", "dominant_period_m", "dominant_orientation_deg"):
        assert key in d
    assert d["shape"] == [300, 300]


def test_info_plain_array_needs_pixel_size(tmp_path, cli):
    np.save(tmp_path / "h.npy", np.zeros((8, 8)))
    r = cli("info", str(tmp_path / "h.npy"))
    assert r.returncode == 2 and "--pixel-size" in r.stderr and r.stderr.count("\n") == 1
    r = cli("info", str(tmp_path / "h.npy"), "--pixel-size", "5nm", "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["pixel_size_m"] == [5e-9, 5e-9]


def test_build_is_cached(table_dir, cli):
    r = cli("build", "-o", str(table_dir), "--period-mean", "230nm", "--period-std", "72nm", "--medium", "water", "--resolution", "256", "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["cached"] is True


def test_brdf_json(table_dir, cli):
    r = cli("brdf", str(table_dir), "--wi", "60,180", "--wo", "30,180", "--wavelengths", "380:780:10", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert len(d["wavelength_nm"]) == 41 == len(d["diffraction_per_sr"]) == len(d["specular_per_sr"])
    assert len(d["rgb_per_sr"]) == 3 and len(d["rgb_rendered_per_sr"]) == 3
    # Back-scatter at 230 nm in water is blue: blue channel largest.
    assert d["rgb_per_sr"][2] > d["rgb_per_sr"][0]


def test_slice_png(table_dir, tmp_path, cli):
    from PIL import Image

    out = tmp_path / "s.png"
    r = cli("slice", str(table_dir), "--wi", "60,180", "-o", str(out), "--size", "64")
    assert r.returncode == 0, r.stderr
    im = np.asarray(Image.open(out))
    assert im.shape == (64, 64, 3) and im.max() > 0


@pytest.mark.parametrize(
    "args, needle",
    [
        (("info", "/no/such/file.gwy"), "no such file"),
        (("build", "-o", "/tmp/x", "--period-mean", "abc"), "--period-mean"),
        (("build", "-o", "/tmp/x", "--period-mean", "10nm"), "period-mean"),
        (("build", "-o", "/tmp/x", "--medium", "oil"), "medium"),
        (("brdf", "/tmp", "--wi", "100,0", "--wo", "0,0"), "--wi"),
        (("brdf", "/tmp/definitely-not-tables", "--wi", "10,0", "--wo", "0,0"), "not a structcolor table folder (no such folder)"),
        (("frobnicate",), "invalid choice"),
    ],
)
def test_user_errors_exit_2_with_one_line(args, needle, cli):
    # main's status, and (but for builds, which first generate the default scan) the script's
    for r in [cli(*args)] + ([run(*args)] if args[0] != "build" else []):
        assert r.returncode == 2
        assert needle in r.stderr
        assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


def test_empty_and_truncated_files(tmp_path, afm_dir, cli):
    empty = tmp_path / "empty.gwy"
    empty.write_bytes(b"")
    r = cli("info", str(empty))
    assert r.returncode == 2 and "empty" in r.stderr
    src = (afm_dir / "SciFiDatasets__PTO_110_Virgin0001.gwy").read_bytes()
    cut = tmp_path / "cut.gwy"
    cut.write_bytes(src[: len(src) // 2])
    r = cli("info", str(cut))
    assert r.returncode == 2 and "cut.gwy" in r.stderr and "Traceback" not in r.stderr
