"""Nothing wrong exits 0: OS errors, option values and implausible reads are one line with exit 2.

The system's refusals are real where this machine can make them (``/proc`` where no
file can be made, ``/proc/self/mem``'s I/O error, names longer than the file system
takes, ``RLIMIT_FSIZE`` and ``RLIMIT_AS`` on the real script); a full disk is an
``ENOSPC`` raised where the writer would meet it.  The damaged scans are real
instrument files cut or edited (``bench/fuzz.py``'s targeted edits).
"""

from __future__ import annotations

import errno
import json
import os
import resource
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CLI = str(ROOT / "structcolor")
sys.path.insert(0, str(ROOT / "bench"))
import fuzz  # noqa: E402

LONG = "n" * 300


def _one_line(r, *needles: str) -> str:
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.fixture()
def tables(small_egg_tables, tmp_path) -> Path:
    d = tmp_path / "tables"
    shutil.copytree(small_egg_tables, d)
    return d


# --- OS errors ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "args, needles",
    [
        (("build", "-o", "/proc/nope/tables", "--resolution", "32"), ("/proc/nope/tables", "no such file or folder")),
        (("build", "-o", "{tmp}/" + LONG, "--resolution", "32"), ("-o", "too long")),
        (("build", "-o", "{tmp}/" + LONG + "/t", "--resolution", "32"), ("-o", "too long")),
        (("slice", "{tables}", "--wi", "60,180", "-o", "/proc/x.png"), ("/proc/x.png", "no such file or folder")),
        (("slice", "{tables}", "--wi", "60,180", "-o", "{tmp}/" + LONG + ".png"), ("-o", "too long")),
        (("info", "/proc/self/mem"), ("/proc/self/mem", "I/O error")),
        (("info", "{tmp}/" + LONG + ".gwy"), ("name too long",)),
        (("brdf", "{tmp}/" + LONG, "--wi", "60,180", "--wo", "30,180"), ("name too long",)),
    ],
    ids=["build-proc", "build-long", "build-long-parent", "slice-proc", "slice-long", "info-proc-mem", "info-long",
         "brdf-long"],
)
def test_os_error_is_one_line_naming_path_and_cause(cli, tables, tmp_path, args, needles):
    """Used to be exit 1 with "No such file or directory" (no path), "Input/output error", or a bare errno text."""
    before = sorted(p.name for p in tmp_path.iterdir())
    r = cli(*(a.format(tmp=tmp_path, tables=tables) for a in args))
    _one_line(r, *needles)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing created, not even a folder


def test_unreadable_table_folder_names_the_manifest(cli, tables, monkeypatch):
    """A manifest the system will not let us read (permission: root reads everything, so the refusal is raised)."""
    from structcolor.precompute import table_io

    def denied(path):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))

    monkeypatch.setattr(table_io, "_read_bounded", denied)
    _one_line(cli("brdf", tables, "--wi", "60,180", "--wo", "30,180"), "manifest.json", "permission denied")


def test_full_disk_while_writing_a_slice_names_the_file(cli, tables, tmp_path, monkeypatch):
    """The image writer raises ENOSPC without a file name: the line still names the slice (used: "File too large" alone)."""
    from structcolor.precompute import slices

    def full(path, image):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(slices, "write_png", full)
    _one_line(cli("slice", tables, "--wi", "60,180", "-o", tmp_path / "s.png"), str(tmp_path / "s.png"), "disk full")
    assert not (tmp_path / "s.png").exists()


def _limited(args: list[str], *, fsize: int | None = None, address: int | None = None, cwd: Path | None = None):
    def limit() -> None:
        if fsize is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))
        if address is not None:
            resource.setrlimit(resource.RLIMIT_AS, (address, address))

    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    return subprocess.run([CLI, *args], capture_output=True, text=True, preexec_fn=limit, env=env, cwd=cwd,
                          timeout=300)


@pytest.mark.parametrize("verb", ["slice", "build", "render"])
def test_file_size_limit_is_one_line_without_traceback(tables, tmp_path, verb):
    """``ulimit -f 16``: slice said only "File too large" (exit 1), build "internal error (RuntimeError …)", render printed
    two Python tracebacks from Cycles' shader compile and exited 1."""
    if verb == "render":
        pytest.importorskip("bpy")
    fuzz.valid_grating(tmp_path / "g.npy")
    args = {
        "slice": ["slice", str(tables), "--wi", "60,180", "-o", str(tmp_path / "s.png"), "--size", "256"],
        "build": ["build", str(tmp_path / "g.npy"), "--pixel-size", "20nm", "--period-mean", "230nm", "-o",
                  str(tmp_path / "t"), "--resolution", "64"],
        "render": ["render", str(tables), "-o", str(tmp_path / "r.png"), "--resolution", "16x16", "--samples", "1"],
    }[verb]
    r = _limited(args, fsize=4 * 1024)
    line = _one_line(r, "file" if verb != "render" else "ulimit -f")
    if verb != "render":
        assert "file too large" in line and str(tmp_path) in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.npy", "tables"]  # no image, no folder, no temporary


def test_render_memory_is_refused_up_front(tmp_path):
    """``--resolution 16384x16384`` was accepted and died of std::bad_alloc (SIGABRT) after 333 s; 4096² fits this
    machine's RAM but not 3 GiB of address space."""
    pytest.importorskip("bpy")
    for size in ("16384x16384", "4096x4096"):
        r = _limited(["render", "-o", str(tmp_path / "big.png"), "--resolution", size], address=3 * 1024**3)
        _one_line(r, "--resolution", size, "needs about", "address space (ulimit -v)")
    assert list(tmp_path.iterdir()) == []
    r = _limited(["render", "-o", str(tmp_path / "small.png"), "--resolution", "16x16", "--samples", "1"],
                 address=3 * 1024**3)
    assert r.returncode == 0 and (tmp_path / "small.png").is_file(), r.stderr  # what fits is not refused


