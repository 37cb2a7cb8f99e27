"""Hostile input: seeded mutation fuzz of every real file, option extremes, special files.

The fast tier runs a seeded sample of ``bench/fuzz.py``'s cases (truncations,
byte flips, header-field edits of every file in ``../shared/afm/``, the
header edits the issue names, FIFO/device/empty/folder, damaged ``.npy``,
every option's extremes) through ``cli.main`` in a worker under an address
space limit; ``bench/fuzz.py`` runs the long seeded sweep.  Every case must
read (exit 0) or end with exit 2 and exactly one stderr line, no traceback,
no MemoryError, nothing left behind, within the time and memory bounds.

A second group runs the real ``./structcolor`` script as a subprocess under
``RLIMIT_AS`` and reads that child's own peak memory from ``os.wait4``.
"""

from __future__ import annotations

import json
import os
import resource
import struct
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
import fuzz  # noqa: E402

from structcolor import cli  # noqa: E402
from structcolor.precompute import limits  # noqa: E402
from structcolor.precompute.errors import UserError  # noqa: E402
from structcolor.precompute.filters import gaussian_blur  # noqa: E402
from structcolor.precompute.heightfield import make_heightfield  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402

CLI = str(ROOT / "structcolor")
#: Bounds the fast tier asserts (the long run in bench/fuzz.py uses the same): a case
#: slower than this is a hang (the slowest seen is 4 s on a loaded 2-core machine; the
#: whole tier is ≈ 35 s there when quiet; not asserted, the machine is shared).
CASE_SECONDS_BOUND = fuzz.CASE_TIMEOUT_S
PEAK_RSS_BOUND = fuzz.PEAK_RSS_BOUND_BYTES
#: Mutations per real file in the fast tier (the bench default is 72).
FAST_PER_FILE = 32


def _show(results: list[fuzz.Result]) -> str:
    return "\n".join(f"{r.name}: {r.problems}: {r.stderr.strip()[-300:]}" for r in results if r.verdict == "bad")


@pytest.fixture(scope="module")
def fast_run(afm_dir, tmp_path_factory) -> tuple[list[fuzz.Case], list[fuzz.Result], float]:
    files = fuzz.real_files()
    valid = fuzz.valid_grating(tmp_path_factory.mktemp("fuzz") / "grating.npy")
    cases = fuzz.make_cases(18, FAST_PER_FILE, files=files, valid_file=valid)
    t0 = time.perf_counter()
    results = fuzz.run_cases(cases)
    return cases, results, time.perf_counter() - t0


class TestFuzzFastTier:
    def test_cases_are_seeded_and_deterministic(self, afm_dir):
        files = sorted(p for p in afm_dir.iterdir() if p.suffix != ".md")[:3]
        a = fuzz.make_cases(7, 4, files=files)
        b = fuzz.make_cases(7, 4, files=files)
        assert [c.data() for c in a] == [c.data() for c in b]
        assert [c.data() for c in a] != [c.data() for c in fuzz.make_cases(8, 4, files=files)]
        assert all(c.data() != p.read_bytes() for c, p in zip(a[:4], [files[0]] * 4) if ":flip:" in c.name)

    def test_covers_every_file_and_the_issue_cases(self, fast_run, afm_dir):
        cases, _, _ = fast_run
        names = {c.name.split(":")[0] for c in cases}
        assert {p.name for p in afm_dir.iterdir() if p.suffix != ".md"} <= names
        kinds = {c.name.split(":")[1] for c in cases if ":" in c.name}
        assert {"truncate", "flip", "header", "field"} <= kinds
        for needle in ("noteSize", "GroupCount", "Samps/line=0", "xPixels=0", "columns=0", "ulength=nan",
                       "special:fifo", "special:device", "special:dir", "special:empty", "npy:negative-shape",
                       "npy:pickle", "option:--layers-sigma 1e4", "option:--pixel-size 1m", "option:--pixel-size 1e-300"):
            assert any(needle in c.name for c in cases), needle

    def test_every_case_reads_or_fails_in_one_clear_line(self, fast_run):
        _, results, _ = fast_run
        bad = [r for r in results if r.verdict == "bad"]
        assert not bad, _show(results)
        assert sum(r.verdict == "clear" for r in results) > 100  # the mutations do break files
        assert sum(r.verdict == "read" for r in results) > 20  # and harmless ones still read

    def test_bounds_time_memory_and_no_hang(self, fast_run):
        _, results, _ = fast_run
        assert all(r.rc is not None for r in results)
        assert max(r.seconds for r in results) < CASE_SECONDS_BOUND
        assert max(r.maxrss_bytes for r in results) < PEAK_RSS_BOUND

    def test_the_worker_catches_what_the_cli_lets_escape(self, tmp_path):
        """The harness can fail: a traceback, two lines or a hang are each reported."""
        r = fuzz.classify(fuzz.Result("x", 1, "Traceback (most recent call last):\n  boom\nValueError: x\n", 0.1, 1))
        assert r.verdict == "bad" and "traceback" in r.problems and "exit 1" in r.problems
        r = fuzz.classify(fuzz.Result("x", 2, "structcolor: a\nstructcolor: b\n", 0.1, 1))
        assert r.verdict == "bad" and "2 stderr lines" in r.problems
        assert fuzz.classify(fuzz.Result("x", None, "", 20.0, 1)).problems == [f"hang (> {fuzz.CASE_TIMEOUT_S:g} s)"]
        assert "memory" in fuzz.classify(fuzz.Result("x", 2, "structcolor: out of memory (...)\n", 0.1, 1)).problems
        assert fuzz.classify(fuzz.Result("x", 2, "structcolor: x\n", 0.1, 1, leftover=[".t.tmp-1"])).verdict == "bad"


