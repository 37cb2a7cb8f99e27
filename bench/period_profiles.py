"""Detected period vs what each real scan's profile shows (issue 13's validation).

For every real file in ../shared/afm this reads the scan, runs
:func:`precompute.detect.detect_period`, and draws (one row per file) the
levelled image, the profile autocorrelation of the *unfiltered* levelled
heights along the detected wave vector (or, with no period or a ring answer,
the angle-averaged autocorrelation), with the detected period marked.  The
"profile side maximum" column is the first local maximum of that
autocorrelation after its first minimum: what the profile itself shows.

Run: ``.venv/bin/python bench/period_profiles.py`` -> ``bench/results/period_profiles.md``
and ``bench/results/period_profiles.png`` (look at the plot: the table is
only as good as the eye that checked it).
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import _bootstrap  # noqa: E402

_bootstrap.load()

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from structcolor.precompute.detect import detect_period, profile_autocorrelation, radial_autocorrelation  # noqa: E402
from structcolor.precompute.errors import UserError  # noqa: E402
from structcolor.precompute.heightfield import filled, level_plane  # noqa: E402
from structcolor.precompute.readers import read_scan  # noqa: E402

AFM = Path(os.environ.get("STRUCTCOLOR_AFM_DIR", ROOT.parent / "shared" / "afm"))
OUT = ROOT / "bench" / "results"


def first_side_max(lags: np.ndarray, acf: np.ndarray) -> float:
    """Lag of the first local maximum after the first local minimum (nan if none)."""
    d = np.diff(acf)
    mins = np.nonzero((d[:-1] < 0) & (d[1:] >= 0))[0]
    if not len(mins):
        return float("nan")
    j0 = mins[0] + 1
    maxs = np.nonzero((d[j0:-1] > 0) & (d[j0 + 1 :] <= 0))[0]
    return float(lags[j0 + maxs[0] + 1]) if len(maxs) else float("nan")


def main() -> int:
    files = [p for p in sorted(AFM.iterdir()) if p.name != "MANIFEST.md"]
    rows = []
    fig, axs = plt.subplots(len(files), 2, figsize=(10, 2.6 * len(files)))
    for ax, p in zip(axs, files):
        try:
            hf = read_scan(p)
        except UserError:
            hf = read_scan(p, pixel_size_m=10e-9)  # the unitless synthetic gwyfile test
        per = detect_period(hf)
        h = filled(level_plane(hf))
        h = h - h.mean()
        lo, hi = np.percentile(h, [1, 99])
        ax[0].imshow(h, cmap="gray", vmin=lo, vmax=hi, extent=[0, hf.size_m[1] * 1e6, hf.size_m[0] * 1e6, 0])
        ax[0].set_title(p.name[:44], fontsize=7)
        max_lag = 0.5 * min(hf.size_m)
        if per.kind == "grating":
            lags, acf = profile_autocorrelation(h, hf.pixel_size_m, per.orientation_deg, max_lag)
            what = f"profile at {per.orientation_deg:.0f} deg"
        else:
            lags, acf = radial_autocorrelation(h, hf.pixel_size_m, max_lag)
            what = "angle-averaged"
        side = first_side_max(lags, acf)
        ax[1].plot(lags * 1e9, acf, lw=1)
        ax[1].axhline(0, color="gray", lw=0.5)
        if per.found:
            ax[1].axvline(per.period_m * 1e9, color="r", lw=1, label=f"detected {per.period_m * 1e9:.0f} nm")
        if math.isfinite(side):
            ax[1].axvline(side * 1e9, color="g", ls="--", lw=1, label=f"ACF side max {side * 1e9:.0f} nm")
        ax[1].set_title(f"{what}: {per.kind}, confidence {per.confidence:.2f}", fontsize=7)
        ax[1].legend(fontsize=6)
        ax[1].set_xlabel("lag (nm)", fontsize=7)
        rows.append((p.name, hf.shape, hf.pixel_size_m[1], per, side, what))
    plt.tight_layout()
    OUT.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT / "period_profiles.png", dpi=50)
    lines = [
        "| file | px (nm) | detected period (nm) | px/period | orientation (°) | kind | confidence | autocorr. at period | ACF side max (nm), unfiltered | reason |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, shape, px, per, side, what in rows:
        pm = f"{per.period_m * 1e9:.0f}" if per.found else "null"
        ppx = f"{per.period_m / px:.1f}" if per.found else "-"
        ang = f"{per.orientation_deg:.0f}" if per.found else "-"
        sm = f"{side * 1e9:.0f} ({what})" if math.isfinite(side) else f"none ({what})"
        lines.append(f"| {name} | {px * 1e9:.2f} | {pm} | {ppx} | {ang} | {per.kind} | {per.confidence:.2f} | "
                     f"{per.autocorrelation:.2f} | {sm} | {per.reason.split(' (')[0]} |")
    (OUT / "period_profiles.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
