"""Where first-order theory ends, and what the specular beam loses: structcolor against RCWA (grcwa).

Two measurements on 1-D sinusoidal gratings sampled as scans (the same
profiles and solver set-up as ``bench/rcwa.py``), air (n1 = 1) and water
(n1 = 1.33) over n2 = 1.56, TE/TM mean:

``validity``
    The first-order (Rayleigh–Rice) diffraction efficiency over RCWA's
    (all reflected orders but the specular) as the grating deepens, 10–100 nm,
    against the Rayleigh parameter of the band RMS σ the build reports,
    ``4π n1 σ cos θi / λ``: the largest value below which every case stays
    within 10 % is the threshold ``precompute.first_order`` flags a build at.

``specular``
    RCWA's zeroth-order drop ``1 − R0 / R_flat`` at 0–80° against the
    glossy's scatter loss (``brdf.specular_loss`` at specular, θi = θo) and
    the first-order reflected scatter ``efficiency / R_flat``.

Usage: ``.venv/bin/python bench/first_order.py [validity|specular]`` (both by
default; 6.5 CPU-minutes); writes ``results/first_order.json`` and prints
Markdown tables (bench/README.md holds them).
"""

from __future__ import annotations

import functools
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
import _bootstrap  # noqa: E402

_bootstrap.load()
from rcwa import N_GRID, N_ORDERS, N_SLICES, profile  # noqa: E402

from structcolor.precompute import brdf  # noqa: E402
from structcolor.precompute.first_order import rayleigh_parameter  # noqa: E402
from structcolor.precompute.heightfield import make_heightfield  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.tables import build_tables  # noqa: E402

N2 = 1.56
MEDIA = {"air": 1.0, "water": 1.33}


@functools.lru_cache(maxsize=None)
def rcwa_reflection(period_m: float, depth_m: float, theta_deg: float, lam_nm: float, n1: float, n2: float = N2) -> tuple[float, float]:
    """``(diffracted, zeroth)``: reflected power in all orders but the specular, and in the specular (TE/TM mean).

    A sinusoid ``(d/2) sin(2πx/T)`` as ``N_SLICES`` staircase layers; ``depth_m = 0`` is the flat interface.
    """
    import grcwa

    grcwa.set_backend("numpy")
    t_um, d_um, lam_um = period_m * 1e6, depth_m * 1e6, lam_nm * 1e-3
    x = (np.arange(N_GRID) + 0.5) / N_GRID * t_um
    h = profile("sinusoid", x * 1e-6, period_m, depth_m) * 1e6
    n_layers = N_SLICES if depth_m > 0 else 0
    diffracted, zeroth = [], []
    for p_amp, s_amp in ((0.0, 1.0), (1.0, 0.0)):  # TE, TM
        obj = grcwa.obj(N_ORDERS, [t_um, 0.0], [0.0, 0.05 * t_um], 1.0 / lam_um, np.radians(theta_deg), 0.0, verbose=0)
        obj.Add_LayerUniform(0.1, n1**2)
        for _ in range(n_layers):
            obj.Add_LayerGrid(d_um / n_layers, N_GRID, 1)
        obj.Add_LayerUniform(0.1, n2**2)
        obj.Init_Setup(Gmethod=0)
        obj.MakeExcitationPlanewave(p_amp, 0.0, s_amp, 0.0, order=0)
        if n_layers:
            z = [d_um / 2 - (k + 0.5) * d_um / n_layers for k in range(n_layers)]
            obj.GridLayer_geteps(np.concatenate([np.where(h > zk, n2**2, n1**2) for zk in z]))
        r, _t = obj.RT_Solve(normalize=1, byorder=1)
        g = np.asarray(obj.G)
        spec = (g[:, 0] == 0) & (g[:, 1] == 0)
        r = np.real(np.asarray(r))
        diffracted.append(float(np.sum(r[~spec])))
        zeroth.append(float(np.sum(r[spec])))
    return 0.5 * (diffracted[0] + diffracted[1]), 0.5 * (zeroth[0] + zeroth[1])