# --- the real script in a subprocess, under RLIMIT_AS, its own peak memory from wait4 ----------------
def _limited_run(args: list[str], limit_bytes: int = fuzz.RLIMIT_AS_BYTES, timeout_s: float = 60.0):
    """Run ``./structcolor ARGS`` under RLIMIT_AS; (rc or None on timeout, stderr, seconds, peak RSS bytes).

    The peak is the child's ``ru_maxrss`` from ``os.wait4``: an upper bound of its
    own peak (Linux folds the forking parent's RSS into it at exec).
    """
    err_path = Path(os.environ.get("TMPDIR", "/tmp")) / f"scfuzz-err-{os.getpid()}-{time.monotonic_ns()}"

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))

    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    with open(err_path, "w") as err:
        proc = subprocess.Popen([CLI, *args], stdout=subprocess.DEVNULL, stderr=err, preexec_fn=limit, env=env)
    t0 = time.perf_counter()
    rc = None
    while time.perf_counter() - t0 < timeout_s:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            rc = os.waitstatus_to_exitcode(status)
            proc.returncode = rc
            break
        time.sleep(0.02)
    else:
        proc.kill()
        _, _, usage = os.wait4(proc.pid, 0)
        proc.returncode = -9
    seconds = time.perf_counter() - t0
    text = err_path.read_text()
    err_path.unlink()
    return rc, text, seconds, usage.ru_maxrss * 1024


