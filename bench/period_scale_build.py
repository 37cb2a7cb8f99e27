"""Issue 17: what serving period scales up to c_max costs the table build (same run, best of 3).

    .venv/bin/python bench/period_scale_build.py [--repeats 3] [--out bench/results]

Per scan: build seconds, spectrum/alias texels per side and direct-table texels per side
for ``period_scale_max`` 1 (the tables before issue 17) and 2 (the default), and the ratio.
The spectrum grows only where the visible reach bounds its grid (a band beyond it).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import _bootstrap  # noqa: E402

_bootstrap.load()
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like, sinusoidal_grating  # noqa: E402
from structcolor.precompute.tables import build_tables  # noqa: E402

SCANS = {
    "egg-sac-like 1536² (230±72 nm, water)": (lambda: egg_sac_like(), dict(period_mean_m=230e-9, period_std_m=72e-9)),
    "grating 190 nm 512² (air: band at the reach)": (lambda: sinusoidal_grating(190e-9, 20e-9, size_px=512),
                                                      dict(period_mean_m=190e-9, period_std_m=10e-9, medium_ior=1.0)),
}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser()
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", default=str(ROOT / "bench" / "results"))
    args = p.parse_args(argv)
    rows = []
    for name, (make, kw) in SCANS.items():
        hf = make()
        row: dict[str, object] = {"scan": name}
        for cm in (1.0, 2.0):
            best, t = None, None
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                t = build_tables(hf, BuildParams(medium_ior=1.33, period_scale_max=cm, **kw))
                dt = time.perf_counter() - t0
                best = dt if best is None else min(best, dt)
            row[f"c_max={cm:g}"] = {"seconds": best, "spectrum_side": t.resolution, "direct_side": int(t.direct.shape[0]),
                                    "mbytes": (t.alias.nbytes + t.direct.nbytes + t.spectrum.nbytes / 2) / 1e6}
        row["seconds_ratio"] = row["c_max=2"]["seconds"] / row["c_max=1"]["seconds"]
        rows.append(row)
        print(json.dumps(row), flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "period_scale_build.json").write_text(json.dumps({"repeats": args.repeats, "rows": rows}, indent=1) + "\n")
    return {"rows": rows}


if __name__ == "__main__":
    main()
