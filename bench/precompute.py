"""Precompute cost against one ``scipy.fft.rfft2`` of the same array, same run.

Time and peak extra memory (tracemalloc: NumPy allocations) of the spectrum
pipeline and of the whole table build, for square scans of several sizes, each
as a ratio to one rfft2 of the same float64 array measured in the same run;
medians over repeats; machine and core count recorded.  Also the cache-hit
time.  Usage::

    .venv/bin/python bench/precompute.py [--sizes 512,1024,2048,3000] [--repeats 3] [--out bench/results]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import scipy.fft

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import _bootstrap  # noqa: E402

_bootstrap.load()
from structcolor.precompute.heightfield import make_heightfield  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.spectrum import compute_spectrum  # noqa: E402
from structcolor.precompute.tables import build_tables, cache_key, tables_up_to_date, write_tables  # noqa: E402


def machine() -> dict[str, object]:
    return {"machine": platform.machine(), "processor": platform.processor(), "cores": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__}


def measure(fn, repeats: int) -> tuple[float, float, float, float]:
    """Median and best wall seconds of ``fn()``, its median CPU seconds (all threads) and peak traced allocation (bytes).

    Timing runs without tracemalloc (it slows Python-level allocation many
    times over); the memory peak comes from one extra traced run.  On a
    shared machine the best time is the least disturbed one; CPU seconds
    count work, whatever the load (and add up threads).
    """
    fn()  # warm-up: imports, caches
    times, cpu = [], []
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return statistics.median(times), min(times), statistics.median(cpu), float(peak)


def scan(n: int) -> object:
    rng = np.random.default_rng(n)
    # A 230 nm grating with noise on a 40 nm grid: the pipeline's work does not depend on content.
    x = np.arange(n) * 40e-9
    h = 5e-9 * np.sin(2 * np.pi * x / 230e-9)[None, :] + 1e-9 * rng.standard_normal((n, n))
    return make_heightfield(h, (40e-9, 40e-9), source=f"bench {n}")


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser()
    p.add_argument("--sizes", default="512,1024,2048,3000,4096")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", default=str(ROOT / "bench" / "results"))
    args = p.parse_args(argv)
    params = BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9)
    rows = []
    for n in (int(s) for s in args.sizes.split(",")):
        hf = scan(n)
        a = hf.heights_m.copy()
        base_t, base_best, base_cpu, base_m = measure(lambda: scipy.fft.rfft2(a), args.repeats)
        spec_t, spec_best, spec_cpu, spec_m = measure(lambda: compute_spectrum(hf, params, 230e-9, 72e-9), args.repeats)
        tab_t, tab_best, tab_cpu, tab_m = measure(lambda: build_tables(hf, params), args.repeats)
        with tempfile.TemporaryDirectory() as d:
            write_tables(build_tables(hf, params), Path(d) / "t")
            # A cache hit hashes the scan afresh (replace() drops the memoised hash).
            hit_t, *_ = measure(lambda: tables_up_to_date(Path(d) / "t", cache_key(hf.replace().content_hash(), params)), args.repeats)
        row = {
            "size": n,
            "rfft2_s": base_t,
            "spectrum_s": spec_t,
            "tables_s": tab_t,
            "spectrum_time_ratio": spec_t / base_t,
            "tables_time_ratio": tab_t / base_t,
            "tables_time_ratio_best": tab_best / base_best,
            "rfft2_cpu_s": base_cpu,
            "tables_cpu_s": tab_cpu,
            "tables_cpu_ratio": tab_cpu / max(base_cpu, 1e-9),
            "spectrum_cpu_ratio": spec_cpu / max(base_cpu, 1e-9),
            "spectrum_peak_bytes": spec_m,
            "tables_peak_bytes": tab_m,
            "spectrum_memory_ratio_to_input": spec_m / a.nbytes,
            "tables_memory_ratio_to_input": tab_m / a.nbytes,
            "rfft2_peak_bytes": base_m,
            "cache_hit_s": hit_t,
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    result = {"machine": machine(), "repeats": args.repeats, "rows": rows}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "precompute.json").write_text(json.dumps(result, indent=2))
    plot(rows, out / "precompute_scaling.png")
    return result


def plot(rows: list[dict], path: Path) -> None:
    """Time and memory ratios against scan size."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["size"] for r in rows]
    fig, (a, b) = plt.subplots(1, 2, figsize=(8, 3.2))
    a.plot(n, [r["spectrum_time_ratio"] for r in rows], "o-", label="spectrum pipeline")
    a.plot(n, [r["tables_time_ratio"] for r in rows], "s-", label="all tables")
    a.axhline(8, color="grey", ls="--", lw=0.6)
    a.set_xlabel("scan side (pixels)")
    a.set_ylabel("time / one rfft2")
    a.set_yscale("log")
    a.legend(fontsize=7)
    b.plot(n, [r["spectrum_memory_ratio_to_input"] for r in rows], "o-", label="spectrum pipeline")
    b.plot(n, [r["tables_memory_ratio_to_input"] for r in rows], "s-", label="all tables")
    b.axhline(8, color="grey", ls="--", lw=0.6)
    b.set_xlabel("scan side (pixels)")
    b.set_ylabel("peak traced memory / input")
    b.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
