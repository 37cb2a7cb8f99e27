"""Table folders are never lost or trusted blindly: crash-safe replacement (a kill injected at every
step of the protocol), concurrent builds, and verification of damaged folders before use."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from structcolor.precompute.atomic import FOLDER_STEPS, KILL_ENV, atomic_write, folder_lock
from structcolor.precompute.errors import UserError
from structcolor.precompute.params import BuildParams, cli_options
from structcolor.precompute.synthetic import egg_sac_like
from structcolor.precompute.tables import (
    TABLE_FILES,
    TABLES_FORMAT,
    _write_exr,
    build_tables,
    load_tables,
    read_manifest,
    tables_up_to_date,
    verify_tables,
    write_tables,
)

ROOT = Path(__file__).resolve().parents[1]
TINY = BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9, resolution=32, direct_resolution=16)
FILE_STEPS = tuple(f"file:{role}.exr" for role in TABLE_FILES) + ("file:manifest.json",)
#: Every point of write_tables / replace_folder where a kill is injected, in protocol order.
ALL_STEPS = FOLDER_STEPS[:3] + FILE_STEPS + FOLDER_STEPS[3:]
OLD, NEW = 111.0, 222.0  # "seconds" marks which build a folder came from


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    """A tiny verified table folder the children copy from (no build in the child)."""
    t = build_tables(egg_sac_like(size_px=128, extent_m=6e-6), TINY)
    return write_tables(t, tmp_path_factory.mktemp("src") / "tables")


def _write_marked(source: Path, target: Path, seconds: float) -> Path:
    t = load_tables(source)
    t.manifest["seconds"] = seconds
    return write_tables(t, target)


def _child(source: Path, target: Path, seconds: float, kill_at: str | None = None) -> subprocess.Popen:
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); import _bootstrap; _bootstrap.load()\n"
        "import structcolor.precompute.table_io as T\n"
        "w = T.read_exr(sys.argv[2] + '/rgb_weights.exr')[0]\n"
        "T.rgb_weights = lambda: w  # the same weights, without importing colour-science in every child\n"
        "t = T.load_tables(sys.argv[2]); t.manifest['seconds'] = float(sys.argv[4]); T.write_tables(t, sys.argv[3])\n"
    )
    env = {k: v for k, v in os.environ.items() if k != KILL_ENV}
    if kill_at:
        env[KILL_ENV] = kill_at
    return subprocess.Popen([sys.executable, "-c", code, str(ROOT), str(source), str(target), str(seconds)], env=env)


def _marker(folder: Path) -> float:
    return float(verify_tables(folder)["seconds"])


@pytest.mark.parametrize(
    "step, replacing",
    [(s, True) for s in ALL_STEPS] + [(s, False) for s in ALL_STEPS if s != "old-moved"],
    ids=[f"replace-{s}" for s in ALL_STEPS] + [f"fresh-{s}" for s in ALL_STEPS if s != "old-moved"],
)
def test_kill_at_every_step_keeps_old_or_new_tables(source, tmp_path, step, replacing):
    """os._exit at each step: the folder reads as the old or the new tables, and the next build cleans up."""
    target = tmp_path / "out"
    if replacing:
        _write_marked(source, target, OLD)
    proc = _child(source, target, NEW, kill_at=step)
    assert proc.wait(timeout=120) == 137, "the child must reach the injected kill"
    after_swap = ALL_STEPS.index(step) >= ALL_STEPS.index("new-moved")
    if after_swap:
        assert _marker(target) == NEW
    elif replacing:
        assert _marker(target) == OLD  # restored when the kill fell between the two renames
    else:
        with pytest.raises(UserError, match="not a structcolor table folder"):
            verify_tables(target)
    # The next build succeeds, without waiting on the dead one's lock, and leaves nothing stale.
    _write_marked(source, target, 333.0)
    assert _marker(target) == 333.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_kill_leaves_stale_temporary_that_the_next_build_removes(source, tmp_path):
    target = tmp_path / "out"
    assert _child(source, target, NEW, kill_at="file:alias.exr").wait(timeout=120) == 137
    stale = [p.name for p in tmp_path.iterdir()]
    assert len(stale) == 1 and stale[0].startswith(".out.tmp-")  # the case the test guards
    _write_marked(source, target, OLD)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_the_old_protocols_leftovers_are_recovered(source, tmp_path):
    """What the issue found after a kill under the previous write_tables: no folder, the old tables hidden
    in ``.out.old-PID``, a half ``.out.tmp-*``.  The next read brings the old tables back and clears the rest."""
    _write_marked(source, tmp_path / "x", OLD)
    os.replace(tmp_path / "x", tmp_path / ".out.old-4242")
    (tmp_path / ".out.tmp-abc").mkdir()
    (tmp_path / ".out.tmp-abc" / "spectrum.exr").write_bytes(b"half")
    assert _marker(tmp_path / "out") == OLD
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_concurrent_builds_of_one_folder_all_succeed(source, tmp_path):
    """Three builds released together into the same folder: all exit 0, one complete folder remains."""
    target = tmp_path / "out"
    _write_marked(source, target, OLD)
    with folder_lock(target):  # hold them at the lock so they start their writes together
        procs = [_child(source, target, 400.0 + i) for i in range(3)]
    assert [p.wait(timeout=120) for p in procs] == [0, 0, 0]
    assert _marker(target) in (400.0, 401.0, 402.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_reader_during_a_swap_waits_and_sees_the_new_tables(source, tmp_path):
    """A reader arriving between a build's two renames waits for the build, then reads the new folder."""
    import threading

    target = tmp_path / "out"
    _write_marked(source, target, OLD)
    new = _write_marked(source, tmp_path / "new", NEW)
    staged = tmp_path / ".out.tmp-staged"
    os.replace(new, staged)
    result: dict = {}
    with folder_lock(target):  # what replace_folder holds while it swaps
        os.replace(target, tmp_path / ".out.old")  # step 2 done, step 3 not yet
        reader = threading.Thread(target=lambda: result.update(t=load_tables(target)))
        reader.start()
        reader.join(timeout=0.5)  # it cannot finish while the lock is held, whatever the timing
        assert reader.is_alive() and not result
        os.replace(staged, target)
        shutil.rmtree(tmp_path / ".out.old")
    reader.join(timeout=60)
    assert result["t"].manifest["seconds"] == NEW
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_refuses_to_replace_a_folder_that_is_not_tables(source, tmp_path, monkeypatch):
    mine = tmp_path / "photos"
    mine.mkdir()
    (mine / "holiday.jpg").write_bytes(b"x")
    with pytest.raises(UserError, match="refusing to replace"):
        _write_marked(source, mine, NEW)
    assert (mine / "holiday.jpg").read_bytes() == b"x"
    a_file = tmp_path / "file"
    a_file.write_text("keep")
    with pytest.raises(UserError, match="is a file, not a folder"):
        _write_marked(source, a_file, NEW)
    assert a_file.read_text() == "keep"
    from structcolor.cli import main
    from structcolor.precompute import tables as tables_module

    monkeypatch.setattr(tables_module, "build_tables", lambda *a, **k: pytest.fail("built before checking -o"))
    assert main(["build", "-o", str(mine)]) == 2  # refused before the build, not after it
    assert main(["build", "-o", str(a_file / "sub")]) == 2


