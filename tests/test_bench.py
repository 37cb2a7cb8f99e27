"""The benchmark code runs and writes its files (CI-sized; no timing asserts)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytest.importorskip("bpy")


@pytest.mark.slow
def test_bench_quick_writes_results(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "run.py"), "--quick", "--out", str(tmp_path)], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = list(csv.DictReader(open(tmp_path / "renders.csv")))
    assert rows and all(float(row["seconds"]) > 0 for row in rows)
    assert all(int(row["nan_count"]) == 0 for row in rows)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["machine"]["cores"] >= 1 and set(summary["pareto"]) == {row["scene"] for row in rows}
    assert (tmp_path / "error_vs_time.png").stat().st_size > 1000


def test_precompute_bench_quick(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "precompute.py"), "--sizes", "128", "--repeats", "1", "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    data = json.loads((tmp_path / "precompute.json").read_text())
    row = data["rows"][0]
    assert row["size"] == 128 and row["rfft2_s"] > 0 and row["tables_time_ratio"] > 0


def test_direct_table_bench_quick(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "direct_table.py"), "--resolutions", "64", "--lam-steps", "50", "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = json.loads((tmp_path / "direct_table.json").read_text())["rows"]
    assert rows[0]["resolution"] == 64 and rows[0]["mean_delta_e2000"] >= 0


def test_anchor_bench_quick(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "anchor.py"), "--resolution", "32x24", "--repeats", "1", "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = json.loads((tmp_path / "anchor.json").read_text())["rows"]
    assert {row["material"] for row in rows} == {"structcolor", "principled-glossy"}
    assert all(row["shading_evals_per_s"] > 0 for row in rows)


def test_spectral_step_bench_quick(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "spectral_step.py"), "--quick", "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = {(row["scene"], row["config"]): row for row in json.loads((tmp_path / "spectral_step.json").read_text())["rows"]}
    patch = {c: row for (s, c), row in rows.items() if s == "patch_60_30"}
    assert {"table L(s)", "sum 10 nm", "sum 50 nm", "principled-glossy"} <= set(patch)
    # A coarser fixed Δλ is further from the 1 nm sum: the reference mode converges.
    assert patch["sum 50 nm"]["mean_delta_e2000"] > patch["sum 10 nm"]["mean_delta_e2000"] >= 0.0


def test_lobe_cost_bench_variants_still_apply():
    """Each variant is a textual edit of the shipped shader: it must still find its text and compile."""
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "lobe_cost.py"), "--pairs", "1", "--samples", "2", "--resolution", "8"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = {}
    for line in r.stdout.splitlines():
        if line.startswith("{"):
            rows.update(json.loads(line))
    names = subprocess.run([sys.executable, "-c", "import json, lobe_cost; print(json.dumps(list(lobe_cost.VARIANTS)))"],
                           cwd=ROOT / "bench", capture_output=True, text=True, timeout=300)
    assert set(rows) == set(json.loads(names.stdout.splitlines()[-1])) >= {"shipped", "random-buckets", "unshared", "extra-read", "no-closures"}
    assert all(v["ratio"] > 0 and v["ratio_cpu"] > 0 and len(v["noise_rel"]) == 3 for v in rows.values())


def test_shader_cost_bench_rounds(tmp_path):
    """bench/shader_cost.py: the baseline in every round, per-round ratio ranges and the load average recorded."""
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "shader_cost.py"), "--rounds", "2", "--repeats", "1", "--samples", "2",
                        "--resolution", "8", "--only", "skip_unreachable", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads((tmp_path / "shader_cost.json").read_text())
    assert len(res["load_average_before"]) == 3 and len(res["load_average_after"]) == 3
    rows = res["skip_unreachable"]
    assert set(rows) == {"principled-glossy", "SkipUnreachable=1", "SkipUnreachable=0"}
    for name in ("SkipUnreachable=1", "SkipUnreachable=0"):
        lo, hi = rows[name]["x_range"]
        assert 0 < lo <= rows[name]["x_principled"] <= hi
        assert rows[name]["x_principled_cpu"] > 0


def test_lobe_noise_bench_quick(tmp_path):
    """bench/lobe_noise.py: noise per variant over seeds, with its standard error (seeds differ: not zero)."""
    out = tmp_path / "noise.json"
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "lobe_noise.py"), "--seeds", "2", "--samples", "4",
                        "--resolution", "8", "--variants", "shipped", "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    row = json.loads(out.read_text())["shipped"]
    assert all(x > 0 for x in row["noise_rel"]) and all(x > 0 for x in row["noise_rel_sem"])


def test_small_weights_bench_quick(tmp_path):
    """bench/small_weights.py: per-seed ratios to the reference and their mean ± SE over seeds."""
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "small_weights.py"), "--seeds", "2", "--samples", "4",
                        "--resolution", "8", "--tables", str(tmp_path / "egg"), "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    (run,) = json.loads((tmp_path / "small_weights.json").read_text())
    assert len(run["ratio_per_seed"]) == 2 and all(x >= 0 for row in run["ratio_per_seed"] for x in row)
    assert min(run["reference_rgb"]) > 0 and len(run["ratio_se"]) == 3


def test_period_scale_cost_bench_quick(tmp_path):
    """Issue 17: linked Period Scale / Orientation vs constant; writes rows, ratios and the figure."""
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "period_scale_cost.py"), "--quick", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = json.loads((tmp_path / "period_scale_cost.json").read_text())["rows"]
    assert {row["mode"] for row in rows} == {"lobes", "direct"}
    assert all(row["seconds"] > 0 and row["nan_count"] == 0 for row in rows)
    assert (tmp_path / "period_scale_cost.png").stat().st_size > 1000


def test_table_io_bench_quick(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "table_io.py"), "--resolutions", "64", "--repeats", "1", "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    row = json.loads((tmp_path / "table_io.json").read_text())["rows"][0]
    assert row["resolution"] == 64 and row["write_ratio"] > 0 and row["load_ratio"] > 0 and row["cache_hit_s"] > 0
