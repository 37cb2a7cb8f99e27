"""Where one table build spends its time: cProfile of ``build_tables`` on bench/precompute.py's scan.

    .venv/bin/python bench/profile_build.py [--size 3000] [--top 25]

Prints one ``scipy.fft.rfft2`` of the same array (the baseline precompute.py
divides by) and the cumulative-time table of one build after a warm-up build.
cProfile adds overhead to Python-level calls; read the split, not the total.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

import scipy.fft

sys.path.insert(0, str(Path(__file__).resolve().parent))
from precompute import scan  # noqa: E402  (bench/precompute.py: sets up the package import)

from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.tables import build_tables  # noqa: E402


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--size", type=int, default=3000)
    p.add_argument("--top", type=int, default=25)
    args = p.parse_args(argv)
    hf = scan(args.size)
    params = BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9)
    build_tables(hf, params)  # warm-up: imports, colour tables
    a = hf.heights_m.copy()
    t0 = time.perf_counter()
    scipy.fft.rfft2(a)
    print(f"rfft2 of {args.size}²: {time.perf_counter() - t0:.3f} s")
    prof = cProfile.Profile()
    prof.runcall(build_tables, hf, params)
    pstats.Stats(prof).sort_stats("cumulative").print_stats(args.top)


if __name__ == "__main__":
    main()
