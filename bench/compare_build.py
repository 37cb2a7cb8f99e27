"""Tables built by this tree against those of another git revision: what a speed change moved.

    .venv/bin/python bench/compare_build.py [--rev 06efb1c] [--sizes 3000,700]

Builds the tables of bench/precompute.py's scan (and of real AFM files, at
their own size) with this tree and with ``--rev`` (exported by ``git archive``
into a temporary folder and run there in a child process), then prints, per
table, the largest difference relative to the table's peak, the largest
relative difference over texels above 1e-3 of the peak, whether the same
texels are zero, and the spectrum's total power.  The alias table is compared
by what it samples (each texel's outcome probability): its pairing may change
with the last bit of a weight and still sample the same distribution.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: Run in the tree under test: build and dump each case's tables to an .npz.
CHILD = r"""
import sys
from pathlib import Path
sys.path.insert(0, sys.argv[1]); sys.path.insert(0, sys.argv[1] + "/bench")
from precompute import scan  # bench/precompute.py (sets up the package import)
import numpy as np
from structcolor.precompute.params import BuildParams
from structcolor.precompute.tables import build_tables
cases = []
for n in sys.argv[3].split(","):
    cases.append((f"bench scan {n}²", scan(int(n)), BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9)))
from structcolor.precompute.readers import read_scan
for f in sys.argv[4].split(",") if sys.argv[4] else []:
    for medium in (1.0, 1.33):
        cases.append((f"{Path(f).name} n1={medium}", read_scan(f), BuildParams(medium_ior=medium)))
out = {}
for i, (name, hf, params) in enumerate(cases):
    t = build_tables(hf, params)
    out[f"{i}:spectrum"], out[f"{i}:alias"], out[f"{i}:direct"] = t.spectrum, t.alias, t.direct
    out[f"{i}:name"] = np.array(name)
np.savez(sys.argv[2], **out)
"""


def build(tree: Path, dump: Path, sizes: str, files: str) -> dict[str, np.ndarray]:
    subprocess.run([str(ROOT / ".venv" / "bin" / "python"), "-c", CHILD, str(tree), str(dump), sizes, files], check=True)
    with np.load(dump) as z:
        return {k: z[k] for k in z.files}


def outcome_probability(alias: np.ndarray) -> np.ndarray:
    """Probability that the alias table returns each texel (keep its own share, plus what others alias to it)."""
    thr, idx = alias[..., 0].ravel().astype(np.float64), alias[..., 1].ravel().astype(np.int64)
    p = thr + np.bincount(idx, weights=1.0 - thr, minlength=thr.size)
    return (p / thr.size).reshape(alias.shape[:-1])


def main(argv: list[str] | None = None) -> list[dict]:
    p = argparse.ArgumentParser()
    p.add_argument("--rev", default="06efb1c", help="git revision to compare with (default: main before the speed work)")
    p.add_argument("--sizes", default="3000,700")
    p.add_argument("--files", default="/work/shared/afm/SciFiDatasets__GwiddionReader_bipm.gwy",
                   help="comma-separated real scans, built in air and in water (empty: none)")
    args = p.parse_args(argv)
    files = ",".join(f for f in args.files.split(",") if f and Path(f).is_file())
    rows = []
    with tempfile.TemporaryDirectory() as d:
        old_tree = Path(d) / "old"
        old_tree.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.rev], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(old_tree)], input=archive, check=True)
        old = build(old_tree, Path(d) / "old.npz", args.sizes, files)
        new = build(ROOT, Path(d) / "new.npz", args.sizes, files)
    for key in sorted(k for k in new if k.endswith(":name")):
        i = key.split(":")[0]
        row: dict[str, object] = {"case": str(new[key])}
        for role in ("spectrum", "alias", "direct"):
            a, b = old[f"{i}:{role}"].astype(np.float64), new[f"{i}:{role}"].astype(np.float64)
            if role == "alias":
                a, b = outcome_probability(a), outcome_probability(b)
            peak = float(np.abs(a).max(initial=0.0)) or 1.0
            big = np.abs(a) > 1e-3 * peak
            row[role] = {
                "max_rel_to_peak": float(np.abs(a - b).max(initial=0.0) / peak),
                "max_rel_above_1e-3_peak": float((np.abs(a - b)[big] / np.abs(a[big])).max(initial=0.0)),
                "same_zeros": bool(np.array_equal(a == 0, b == 0)),
            }
        row["spectrum_sum_rel"] = float(abs(old[f"{i}:spectrum"].sum() - new[f"{i}:spectrum"].sum()) / max(old[f"{i}:spectrum"].sum(), 1e-300))
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


if __name__ == "__main__":
    main()
