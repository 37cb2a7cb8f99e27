"""Issues 5 and 9: what the direct path's spectral sampling costs, rendered.

The direct path reads the spectral integral from one table L(s); its
reference mode (``--direct-spectral-step``) sums the spectrum in the shader at
a fixed Δλ instead, as the paper's pixel shader does.  This renders the
``bench/run.py`` scenes with the direct path at Δλ = 1 nm (reference), 3, 10
and 50 nm and with the table, and reports, against the 1 nm render, mean
CIEDE2000 and relative RMSE, and every time as a ratio to the
``principled-glossy`` baseline at the same samples in the same run.

The sum has no incoherent-scattering blur, so the tables here are built
without it (``scatter_blur=0``): the comparison is of the spectral
integration only.  Usage::

    .venv/bin/python bench/spectral_step.py            # bench/results/spectral_step.json
    .venv/bin/python bench/spectral_step.py --quick    # CI smoke run
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
import run as bench_run  # noqa: E402  (bpy-free set-up and the in-process renderer)

from structcolor.precompute.metrics import delta_e2000, relative_rmse  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like  # noqa: E402
from structcolor.precompute.tables import build_tables, write_tables  # noqa: E402


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser()
    p.add_argument("--quick", action="store_true", help="CI smoke run: tiny images, one scene")
    p.add_argument("--out", default=None, help="results folder (default bench/results, quick: bench/results/quick)")
    p.add_argument("--samples", type=int, default=16)
    p.add_argument("--repeats", type=int, default=None)
    args = p.parse_args(argv)
    quick = args.quick
    out = Path(args.out) if args.out else ROOT / "bench" / "results" / ("quick" if quick else "")
    out.mkdir(parents=True, exist_ok=True)
    repeats = args.repeats or (1 if quick else 3)
    res = "16x16" if quick else "160x120"
    steps = [10.0, 50.0] if quick else [3.0, 10.0, 50.0]
    spp = 2 if quick else args.samples
    work = Path(tempfile.mkdtemp(prefix="structcolor-bench-"))
    hf = egg_sac_like(size_px=384 if quick else 1536, extent_m=18e-6 if quick else 72e-6)
    tables = build_tables(hf, BuildParams(**bench_run.EGG, resolution=128 if quick else 512, scatter_blur=0.0))
    folder = write_tables(tables, work / "tables")
    flat = folder
    scenes = {k: v for k, v in bench_run.scenes(flat, work / "none.exr", quick).items() if "hdri" not in k}
    if not quick:
        scenes = {k: scenes[k] for k in ("patch_60_30", "tube")}
    render = bench_run.Renderer(work)

    def timed(sargs: list[str], extra: list[str], n: int) -> tuple[np.ndarray, float]:
        times, rgb = [], None
        for _ in range(n):
            rgb, info = render([*sargs, "--resolution", res, "--samples", str(spp), *extra])
            times.append(info["seconds"])
        return rgb, statistics.median(times)

    rows = []
    for name, sargs in scenes.items():
        _, base = timed(sargs, ["--material", "principled-glossy"], repeats)
        ref, ref_t = timed(sargs, ["--mode", "direct", "--direct-spectral-step", "1"], 1)
        configs = [("table L(s)", [])] + [(f"sum {s:g} nm", ["--direct-spectral-step", f"{s:g}"]) for s in steps]
        rows.append({"scene": name, "config": "sum 1 nm (reference)", "seconds": ref_t, "time_ratio": ref_t / base,
                     "mean_delta_e2000": 0.0, "relative_rmse": 0.0})
        for label, extra in configs:
            rgb, t = timed(sargs, ["--mode", "direct", *extra], repeats)
            rows.append({"scene": name, "config": label, "seconds": t, "time_ratio": t / base,
                         "mean_delta_e2000": float(np.mean(delta_e2000(ref, rgb))), "relative_rmse": relative_rmse(ref, rgb)})
            print(json.dumps(rows[-1]), flush=True)
        rows.append({"scene": name, "config": "principled-glossy", "seconds": base, "time_ratio": 1.0})
    result = {"machine": bench_run.machine(), "quick": quick, "resolution": res, "samples": spp, "repeats": repeats, "rows": rows}
    (out / "spectral_step.json").write_text(json.dumps(result, indent=2))
    shutil.rmtree(work, ignore_errors=True)
    return result


if __name__ == "__main__":
    main()