@functools.lru_cache(maxsize=None)
def grating_tables(period_m: float, depth_m: float, n1: float, layers_sigma_per_um: float = 0.0, n2: float = N2):
    """Tables of the sinusoid as a scan (64 periods, 16 px each), physical units, no coherence window or scattering blur."""
    n, px = 1024, period_m / 16
    _, x = np.meshgrid(np.arange(n) * px, np.arange(n) * px, indexing="ij")
    hf = make_heightfield(profile("sinusoid", x, period_m, depth_m), (px, px), format="synthetic", source=f"sinusoid T={period_m:g}")
    params = BuildParams(period_mean_m=period_m, period_std_m=0.1 * period_m, medium_ior=n1, material_ior=n2,
                         layers_sigma_per_um=layers_sigma_per_um, coherence_fwhm_m=float("inf"), scatter_blur=0.0, resolution=1024)
    return build_tables(hf, params, units="physical")


def first_order_exits(period_m: float, theta_deg: float, lam_nm: float, n1: float) -> list[float]:
    """sin θo of the orders m = ±1 that propagate (in the plane of incidence)."""
    s = [np.sin(np.radians(theta_deg)) + m * lam_nm * 1e-9 / (n1 * period_m) for m in (-1, 1)]
    return [float(v) for v in s if abs(v) < 1.0]


def validity_cases() -> list[tuple[str, float, float, float, float]]:
    """(medium, T nm, depth nm, θi, λ nm) whose first orders all leave at |sin θo| ≤ 0.9 (off grazing)."""
    grid = [("air", t, th, lam) for t, th, lam in itertools.product((300.0, 450.0, 600.0), (0.0, 30.0, 60.0), (400.0, 500.0, 600.0, 700.0))]
    grid += [("water", t, th, lam) for t, th, lam in itertools.product((190.0, 230.0), (45.0, 60.0, 75.0), (400.0, 450.0, 500.0))]
    out = []
    for medium, t, th, lam in grid:
        ex = first_order_exits(t * 1e-9, th, lam, MEDIA[medium])
        if ex and all(abs(s) <= 0.9 for s in ex):
            out.extend((medium, t, d, th, lam) for d in (10.0, 20.0, 30.0, 45.0, 60.0, 80.0, 100.0))
    return out


def validity_row(medium: str, t_nm: float, d_nm: float, theta: float, lam: float) -> dict:
    n1 = MEDIA[medium]
    ref, _ = rcwa_reflection(t_nm * 1e-9, d_nm * 1e-9, theta, lam, n1)
    tab = grating_tables(t_nm * 1e-9, d_nm * 1e-9, n1)
    rr = float(brdf.diffraction_efficiency(tab, brdf.direction(theta, 0.0), [lam])[0])
    sigma = float(tab.manifest["band"]["band_rms_m"])
    return {"medium": medium, "period_nm": t_nm, "depth_nm": d_nm, "theta_i_deg": theta, "lambda_nm": lam,
            "band_rms_nm": sigma * 1e9, "rayleigh": rayleigh_parameter(sigma, n1, lam),
            "rayleigh_cos_i": rayleigh_parameter(sigma, n1, lam, float(np.cos(np.radians(theta)))),
            "rcwa": ref, "rayleigh_rice": rr, "rr_over_rcwa": rr / ref}


def validity_summary(rows: list[dict], key: str = "rayleigh", tolerance: float = 0.10) -> dict:
    """The Rayleigh parameter (``key``) below which every case is within ``tolerance`` of RCWA, and the first beyond."""
    bad = [r[key] for r in rows if abs(r["rr_over_rcwa"] - 1.0) > tolerance]
    first_bad = min(bad) if bad else float("inf")
    good_below = max((r[key] for r in rows if r[key] < first_bad), default=0.0)
    beyond = [r for r in rows if r[key] > first_bad]
    return {"parameter": key, "cases": len(rows), "tolerance": tolerance, "largest_within": good_below, "smallest_outside": first_bad,
            "within_beyond_it": sum(abs(r["rr_over_rcwa"] - 1.0) <= tolerance for r in beyond), "cases_beyond_it": len(beyond)}