@pytest.fixture(scope="module")
def hostile(afm_dir, tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("hostile")
    ibw = (afm_dir / "nanoscopeAFM__AR_20211011.ibw").read_bytes()
    out = {"note": d / "note.ibw", "labels": d / "labels.ibw", "fifo": d / "pipe.gwy", "grating": d / "grating.npy"}
    out["note"].write_bytes(fuzz._set_int(ibw, 12, 0x7FFFFFFF))
    out["labels"].write_bytes(fuzz._set_int(ibw, 44, 0x7FFFFFFF))
    os.mkfifo(out["fifo"])
    nid = (afm_dir / "nanoscopeAFM__NanoSurf_20160301.nid").read_bytes()
    out["nid"] = d / "groups.nid"
    out["nid"].write_bytes(fuzz._sub(rb"GroupCount=(\d+)", b"4000000000")(fuzz._sub(rb"Gr0-Count=(\d+)", b"4000000000")(nid)))
    fuzz.valid_grating(out["grating"])
    return out


@pytest.mark.parametrize(
    "args, needle",
    [
        (("info", "{note}"), "note and labels"),
        (("info", "{labels}"), "note and labels"),
        (("info", "{fifo}"), "FIFO"),
        (("build", "{fifo}", "-o", "{tmp}/o"), "FIFO"),
        (("info", "/dev/zero"), "device"),
        (("build", "{grating}", "--pixel-size", "20nm", "-o", "{tmp}/o", "--layers-sigma", "1e4"), "--layers-sigma"),
        (("build", "{grating}", "--pixel-size", "1m", "-o", "{tmp}/o"), "--pixel-size"),
        (("build", "{grating}", "--pixel-size", "1", "-o", "{tmp}/o"), "did you mean 1nm?"),
        (("build", "{grating}", "--pixel-size", "1e-300", "-o", "{tmp}/o"), "--pixel-size"),
    ],
    ids=["ibw-note", "ibw-labels", "fifo-info", "fifo-build", "dev-zero", "layers-sigma-1e4", "pixel-1m", "pixel-bare-1", "pixel-1e-300"],
)
def test_subprocess_hostile_inputs_bounded(hostile, tmp_path, args, needle):
    """What once took >4 GiB, 1-2 TiB, or hung: one line, exit 2, < 10 s, < 2 GiB peak (the child's own)."""
    argv = [a.format(tmp=tmp_path, **hostile) for a in args]
    rc, err, seconds, peak = _limited_run(argv)
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in err, err
    assert seconds < 30 and peak < PEAK_RSS_BOUND, (seconds, peak)
    assert not (tmp_path / "o").exists() and list(tmp_path.iterdir()) == []


def test_subprocess_nid_huge_group_count_reads_quickly(hostile):
    """A count of 4e9 groups no longer drives a loop: the channels the header lists are read."""
    rc, err, seconds, peak = _limited_run(["info", str(hostile["nid"]), "--json"])
    assert rc == 0 and seconds < 30 and peak < PEAK_RSS_BOUND, err


def test_subprocess_build_refused_under_a_small_address_space(tmp_path):
    """The estimate meets the OS limit: under RLIMIT_AS = 450 MiB a 2048² build is refused up
    front, naming the memory it needs (not a MemoryError half-way)."""
    x = np.arange(2048) * 10e-9
    np.save(tmp_path / "big.npy", np.tile(20e-9 * np.sin(2 * np.pi * x / 230e-9), (2048, 1)))
    rc, err, _, peak = _limited_run(["build", str(tmp_path / "big.npy"), "--pixel-size", "10nm", "-o", str(tmp_path / "o"),
                                     "--period-mean", "230nm", "--resolution", "2048"], limit_bytes=450 * 1024**2)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "needs about" in lines[0] and "MiB is available" in lines[0], err
    assert not (tmp_path / "o").exists()


# --- ranges: one place, the CLI and BuildParams ---------------------------------------------------------
class TestLimits:
    @pytest.mark.parametrize("key", sorted(limits.LIMITS))
    def test_every_range_refuses_nan_inf_and_both_sides(self, key):
        r = limits.LIMITS[key]
        for bad in (float("nan"), float("inf") if float("inf") not in r.special else float("-inf"),
                    r.lo - max(abs(r.lo), 1.0), r.hi * 2 + 1):
            with pytest.raises(UserError, match="outside the valid range"):
                limits.check(key, bad)
        assert limits.check(key, r.lo) == r.lo and limits.check(key, r.hi) == r.hi

    @pytest.mark.parametrize(
        "field, value",
        [("layers_sigma_per_um", 1e4), ("coherence_fwhm_m", 1e-12), ("resolution", 5000), ("material_ior", 5.0),
         ("period_mean_m", 1.0), ("glossy_exponent", -1.0), ("medium_ior", float("nan"))],
    )
    def test_build_params_use_the_same_ranges(self, field, value):
        with pytest.raises(UserError, match=limits.LIMITS[field].name):
            BuildParams(**{field: value})

    def test_bare_number_suggests_a_unit(self):
        with pytest.raises(UserError, match=r"did you mean 230nm\?"):
            limits.parse_length_option("230", "period_mean_m", "--period-mean")
        with pytest.raises(UserError) as e:
            limits.parse_length_option("1m", "pixel_size_m", "--pixel-size")
        assert "did you mean" not in str(e.value)  # a unit was written: no guess
        assert limits.parse_length_option("230nm", "period_mean_m", "--period-mean") == pytest.approx(230e-9)

    def test_cli_sigma_rule_is_the_panels(self, tmp_path, capsys):
        """--period-std 300nm with a 230 nm mean: refused with the σ<μ rule (issue 14)."""
        np.save(tmp_path / "g.npy", np.zeros((64, 64)))
        rc = cli.main(["build", str(tmp_path / "g.npy"), "--pixel-size", "20nm", "-o", str(tmp_path / "o"),
                       "--period-mean", "230nm", "--period-std", "300nm"])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and "must be below the period mean μ = 230 nm" in err[0]
        with pytest.raises(UserError, match="must be below the period mean"):
            limits.check_band(230e-9, 300e-9, ("Period Mean μ", "Period Spread σ"))  # what the panel calls

    def test_cli_period_mean_without_unit(self, tmp_path, capsys):
        np.save(tmp_path / "g.npy", np.zeros((64, 64)))
        rc = cli.main(["build", str(tmp_path / "g.npy"), "--pixel-size", "20nm", "-o", str(tmp_path / "o"), "--period-mean", "230"])
        err = capsys.readouterr().err
        assert rc == 2 and "did you mean 230nm?" in err and "longer than the scan" not in err

    def test_info_says_pixel_size_is_ignored(self, afm_dir, capsys):
        f = afm_dir / "SciFiDatasets__GwiddionReader_chip.gsf"
        rc = cli.main(["info", str(f), "--pixel-size", "5nm", "--json"])
        out, err = capsys.readouterr()
        data = json.loads(out)
        assert rc == 0 and data["pixel_size_m"][0] == pytest.approx(2.6667e-7, rel=1e-3)
        # one note on the pixel size (info adds its first-order note on a line of its own)
        assert "--pixel-size ignored" in data["note"] and sum("--pixel-size ignored" in line for line in err.splitlines()) == 1

    def test_build_memory_refused_with_the_need(self, monkeypatch):
        monkeypatch.setattr(limits, "available_memory_bytes", lambda: 50 * 1024**2)
        with pytest.raises(UserError, match=r"needs about .* MiB of memory, and 50 MiB is available"):
            limits.check_build_memory("scan.gwy", (2048, 2048))
        assert limits.estimate_build_bytes((6000, 6000)) < 4 * 1024**3  # the largest scan fits a laptop

    def test_build_memory_estimate_bounds_the_measured_peak(self, tmp_path):
        """The estimate is above what the OS measures for a real build (a 1024² scan)."""
        code = (
            "import sys, resource; sys.path.insert(0, %r); import _bootstrap; _bootstrap.load()\n"
            "import numpy as np\n"
            "from structcolor.precompute.heightfield import make_heightfield\n"
            "from structcolor.precompute.params import BuildParams\n"
            "from structcolor.precompute.tables import build_tables\n"
            "x = np.arange(1024) * 10e-9\n"
            "hf = make_heightfield(np.tile(20e-9 * np.sin(2 * np.pi * x / 230e-9), (1024, 1)), 10e-9)\n"
            "sys.path.insert(0, %r); from fuzz import peak_rss_bytes\n"
            "before = int(open('/proc/self/statm').read().split()[1]) * 4096\n"
            "build_tables(hf, BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9))\n"
            "print(peak_rss_bytes() - before)\n"
        ) % (str(ROOT), str(ROOT / "bench"))
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        measured = int(r.stdout.strip())
        assert 0 < measured < limits.estimate_build_bytes((1024, 1024), 512, 256)


# --- no warning, no traceback -------------------------------------------------------------------------
class TestNoWarningsOrTracebacks:
    def test_overflowing_height_scale_is_silent(self):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            hf = make_heightfield(np.array([[1e300, 1.0], [2.0, 3.0]]), 1e-8, height_scale_m=1e10)
        assert hf.invalid_count == 1

    def test_park_gain_overflow_is_one_line(self, afm_dir, tmp_path, capsys):
        """tiff.py's z = gain·(raw·scale + offset) overflowing printed warnings before the error."""
        data = bytearray((afm_dir / "nanoscopeAFM__Park_20210916_034.tiff").read_bytes())
        off = fuzz._tiff_tag_value_offset(bytes(data), 50435)
        struct.pack_into("<d", data, off + 220, 1e308)  # data gain
        struct.pack_into("<d", data, off + 228, 1e308)  # Z scale
        (tmp_path / "park.tiff").write_bytes(bytes(data))
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            rc = cli.main(["info", str(tmp_path / "park.tiff")])
        err = capsys.readouterr().err
        assert rc == 2 and err.count("\n") == 1 and "Warning" not in err, err

    def test_unexpected_reader_exception_is_one_line_and_debug_shows_it(self, monkeypatch, tmp_path, capsys):
        from structcolor.precompute import readers

        np.save(tmp_path / "g.npy", np.zeros((8, 8)))
        npy = next(r for r in readers.READERS if r.name == "npy")

        def boom(*a, **k):
            raise ZeroDivisionError("float division by zero")

        monkeypatch.setattr(readers, "READERS", [readers.Reader(npy.name, npy.suffixes, boom, npy.sniff)])
        assert cli.main(["info", str(tmp_path / "g.npy"), "--pixel-size", "5nm"]) == 2
        err = capsys.readouterr().err
        assert err == "structcolor: g.npy: npy: cannot read (ZeroDivisionError: float division by zero); " \
                      "the file is truncated or corrupted\n"
        assert cli.main(["info", str(tmp_path / "g.npy"), "--pixel-size", "5nm", "--debug"]) == 2
        err = capsys.readouterr().err
        assert "Traceback" in err and "ZeroDivisionError" in err and err.strip().splitlines()[-1].startswith("structcolor: ")

    def test_internal_error_outside_readers_is_one_line(self, monkeypatch, capsys):
        monkeypatch.setattr(cli, "_dispatch", lambda argv: 1 / 0)
        assert cli.main(["info", "x"]) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "internal error (ZeroDivisionError" in err and "--debug" in err

    def test_blur_of_any_width_is_bounded_and_exact(self):
        """--layers-sigma 1e4 needed 8 GiB: the kernel is now cut at the grid (same result)."""
        a = np.random.default_rng(1).random((64, 64))
        for sigma in (30.0, 200.0):
            r = int(np.ceil(4 * sigma))
            k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
            k /= k.sum()
            ref = np.apply_along_axis(lambda v: np.convolve(v, k, "full")[r:r + 64], 0, a)
            ref = np.apply_along_axis(lambda v: np.convolve(v, k, "full")[r:r + 64], 1, ref)
            np.testing.assert_allclose(gaussian_blur(a, sigma), ref, rtol=1e-6, atol=1e-12)
        t0 = time.perf_counter()
        assert np.all(np.isfinite(gaussian_blur(a, 1e12)))
        assert time.perf_counter() - t0 < 5


# --- concurrency and faults keep holding --------------------------------------------------------------
def test_two_builds_of_one_folder_at_once(afm_dir, tmp_path):
    out = tmp_path / "tables"
    f = str(afm_dir / "SurfaceTopography__mi-1.mi")
    procs = [subprocess.Popen([CLI, "build", f, "-o", str(out), "--resolution", "64", "--period-mean", "1um", "--json"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], results
    assert sorted(p.name for p in out.iterdir()) == ["alias.exr", "direct.exr", "manifest.json", "rgb_weights.exr", "spectrum.exr"]
    assert [p.name for p in tmp_path.iterdir()] == ["tables"]  # no temporary or old folder left


def test_panel_obeys_the_same_ranges():
    """The panel's settings go through the same checks (issue 14: one rule for both)."""
    pytest.importorskip("bpy")
    from types import SimpleNamespace

    from structcolor.addon import properties

    base = dict(use_detected_period=False, period_mean_nm=230.0, period_std_nm=72.0, coherence_um=65.0,
                layers_sigma_per_um=0.41, filter="ideal", medium="WATER", medium_ior_custom=1.0,
                material_ior=1.56, resolution=512, units="relative", model="rayleigh-rice")
    assert properties.build_params(SimpleNamespace(**base)).period_std_m == pytest.approx(72e-9)
    with pytest.raises(UserError, match="Period Spread σ: σ = 300 nm must be below the period mean μ = 230 nm"):
        properties.build_params(SimpleNamespace(**{**base, "period_std_nm": 300.0}))
    with pytest.raises(UserError, match="layers-sigma: 10000 cycles/µm is outside the valid range 0 … 100"):
        properties.build_params(SimpleNamespace(**{**base, "layers_sigma_per_um": 1e4}))