def test_folders_and_files_follow_the_umask(source, tmp_path):
    old = os.umask(0o027)
    try:
        out = _write_marked(source, tmp_path / "out", NEW)
        note = atomic_write(tmp_path / "note.txt", "hi")
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == 0o750
    assert stat.S_IMODE((out / "spectrum.exr").stat().st_mode) == 0o640
    assert stat.S_IMODE((out / "manifest.json").stat().st_mode) == 0o640
    assert stat.S_IMODE(note.stat().st_mode) == 0o640 and note.read_text() == "hi"


# --- verification ---------------------------------------------------------------------------------


@pytest.fixture
def damaged(source, tmp_path) -> Path:
    d = tmp_path / "tables"
    shutil.copytree(source, d)
    return d


def _manifest(d: Path) -> dict:
    return json.loads((d / "manifest.json").read_text())


def _rewrite_table(d: Path, role: str, data: np.ndarray, reseal: bool = True) -> None:
    """Replace one EXR with ``data`` and (optionally) record its true hash, so only the content check can catch it."""
    import hashlib

    name = f"{role}.exr"
    path = d / name
    path.unlink()
    if np.all(np.isfinite(data)):
        _write_exr(path, data)
    else:  # _write_exr refuses NaN: write it with OpenEXR directly, as a foreign tool would
        import OpenEXR

        OpenEXR.File({"type": OpenEXR.scanlineimage}, {"RGB" if data.ndim == 3 else "Y": data.astype(np.float32)}).write(str(path))
    if reseal:
        m = _manifest(d)
        m["integrity"]["sha256"][name] = hashlib.sha256(path.read_bytes()).hexdigest()
        m["integrity"]["bytes"][name] = path.stat().st_size
        (d / "manifest.json").write_text(json.dumps(m))