def specular_rows() -> list[dict]:
    """RCWA's zeroth-order drop and the model's loss at θ = 0–80° on four shallow gratings."""
    rows = []
    for medium, t_nm, d_nm, lam in (("air", 450.0, 30.0, 500.0), ("air", 600.0, 30.0, 450.0),
                                    ("water", 230.0, 30.0, 450.0), ("water", 450.0, 30.0, 550.0)):
        n1 = MEDIA[medium]
        tab = grating_tables(t_nm * 1e-9, d_nm * 1e-9, n1)
        sigma2 = brdf.scattered_variance_m2(tab, "physical")
        for theta in (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0):
            diff, r0 = rcwa_reflection(t_nm * 1e-9, d_nm * 1e-9, theta, lam, n1)
            _, flat = rcwa_reflection(t_nm * 1e-9, 0.0, theta, lam, n1)
            w = brdf.direction(theta, 0.0)
            wo = brdf.direction(theta, 180.0)
            keep = float(brdf.specular_loss(sigma2, w, wo, [lam], n1)[0])
            scat = float(brdf.diffraction_efficiency(tab, w, [lam])[0])
            rows.append({"medium": medium, "period_nm": t_nm, "depth_nm": d_nm, "lambda_nm": lam, "theta_deg": theta,
                         "rcwa_drop": 1.0 - r0 / flat, "model_loss": 1.0 - keep, "first_order_scatter": scat / flat,
                         "rcwa_scatter": diff / flat})
    return rows


def main(argv: list[str]) -> None:
    which = argv or ["validity", "specular"]
    t0 = time.perf_counter()
    path = ROOT / "bench" / "results" / "first_order.json"
    out = json.loads(path.read_text()) if path.exists() else {}
    if "validity" in which:
        rows = [validity_row(*c) for c in validity_cases()]
        summary = [validity_summary(rows, key) for key in ("rayleigh", "rayleigh_cos_i")]
        out["validity"] = {"summary": summary, "rows": rows}
        edges = [0.0, 0.1, 0.2, 0.3, 0.4, 0.44, 0.5, 0.6, 0.8, 1.0, 1.5, 3.0]
        print("| 4π n1 σ / λ | cases | RR / RCWA min | median | max | depths (nm) |")
        print("|---|---|---|---|---|---|")
        for lo, hi in zip(edges[:-1], edges[1:]):
            sel = [r for r in rows if lo <= r["rayleigh"] < hi]
            if sel:
                q = [r["rr_over_rcwa"] for r in sel]
                depths = sorted({int(r["depth_nm"]) for r in sel})
                print(f"| {lo:.2f}–{hi:.2f} | {len(q)} | {min(q):.3f} | {float(np.median(q)):.3f} | {max(q):.3f} | "
                      f"{depths[0]}–{depths[-1]} |")
        for s in summary:
            print(json.dumps(s))
    if "specular" in which:
        rows = specular_rows()
        out["specular"] = rows
        print("| medium | T nm | depth nm | λ nm | θ | RCWA zeroth-order drop | glossy loss | first-order reflected scatter / R | RCWA reflected scatter / R |")
        print("|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['medium']} | {r['period_nm']:.0f} | {r['depth_nm']:.0f} | {r['lambda_nm']:.0f} | {r['theta_deg']:.0f}° | "
                  f"{100 * r['rcwa_drop']:.2f} % | {100 * r['model_loss']:.2f} % | {100 * r['first_order_scatter']:.2f} % | "
                  f"{100 * r['rcwa_scatter']:.2f} % |")
    out["seconds"] = time.perf_counter() - t0
    path.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main(sys.argv[1:])
