"""Cost of crash-safe writing and of verifying a table folder, as ratios to plain EXR I/O in the same run.

* write: :func:`write_tables` (lock, recovery scan, fsyncs, SHA-256, two
  renames) against writing the same four EXRs into a folder with
  ``_write_exr`` alone;
* load: :func:`load_tables` (manifest schema, size + SHA-256 per file, channel,
  shape, finiteness and sign) against reading the four EXRs with OpenEXR;
* cache hit: :func:`tables_up_to_date` (what every build/render/add-on hit costs).

Medians over repeats; machine recorded.  Usage::

    .venv/bin/python bench/table_io.py [--resolutions 256,512,1024] [--repeats 5] [--out bench/results]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import _bootstrap  # noqa: E402

_bootstrap.load()
from structcolor.precompute.colour_tables import rgb_weights  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like  # noqa: E402
from structcolor.precompute.tables import (  # noqa: E402
    _write_exr,
    build_tables,
    load_tables,
    read_exr,
    tables_up_to_date,
    write_tables,
)


def median_s(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser()
    p.add_argument("--resolutions", default="256,512,1024")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--out", default=str(ROOT / "bench" / "results"))
    args = p.parse_args(argv)
    hf = egg_sac_like(size_px=512, extent_m=24e-6)
    rows = []
    work = Path(tempfile.mkdtemp(prefix="structcolor-bench-io-"))
    try:
        for res in (int(r) for r in args.resolutions.split(",")):
            t = build_tables(hf, BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9, resolution=res))
            arrays = {"spectrum.exr": t.spectrum, "alias.exr": t.alias, "rgb_weights.exr": rgb_weights()[None], "direct.exr": t.direct}

            def plain_write() -> None:
                d = work / f"plain{res}"
                shutil.rmtree(d, ignore_errors=True)
                d.mkdir()
                for name, a in arrays.items():
                    _write_exr(d / name, a)

            folder = work / f"safe{res}"
            plain_w = median_s(plain_write, args.repeats)
            safe_w = median_s(lambda: write_tables(t, folder), args.repeats)
            plain_r = median_s(lambda: [read_exr(folder / n) for n in arrays], args.repeats)
            safe_r = median_s(lambda: load_tables(folder), args.repeats)
            key = t.manifest["cache_key"]
            hit = median_s(lambda: tables_up_to_date(folder, key), args.repeats)
            row = {
                "resolution": res,
                "folder_bytes": sum(f.stat().st_size for f in folder.iterdir()),
                "plain_write_s": plain_w,
                "write_tables_s": safe_w,
                "write_ratio": safe_w / plain_w,
                "plain_read_s": plain_r,
                "load_tables_s": safe_r,
                "load_ratio": safe_r / plain_r,
                "cache_hit_s": hit,
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    result = {
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cores": os.cpu_count()},
        "repeats": args.repeats,
        "rows": rows,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "table_io.json").write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