def _edit_manifest(d: Path, fn) -> None:
    m = _manifest(d)
    fn(m)
    (d / "manifest.json").write_text(json.dumps(m))


CASES = {
    "zero-byte direct.exr": (lambda d: (d / "direct.exr").write_bytes(b""), "direct.exr", "bytes"),
    "garbage direct.exr": (lambda d: (d / "direct.exr").write_bytes(os.urandom((d / "direct.exr").stat().st_size)), "direct.exr", "SHA-256"),
    "missing alias.exr": (lambda d: (d / "alias.exr").unlink(), "alias.exr", "missing"),
    "negative texel": (lambda d: _rewrite_table(d, "spectrum", -np.ones((32, 32))), "spectrum.exr", "negative"),
    # the direct table's side is the manifest's (direct_resolution × period_scale_max, issue 17)
    "NaN texel": (lambda d: _rewrite_table(d, "direct", np.full((len(_manifest(d)["direct"]["blur_levels"]) * _manifest(d)["direct"]["resolution"],
                                                              _manifest(d)["direct"]["resolution"], 3), np.nan)),
                  "direct.exr", "NaN"),
    "wrong-size spectrum": (lambda d: _rewrite_table(d, "spectrum", np.ones((8, 8))), "spectrum.exr", "shape"),
    "wrong channels": (lambda d: _rewrite_table(d, "spectrum", np.ones((32, 32, 3))), "spectrum.exr", "channels"),
    "format 1": (lambda d: _edit_manifest(d, lambda m: m.update(structcolor_tables=1)), "manifest.json", "format 1"),
    "older format": (lambda d: _edit_manifest(d, lambda m: m.update(structcolor_tables=TABLES_FORMAT - 1)), "manifest.json", f"format {TABLES_FORMAT - 1},"),
    "newer format": (lambda d: _edit_manifest(d, lambda m: m.update(structcolor_tables=TABLES_FORMAT + 1)), "manifest.json", f"format {TABLES_FORMAT + 1},"),
    "format as text": (lambda d: _edit_manifest(d, lambda m: m.update(structcolor_tables=str(TABLES_FORMAT))), "manifest.json", "format '"),
    "format None": (lambda d: _edit_manifest(d, lambda m: m.pop("structcolor_tables")), "manifest.json", "format None"),
    "no grid": (lambda d: _edit_manifest(d, lambda m: m.pop("grid")), "manifest.json", "'grid.resolution' is missing"),
    "grid is a string": (lambda d: _edit_manifest(d, lambda m: m.update(grid="x")), "manifest.json", "'grid' = 'x'"),
    "NaN-free bad number": (lambda d: _edit_manifest(d, lambda m: m["shading"].update(n1=-1)), "manifest.json", "shading.n1"),
    "file name with a path": (lambda d: _edit_manifest(d, lambda m: m["files"].update(alias="../x.exr")), "manifest.json", "files.alias"),
    "no hashes": (lambda d: _edit_manifest(d, lambda m: m.pop("integrity")), "manifest.json", "content hash"),
    "manifest a list": (lambda d: (d / "manifest.json").write_text("[1, 2]"), "manifest.json", "not a JSON object"),
    "manifest truncated": (lambda d: (d / "manifest.json").write_text('{"structcolor_tables": 5, "gr'), "manifest.json", "damaged manifest"),
    "manifest not UTF-8": (lambda d: (d / "manifest.json").write_bytes(b"\xff\xfe{}"), "manifest.json", "damaged manifest"),
    "no manifest": (lambda d: (d / "manifest.json").unlink(), "tables", "no manifest.json"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_damaged_folder_is_one_line_naming_the_file(source, damaged, case):
    damage, file, needle = CASES[case]
    damage(damaged)
    with pytest.raises(UserError) as err:
        load_tables(damaged)
    msg = str(err.value)
    assert "\n" not in msg and needle in msg and f"{damaged}" in msg
    assert msg.split(":", 1)[0].endswith(file)
    assert "rebuild" in msg or "build one" in msg
    assert not tables_up_to_date(damaged, _manifest(source)["cache_key"])  # a cache hit would rebuild it


def test_intact_folder_verifies_and_is_up_to_date(source):
    m = verify_tables(source)
    assert set(m["integrity"]["sha256"]) == {f"{r}.exr" for r in TABLE_FILES}
    assert tables_up_to_date(source, m["cache_key"])


@pytest.mark.parametrize("verb", ["brdf", "slice", "render"])
def test_every_command_refuses_a_damaged_folder(damaged, tmp_path, capsys, verb):
    from structcolor.cli import main

    (damaged / "direct.exr").write_bytes(b"")
    args = {
        "brdf": ["brdf", str(damaged), "--wi", "60,180", "--wo", "30,180"],
        "slice": ["slice", str(damaged), "--wi", "60,180", "-o", str(tmp_path / "s.png")],
        "render": ["render", str(damaged), "-o", str(tmp_path / "r.png")],
    }[verb]
    if verb == "render":
        pytest.importorskip("bpy")
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "direct.exr" in err and "rebuild" in err
    assert not (tmp_path / "s.png").exists() and not (tmp_path / "r.png").exists()


def test_damaged_folder_names_the_options_it_was_built_with(damaged):
    """The rebuild line spells the options the manifest records (the generic "[SCAN] ... with the
    options it was built with" only when they do not validate)."""
    (damaged / "direct.exr").write_bytes(b"")
    with pytest.raises(UserError) as e:
        load_tables(damaged)
    msg = str(e.value)
    built = _manifest(damaged)["params"]
    want = cli_options(built)
    assert "--resolution" in want and " ".join(want) in msg and "with the options it was built with" not in msg
    m = _manifest(damaged)
    m["params"]["resolution"] = "many"
    (damaged / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(UserError) as e:
        load_tables(damaged)
    rebuild = str(e.value).split("rebuild it:", 1)[1]
    assert "with the options it was built with" in rebuild and "many" not in rebuild


def test_render_rebuilds_a_damaged_cache_entry(tmp_path, monkeypatch):
    """A damaged folder in the cache is rebuilt from its cache key (the source is known), not used."""
    pytest.importorskip("bpy")
    from structcolor.addon import render_cli

    from structcolor.precompute import synthetic

    monkeypatch.setattr(render_cli, "_default_params", lambda: TINY)
    monkeypatch.setattr(synthetic, "egg_sac_like", lambda: egg_sac_like(size_px=128, extent_m=6e-6))  # a small default scan
    cache = tmp_path / "cache"
    folder = render_cli.prepare_tables(None, None, str(cache))
    (folder / "alias.exr").write_bytes(b"junk")
    again = render_cli.prepare_tables(None, None, str(cache))
    assert again == folder and verify_tables(folder)


def test_cli_and_addon_name_a_cache_folder_alike(tmp_path, monkeypatch):
    """One table cache naming: the render CLI and the add-on put the same tables in a folder of the same name."""
    pytest.importorskip("bpy")
    from structcolor.addon import jobs, render_cli
    from structcolor.precompute import synthetic

    scan = egg_sac_like(size_px=128, extent_m=6e-6)
    monkeypatch.setattr(render_cli, "_default_params", lambda: TINY)
    monkeypatch.setattr(synthetic, "egg_sac_like", lambda: scan)
    monkeypatch.setattr(jobs, "cache_root", lambda: tmp_path / "addon")
    cli_folder = render_cli.prepare_tables(None, None, str(tmp_path / "cli"))
    addon_folder, key = jobs.table_location(scan, TINY, TINY.glossy_exponent)
    assert read_manifest(cli_folder)["cache_key"] == key
    assert cli_folder.name == addon_folder.name and cli_folder.parent == tmp_path / "cli"


def test_addon_rebuilds_a_damaged_cache_folder(tmp_path, monkeypatch):
    """The add-on's cache hit verifies the folder: a damaged one is rebuilt from the scan it knows."""
    pytest.importorskip("bpy")
    from structcolor.addon import jobs

    monkeypatch.setattr(jobs, "cache_root", lambda: tmp_path)
    hf = egg_sac_like(size_px=128, extent_m=6e-6)
    folder = jobs.build_sync(hf, TINY, 500.0)
    good = (folder / "direct.exr").read_bytes()
    (folder / "direct.exr").write_bytes(b"")
    assert jobs.build_sync(hf, TINY, 500.0) == folder
    assert (folder / "direct.exr").read_bytes() == good and verify_tables(folder)


def test_native_output_is_captured_into_the_error(tmp_path, capfd):
    """A damaged EXR whose hash was recorded (a foreign writer): OpenEXR's own lines stay off the terminal."""
    from structcolor.precompute.tables import read_exr

    src = tmp_path / "ok.exr"
    _write_exr(src, np.random.default_rng(0).random((64, 64, 3)))  # incompressible: the cut falls in the pixels
    b = src.read_bytes()
    (tmp_path / "cut.exr").write_bytes(b[: len(b) // 2])
    with pytest.raises(UserError) as err:
        read_exr(tmp_path / "cut.exr")
    out, errtext = capfd.readouterr()
    assert out == "" and errtext == ""
    assert "cut.exr" in str(err.value) and "\n" not in str(err.value)


def _leaves(obj, path=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(obj, list) and obj:
        for i, v in enumerate(obj):
            yield from _leaves(v, (*path, i))
    yield path


def test_every_manifest_entry_damaged_gives_one_line_or_works(source, tmp_path, capsys):
    """Each entry of the manifest (every leaf and every branch) replaced by null, text, a list or a
    negative number: loading gives the tables or one line naming the file, never a traceback; where it
    loads and the entry is one the BRDF reads from, ``brdf`` runs to finite numbers."""
    from structcolor.cli import main

    base = _manifest(source)
    d = tmp_path / "t"
    shutil.copytree(source, d)
    seen = {"loaded": 0, "refused": 0, "brdf": 0}
    for path in [p for p in _leaves(base) if p]:
        for bad in (None, "x", [], -1):
            m = json.loads(json.dumps(base))
            node = m
            for k in path[:-1]:
                node = node[k]
            node[path[-1]] = bad
            (d / "manifest.json").write_text(json.dumps(m))
            try:
                load_tables(d)
            except UserError as exc:
                msg = str(exc)
                assert "\n" not in msg and ("manifest.json:" in msg or ".exr:" in msg), (path, bad, msg)
                seen["refused"] += 1
                continue
            seen["loaded"] += 1
            if path[0] in ("shading", "grid", "normalisation", "direct", "files", "wavelengths_nm"):
                rc = main(["brdf", str(d), "--wi", "60,180", "--wo", "30,180", "--wavelengths", "380:780:100", "--json"])
                out, err = capsys.readouterr()
                assert rc == 0, (path, bad, err)
                assert np.all(np.isfinite(json.loads(out)["rgb_per_sr"]))
                seen["brdf"] += 1
    # both outcomes happen: the schema refuses every typed field; free-form notes (relative_peak) still load
    assert seen["refused"] > 400 and seen["loaded"] > 20 and seen["brdf"] > 5, seen
