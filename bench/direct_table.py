"""Issue 9: colour error of the direct-light table L(s) against the 1 nm spectral sum.

Over the BRDF-slice disk (view directions |wo_xy| < 0.99) for several
incidences, mean and 99th-percentile CIEDE2000 between the table path and the
spectral sum, for table resolutions 64..512 (without the lobe blur, which the
sum does not have).  Usage: ``.venv/bin/python bench/direct_table.py [--out bench/results]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import _bootstrap  # noqa: E402

_bootstrap.load()
from structcolor.precompute import brdf  # noqa: E402
from structcolor.precompute.metrics import delta_e2000  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like  # noqa: E402
from structcolor.precompute.tables import DIRECT_LAM_STEP_NM, build_direct_table, build_tables  # noqa: E402


def disk_directions(n: int = 96) -> np.ndarray:
    c = -1 + (np.arange(n) + 0.5) * 2 / n
    yy, xx = np.meshgrid(c, c, indexing="ij")
    m = xx**2 + yy**2 < 0.98
    return np.stack([xx[m], yy[m], np.sqrt(1 - xx[m] ** 2 - yy[m] ** 2)], axis=-1)


def table_error(tables, resolution: int, thetas=(30.0, 60.0, 80.0), lam_step_nm: float = DIRECT_LAM_STEP_NM) -> dict[str, float]:
    """ΔE2000 of the L(s) table (``resolution``², λ summed at ``lam_step_nm``) against the 1 nm spectral sum.

    Both without the scattering blur (which the table gets afterwards, per level): the question is the
    table's sampling of the spectral sum.
    """
    tables = tables.without_blur()
    lut = build_direct_table(tables.spectrum, tables.f_max_per_m, tables.psd_scale_m4[tables.units], tables.n1, resolution, lam_step_nm,
                             model=tables.model)
    wo = disk_directions()
    errs = []
    for th in thetas:
        wi = brdf.direction(th, 180.0)
        ref = brdf.integrate_rgb_diffraction(tables, wi, wo, np.arange(380.0, 781.0, 1.0))
        tab = brdf.direct_diffraction_rgb_per_sr(tables, wi, wo, lut)
        errs.append(delta_e2000(ref, tab))
    e = np.concatenate(errs)
    return {"resolution": resolution, "lam_step_nm": lam_step_nm, "mean_delta_e2000": float(e.mean()), "p99_delta_e2000": float(np.percentile(e, 99))}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser()
    p.add_argument("--out", default=str(ROOT / "bench" / "results"))
    p.add_argument("--resolutions", default="64,128,256,512")
    p.add_argument("--lam-steps", default="1,3,10,50", help="spectral steps (nm), 1 nm and the paper's, at resolution 256")
    args = p.parse_args(argv)
    tables = build_tables(egg_sac_like(), BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9))
    rows = []
    for r in (int(x) for x in args.resolutions.split(",")):
        t0 = time.perf_counter()
        row = table_error(tables, r)
        row["seconds"] = time.perf_counter() - t0
        rows.append(row)
        print(json.dumps(row), flush=True)
    for step in (float(x) for x in args.lam_steps.split(",") if x):
        t0 = time.perf_counter()
        row = table_error(tables, 256, lam_step_nm=step)
        row["seconds"] = time.perf_counter() - t0
        rows.append(row)
        print(json.dumps(row), flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "direct_table.json").write_text(json.dumps({"rows": rows}, indent=2))
    return {"rows": rows}


if __name__ == "__main__":
    main()