def test_render_memory_estimate_is_the_documented_sum():
    from structcolor.precompute import limits

    resident, address = limits.estimate_render_bytes((1000, 2000))
    assert resident == limits.RENDER_FIXED_RESIDENT_BYTES + 2_000_000 * limits.RENDER_BYTES_PER_PIXEL
    assert address - resident == limits.RENDER_FIXED_ADDRESS_BYTES - limits.RENDER_FIXED_RESIDENT_BYTES
    assert limits.estimate_render_bytes((1000, 2000), denoise=True)[0] > resident


# --- options --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "args, needle",
    [
        (("brdf", "{tables}", "--wi", "60,180", "--wo", "30,180", "--period-scale", "1e300"), "--period-scale"),
        (("brdf", "{tables}", "--wi", "60,180", "--wo", "30,180", "--period-scale", "1e-300"), "--period-scale"),
        (("brdf", "{tables}", "--wi", "60,180", "--wo", "30,180", "--period-scale", "nan"), "--period-scale"),
        (("brdf", "{tables}", "--wi", "60,180", "--wo", "30,180", "--orientation", "1e300"), "--orientation"),
        (("brdf", "{tables}", "--wi", "30,1e300", "--wo", "30,180"), "--wi"),
        (("brdf", "{tables}", "--wi", "30,180", "--wo", "30,-1e300"), "--wo"),
        (("brdf", "", "--wi", "60,180", "--wo", "30,180"), "empty"),
        (("slice", "{tables}", "--wi", "60,180", "-o", ""), "-o"),
        (("build", "-o", "{tmp}/t", "--period-mean", ""), "--period-mean"),
        (("build", "-o", "{tmp}/t", "--period-std", ""), "--period-std"),
        (("build", "-o", "{tmp}/t", "--coherence-fwhm", ""), "--coherence-fwhm"),
        (("build", "-o", "{tmp}/t", "--medium", ""), "--medium"),
        (("build", "-o", "", "--resolution", "32"), "-o"),
        (("build", "-o", "Z:\\t", "--resolution", "32"), "Windows path"),
        (("slice", "{tables}", "--wi", "60,180", "-o", "Z:\\r.png"), "Windows path"),
        (("slice", "{tables}", "--wi", "60,180", "-o", "Z:/r.png"), "Windows path"),
    ],
)
def test_option_is_refused_in_one_line_before_any_work(cli, tables, tmp_path, monkeypatch, args, needle):
    """Used to be an internal error (NaN in JSON, ZeroDivisionError), the default silently, or a stray folder."""
    monkeypatch.chdir(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    _one_line(cli(*(a.format(tmp=tmp_path, tables=tables) for a in args)), needle)
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--period-mean", ""], "--period-mean"),
        (["--medium", ""], "--medium"),
        (["--camera", "30,1e300"], "--camera"),
        (["--sun", "45,1e300,3"], "--sun"),
        (["-o", "Z:\\r.png"], "Windows path"),
        (["--resolution", ""], "--resolution"),
    ],
)
def test_render_option_is_refused_before_rendering(cli, tmp_path, monkeypatch, extra, needle):
    pytest.importorskip("bpy")
    monkeypatch.chdir(tmp_path)
    args = ["render", "-o", str(tmp_path / "r.png"), *extra]
    r = cli(*args)
    _one_line(r, needle)
    assert list(tmp_path.iterdir()) == []


def test_ranges_in_range_still_work(cli, tables):
    r = cli("brdf", tables, "--wi", "60,-180", "--wo", "30,360", "--period-scale", "1000", "--orientation", "-360", "--json")
    assert r.returncode == 0, r.stderr
    assert all(v == v for v in json.loads(r.stdout)["rgb_rendered_per_sr"])


# --- plausibility at read time --------------------------------------------------------------------
@pytest.mark.parametrize(
    "source, label, needle",
    [
        ("SurfaceTopography__matrix-3.txt", "cut to 1 kB", "at least 2 rows"),
        ("SurfaceTopography__matrix-3.txt", "a height 1.6e299", "implausible"),
    ],
)
def test_info_refuses_what_build_refuses(cli, afm_dir, tmp_path, source, label, needle):
    """A Gwyddion matrix cut to 1 kB read as a 1 x 76 scan with a 10 µm pixel; a height of 1.6e299 m: info said exit 0."""
    src = afm_dir / source
    edit = dict(fuzz._targeted(src))[label]
    f = tmp_path / source
    f.write_bytes(edit(src.read_bytes()))
    assert f.read_bytes() != src.read_bytes()
    info = cli("info", f, "--json")
    build = cli("build", f, "-o", tmp_path / "t", "--resolution", "32")
    _one_line(info, needle)
    assert build.returncode == 2


def test_fuzz_flags_an_implausible_read():
    """The fuzz's own check of what info printed can fail."""
    good = {"shape": [4, 4], "height_min_m": -1e-8, "height_max_m": 1e-8, "pixel_size_m": [1e-8, 1e-8]}
    assert fuzz.implausible_read(json.dumps(good)) == ""
    assert "1x76" in fuzz.implausible_read(json.dumps({**good, "shape": [1, 76]}))
    assert "height_max_m" in fuzz.implausible_read(json.dumps({**good, "height_max_m": 1.6e299}))
    r = fuzz.classify(fuzz.Result("x", 0, "", 0.1, 1, stdout=json.dumps({**good, "shape": [1, 76]})))
    assert r.verdict == "bad" and any("implausible" in p for p in r.problems)
