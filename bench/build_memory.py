"""Peak memory of a table build against ``limits.estimate_build_bytes``.

For each (scan size, table resolution) a fresh process builds the tables of a
synthetic grating and reports its resident peak (``VmHWM``) and address-space
growth (``VmPeak`` minus the size before the build), next to the estimate the
build checks against the machine's memory.  The estimate must stay above both.

Usage::

    .venv/bin/python bench/build_memory.py [--cases 1024x512 3000x512 256x2048]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHILD = """
import json, sys
sys.path.insert(0, {root!r}); import _bootstrap; _bootstrap.load()
import numpy as np
from structcolor.precompute.heightfield import make_heightfield
from structcolor.precompute.limits import estimate_build_bytes
from structcolor.precompute.params import BuildParams
from structcolor.precompute.tables import build_tables
def status(key):
    return next(int(l.split()[1]) * 1024 for l in open('/proc/self/status') if l.startswith(key))
n, res = {n}, {res}
x = np.arange(n) * 10e-9
hf = make_heightfield(np.tile(20e-9 * np.sin(2 * np.pi * x / 230e-9), (n, 1)), 10e-9)
rss0, vm0 = int(open('/proc/self/statm').read().split()[1]) * 4096, status('VmSize:')
build_tables(hf, BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9, resolution=res))
print(json.dumps({{"scan": n, "resolution": res, "rss_growth_mib": (status('VmHWM:') - rss0) / 2**20,
                  "address_space_growth_mib": (status('VmPeak:') - vm0) / 2**20,
                  "estimate_mib": estimate_build_bytes((n, n), res, 256) / 2**20}}))
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", nargs="+", default=["1024x512", "3000x512", "256x2048"], help="SCANxRESOLUTION")
    a = ap.parse_args(argv)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    rows = []
    for case in a.cases:
        n, res = (int(v) for v in case.split("x"))
        r = subprocess.run([sys.executable, "-c", _CHILD.format(root=str(ROOT), n=n, res=res)],
                           capture_output=True, text=True, env=env, check=True)
        rows.append(json.loads(r.stdout))
        row = rows[-1]
        ok = row["estimate_mib"] > max(row["rss_growth_mib"], row["address_space_growth_mib"])
        print(f"{n}² scan, {res}² tables: resident +{row['rss_growth_mib']:.0f} MiB, address space "
              f"+{row['address_space_growth_mib']:.0f} MiB, estimate {row['estimate_mib']:.0f} MiB "
              f"({'above both' if ok else 'BELOW'})")
    return 0 if all(r["estimate_mib"] > max(r["rss_growth_mib"], r["address_space_growth_mib"]) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
