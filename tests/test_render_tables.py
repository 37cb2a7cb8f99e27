"""A render owns its tables until Cycles has read them: races with rebuilds and moves (20 tiny renders).

Cycles opens the table files by path while it renders, after they were verified.
Each race starts the real ``./structcolor render DIR`` (16 x 16 px, 1 spp, a sun)
and, while it runs, either rebuilds ``DIR`` in a loop (two renames per swap) or
moves ``DIR`` away.  Whatever the timing, a render that exits 0 has written the
image of the tables (pixel for pixel the undisturbed render's), and one that does
not has written nothing: never a magenta image with exit 0.
"""

from __future__ import annotations

import os
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("bpy")

ROOT = Path(__file__).resolve().parents[1]
CLI = str(ROOT / "structcolor")
#: Races of each kind (rebuild loop, folder moved).
RACES = 10


def _start(d: Path, out: Path, tmpdir: Path | None = None) -> subprocess.Popen:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", **({"TMPDIR": str(tmpdir)} if tmpdir else {}))
    return subprocess.Popen([CLI, "render", str(d), "-o", str(out), "--resolution", "16x16", "--samples", "1",
                             "--sun", "45,180,3", "--mode", "direct"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)


def _pixels(path: Path) -> np.ndarray:
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        ch = f.channels()
        return np.asarray((ch.get("RGBA") or ch["RGB"]).pixels, dtype=np.float64)[..., :3]


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A small table folder, its Tables in memory (to rewrite it) and the undisturbed render's pixels."""
    from structcolor.precompute.params import BuildParams
    from structcolor.precompute.synthetic import egg_sac_like
    from structcolor.precompute.tables import build_tables, write_tables

    root = tmp_path_factory.mktemp("races")
    d = root / "tables"
    tables = build_tables(egg_sac_like(size_px=128, extent_m=10e-6),
                          BuildParams(period_mean_m=230e-9, period_std_m=72e-9, resolution=32, direct_resolution=32))
    write_tables(tables, d)
    p = _start(d, root / "ref.exr")
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    ref = _pixels(root / "ref.exr")
    assert ref.mean() > 0 and ref[..., 1].mean() > 0.2 * ref[..., 0].mean()  # lit, and not magenta
    return root, d, tables, ref


def _judge(p: subprocess.Popen, out: Path, ref: np.ndarray) -> str:
    _, err = p.communicate(timeout=300)
    if p.returncode == 0:
        assert out.is_file(), err
        np.testing.assert_array_equal(_pixels(out), ref, err_msg=f"exit 0 with another image: {err[-500:]}")
        out.unlink()
        return "rendered"
    lines = [ln for ln in err.splitlines() if ln.startswith("structcolor")]
    assert p.returncode == 2 and "Traceback" not in err and len(lines) == 1, err
    assert not out.exists()
    return "refused"


def test_render_during_a_loop_of_rebuilds(scene):
    from structcolor.precompute.tables import write_tables

    root, d, tables, ref = scene
    stop = threading.Event()
    swaps = [0]

    def rebuild() -> None:
        while not stop.is_set():
            write_tables(tables, d)  # the same tables, swapped in by two renames each time
            swaps[0] += 1
            time.sleep(0.02)  # a loop, not a CPU hog that slows the renders it races

    t = threading.Thread(target=rebuild)
    t.start()
    try:
        outcomes = [_judge(_start(d, root / f"r{i}.exr"), root / f"r{i}.exr", ref) for i in range(RACES)]
    finally:
        stop.set()
        t.join()
    print(f"rebuild loop: {outcomes}, {swaps[0]} swaps")  # shown with -s
    assert swaps[0] > 10 * RACES  # the renders did run during rebuilds
    assert outcomes.count("rendered") >= RACES // 2, outcomes  # the lock makes them wait, not fail


def _wait_for_copy(tmpdir: Path, d: Path, p: subprocess.Popen, timeout_s: float = 120.0) -> bool:
    """Wait until the render's private copy of ``d`` is complete (its direct table at full size), or it ended."""
    size = (d / "direct.exr").stat().st_size
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s and p.poll() is None:
        if any(f.stat().st_size == size for f in tmpdir.glob("structcolor-tables-*/tables/direct.exr")):
            return True
        time.sleep(0.01)
    return False


def test_render_whose_folder_is_moved_after_it_started(scene, tmp_path):
    """Half the moves come at fixed times from the start (before or after the tables are read, as the machine's
    load has it), half just after the render has its copy, 0 … 0.8 s before Cycles reads the files."""
    root, d, _, ref = scene
    moved = root / "moved"
    early, late = [], []
    for i in range(RACES):
        out = root / f"m{i}.exr"
        tmpdir = tmp_path / f"tmp{i}"
        tmpdir.mkdir()
        p = _start(d, out, tmpdir)
        if i < RACES // 2:
            time.sleep(0.3 + 0.5 * i)
        else:
            assert _wait_for_copy(tmpdir, d, p), "the render made no private copy of the tables"
            time.sleep(0.2 * (i - RACES // 2))
        os.rename(d, moved)
        try:
            (early if i < RACES // 2 else late).append(_judge(p, out, ref))
        finally:
            os.rename(moved, d)
    print(f"moved folder: fixed times {early}, after the copy {late}")  # shown with -s
    assert late == ["rendered"] * len(late)  # the copy is the render's: a move after it changes nothing


@pytest.mark.parametrize("edit", ["s_max", "swapped", "r0"])
def test_render_of_a_damaged_manifest_is_one_line(scene, tmp_path, edit):
    """These rendered black (s_max 1e30), garbage (swapped files, hashes rewritten) or ended as exit 1 (r0 text)."""
    import hashlib
    import json
    import shutil

    _, src, _, _ = scene
    d = tmp_path / "tables"
    shutil.copytree(src, d)
    m = json.loads((d / "manifest.json").read_text())
    if edit == "s_max":
        m["direct"]["s_max"] = 1e30
    elif edit == "r0":
        m["shading"]["r0"] = "abc"
    else:
        m["files"]["alias"], m["files"]["direct"] = m["files"]["direct"], m["files"]["alias"]
        for name in m["files"].values():
            m["integrity"]["sha256"][name] = hashlib.sha256((d / name).read_bytes()).hexdigest()
            m["integrity"]["bytes"][name] = (d / name).stat().st_size
    (d / "manifest.json").write_text(json.dumps(m))
    p = _start(d, tmp_path / "r.exr")
    assert _judge(p, tmp_path / "r.exr", np.zeros(0)) == "refused"


def test_headless_render_exits_2_when_its_tables_went_away(scene, tmp_path, capsys):
    """The add-on's background render: tables moved after the render started are found missing after it."""
    import shutil

    import bpy

    from structcolor.addon import portable, resolver, scene_setup
    from structcolor.addon.material import apply_material

    _, src, _, _ = scene
    d = tmp_path / "tables"
    shutil.copytree(src, d)
    sc = scene_setup.new_scene()
    obj = scene_setup.add_mesh(sc, "plane")
    apply_material(obj, str(d))
    assert bpy.app.background and ("render_post", portable._render_post) in portable._HANDLERS
    resolver.check_render_after(sc)  # tables in place: nothing to say
    os.rename(d, tmp_path / "moved")
    with pytest.raises(SystemExit) as e:
        resolver.check_render_after(sc)
    assert e.value.code == 2 and "went away during the render" in capsys.readouterr().err
