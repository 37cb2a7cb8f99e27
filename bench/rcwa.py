"""The diffraction efficiency of shallow gratings: structcolor's ``efficiency`` against RCWA (grcwa).

Rigorous coupled-wave analysis (``grcwa``, an independent solver) of 1-D
dielectric gratings in the paper's regime: sinusoidal and lamellar profiles,
period T = 190–230 nm, depth 10–30 nm, material n2 = 1.56 under water
n1 = 1.33, light incident at 45–85° in the plane across the grooves (the
first order goes back toward the light: back-scatter), TE/TM mean.  RCWA's
diffracted fraction (all reflected orders but the specular) is compared with
``brdf.diffraction_efficiency`` of tables built from the same profile
sampled as a scan (physical units, ideal-grating spectrum: no layer blur,
no coherence window, no scattering blur) for both diffraction models.

Usage: ``.venv/bin/python bench/rcwa.py`` (≈ 1 min on 2 cores); writes
``results/rcwa.json`` and prints a Markdown table.  ``tests/test_rcwa.py``
runs a few of these cases.

``--defaults`` measures what a user gets instead: sinusoids built with the
default options of ``structcolor build`` (only the period given: layer blur,
coherence window, scattering blur and resolution as shipped), the same with
``--layers-sigma 0`` (an ideal grating has one layer) and the ideal-grating build, in water (T 190–230 nm, θi 45–88°) and in air
(T 300–600 nm, θi 0–80°), every first order that propagates up to
|sin θo| = 0.97 and some that do not (RCWA gives them nothing); writes
``results/rcwa_defaults.json`` (≈ 10 min on 2 cores).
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
import _bootstrap  # noqa: E402

_bootstrap.load()
from structcolor.precompute import brdf  # noqa: E402
from structcolor.precompute.heightfield import make_heightfield  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.tables import build_tables  # noqa: E402

N1, N2 = 1.33, 1.56
AIR = 1.0
#: RCWA truncation (Fourier orders) and staircase slices of a sinusoidal profile (DESIGN.md §1 used 31 / 16).
N_ORDERS, N_SLICES, N_GRID = 31, 16, 512


def profile(kind: str, x: np.ndarray, period_m: float, depth_m: float) -> np.ndarray:
    """Height (m) about the mean: ``sinusoid`` (d/2) sin(2πx/T) or a 50 % ``lamellar`` square wave ±d/2."""
    phase = 2 * np.pi * x / period_m
    if kind == "sinusoid":
        return 0.5 * depth_m * np.sin(phase)
    if kind == "lamellar":
        return np.where(np.sin(phase) >= 0, 0.5 * depth_m, -0.5 * depth_m)
    raise ValueError(f"profile: '{kind}' is not sinusoid or lamellar")


def rcwa_diffracted_fraction(kind: str, period_m: float, depth_m: float, theta_deg: float, lam_nm: float,
                             n1: float = N1) -> float:
    """Reflected power in all orders but the specular (TE/TM mean), per unit incident power: grcwa (medium ``n1``)."""
    import grcwa

    grcwa.set_backend("numpy")
    t_um, d_um, lam_um = period_m * 1e6, depth_m * 1e6, lam_nm * 1e-3
    x = (np.arange(N_GRID) + 0.5) / N_GRID * t_um
    h = profile(kind, x * 1e-6, period_m, depth_m) * 1e6
    slices = [(0.0, 1)] if kind == "lamellar" else [(d_um / 2 - (k + 0.5) * d_um / N_SLICES, k) for k in range(N_SLICES)]
    n_layers = 1 if kind == "lamellar" else N_SLICES
    out = []
    for pol in ("te", "tm"):
        # A 1-D grating in a 2-D lattice: the second period is short, so its orders are far evanescent.
        obj = grcwa.obj(N_ORDERS, [t_um, 0.0], [0.0, 0.05 * t_um], 1.0 / lam_um, np.radians(theta_deg), 0.0, verbose=0)
        obj.Add_LayerUniform(0.1, n1**2)
        for _ in range(n_layers):
            obj.Add_LayerGrid(d_um / n_layers, N_GRID, 1)
        obj.Add_LayerUniform(0.1, N2**2)
        obj.Init_Setup(Gmethod=0)
        p_amp, s_amp = (0.0, 1.0) if pol == "te" else (1.0, 0.0)
        obj.MakeExcitationPlanewave(p_amp, 0.0, s_amp, 0.0, order=0)
        eps = []
        for z, _k in slices:
            solid = h > z if kind != "lamellar" else h > 0
            eps.append(np.where(solid, N2**2, n1**2).reshape(N_GRID, 1))
        obj.GridLayer_geteps(np.concatenate([e.ravel() for e in eps]))
        r, _t = obj.RT_Solve(normalize=1, byorder=1)
        g = np.asarray(obj.G)
        specular = (g[:, 0] == 0) & (g[:, 1] == 0)
        out.append(float(np.real(np.sum(np.asarray(r)[~specular]))))
    return 0.5 * (out[0] + out[1])


@functools.lru_cache(maxsize=None)
def grating_tables(kind: str, period_m: float, depth_m: float, n1: float = N1, build: str = "ideal"):
    """Tables of the profile as a scan (64 periods, 16 px each) in physical units.

    ``build="ideal"``: the ideal-grating spectrum (no layer blur, no coherence
    window, no scattering blur, 1024² texels); ``"default"``: what
    ``structcolor build SCAN --period-mean T --medium n1`` builds (every other
    option as shipped); ``"no-layers"``: the default with ``--layers-sigma 0``
    (an ideal grating has one layer).
    """
    n, px = 1024, period_m / 16
    y, x = np.meshgrid(np.arange(n) * px, np.arange(n) * px, indexing="ij")
    hf = make_heightfield(profile(kind, x, period_m, depth_m), (px, px), format="synthetic", source=f"{kind} T={period_m:g}")
    if build == "ideal":
        params = BuildParams(period_mean_m=period_m, period_std_m=0.1 * period_m, medium_ior=n1, material_ior=N2,
                             layers_sigma_per_um=0.0, coherence_fwhm_m=float("inf"), scatter_blur=0.0, resolution=1024)
    elif build == "default":
        params = BuildParams(period_mean_m=period_m, medium_ior=n1, material_ior=N2)
    elif build == "no-layers":
        params = BuildParams(period_mean_m=period_m, medium_ior=n1, material_ior=N2, layers_sigma_per_um=0.0)
    else:
        raise ValueError(f"build: '{build}' is not ideal, default or no-layers")
    return build_tables(hf, params, units="physical")


def structcolor_fraction(kind: str, period_m: float, depth_m: float, theta_deg: float, lam_nm: float, model: str,
                         n1: float = N1, build: str = "ideal") -> float:
    t = grating_tables(kind, period_m, depth_m, n1, build).with_model(model)
    return float(brdf.diffraction_efficiency(t, brdf.direction(theta_deg, 0.0), [lam_nm])[0])


def first_order_sin(theta_deg: float, lam_nm: float, period_nm: float, n1: float) -> float:
    """sin θo of the order m = −1 in the plane of incidence (the grating equation): > 1 in size is evanescent."""
    return float(np.sin(np.radians(theta_deg)) - lam_nm / (n1 * period_nm))


#: The user's default build against RCWA: (medium, n1, T nm, θi) × depth × λ, sinusoids.
DEFAULT_SETS = [("water", N1, t, th) for t in (190.0, 230.0) for th in (45.0, 60.0, 75.0, 88.0)] + \
               [("air", AIR, t, th) for t in (300.0, 450.0, 600.0) for th in (0.0, 30.0, 60.0, 80.0)]
DEFAULT_DEPTHS_NM = (10.0, 30.0)
DEFAULT_LAMBDAS_NM = (400.0, 450.0, 500.0, 550.0, 600.0, 650.0, 700.0)


def default_cases() -> list[tuple]:
    """Cases whose order −1 propagates with |sin θo| ≤ 0.97, plus per set the first λ past the horizon."""
    out = []
    for medium, n1, t_nm, theta in DEFAULT_SETS:
        for d_nm in DEFAULT_DEPTHS_NM:
            past = False
            for lam in DEFAULT_LAMBDAS_NM:
                so = first_order_sin(theta, lam, t_nm, n1)
                # order +1 must not propagate either, or RCWA's non-specular power is two orders
                plus = abs(np.sin(np.radians(theta)) + lam / (n1 * t_nm)) < 1.0
                if plus:
                    continue
                if abs(so) <= 0.97:
                    out.append((medium, n1, t_nm, d_nm, theta, lam))
                elif abs(so) > 1.0 and not past:
                    out.append((medium, n1, t_nm, d_nm, theta, lam))
                    past = True
    return out


def run_defaults(cases: list[tuple] | None = None) -> list[dict]:
    """Default and ideal builds against RCWA on :func:`default_cases`."""
    rows = []
    for medium, n1, t_nm, d_nm, theta, lam in (default_cases() if cases is None else cases):
        ref = rcwa_diffracted_fraction("sinusoid", t_nm * 1e-9, d_nm * 1e-9, theta, lam, n1)
        ideal = structcolor_fraction("sinusoid", t_nm * 1e-9, d_nm * 1e-9, theta, lam, "rayleigh-rice", n1, "ideal")
        one = structcolor_fraction("sinusoid", t_nm * 1e-9, d_nm * 1e-9, theta, lam, "rayleigh-rice", n1, "no-layers")
        dflt = structcolor_fraction("sinusoid", t_nm * 1e-9, d_nm * 1e-9, theta, lam, "rayleigh-rice", n1, "default")
        so = first_order_sin(theta, lam, t_nm, n1)
        rows.append({"medium": medium, "n1": n1, "period_nm": t_nm, "depth_nm": d_nm, "theta_i_deg": theta,
                     "lambda_nm": lam, "sin_theta_o": so, "propagating": abs(so) < 1.0, "rcwa": ref,
                     "ideal": ideal, "no_layers": one, "default": dflt,
                     "ideal_over_rcwa": ideal / ref if abs(so) < 1.0 else None,
                     "no_layers_over_rcwa": one / ref if abs(so) < 1.0 else None,
                     "default_over_rcwa": dflt / ref if abs(so) < 1.0 else None})
    return rows


def main_defaults() -> None:
    t0 = time.perf_counter()
    rows = run_defaults()
    prop = [r for r in rows if r["propagating"]]
    evan = [r for r in rows if not r["propagating"]]

    def span(key: str, sel: list[dict]) -> list[float]:
        v = np.array([r[key] for r in sel])
        return [float(v.min()), float(np.median(v)), float(v.max())] if v.size else []

    within = sum(abs(r["default_over_rcwa"] - 1.0) <= 0.10 for r in prop)
    within_one = sum(abs(r["no_layers_over_rcwa"] - 1.0) <= 0.10 for r in prop)
    summary = {"cases": len(rows), "propagating": len(prop), "default_within_10pct": within,
               "no_layers_within_10pct": within_one,
               "default_over_rcwa": span("default_over_rcwa", prop), "ideal_over_rcwa": span("ideal_over_rcwa", prop),
               "no_layers_over_rcwa": span("no_layers_over_rcwa", prop),
               "evanescent_rcwa_max": max((r["rcwa"] for r in evan), default=0.0),
               "evanescent_default_max": max((r["default"] for r in evan), default=0.0),
               "evanescent_no_layers_max": max((r["no_layers"] for r in evan), default=0.0),
               "seconds": time.perf_counter() - t0}
    (ROOT / "bench" / "results" / "rcwa_defaults.json").write_text(json.dumps({"summary": summary, "rows": rows}, indent=2))
    print("| medium | T nm | depth nm | θi | λ nm | sin θo | RCWA | ideal/RCWA | no layers/RCWA | default/RCWA |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ratio = (lambda k: f"{r[k]:.3f}" if r[k] is not None else "—")
        print(f"| {r['medium']} | {r['period_nm']:.0f} | {r['depth_nm']:.0f} | {r['theta_i_deg']:.0f}° | {r['lambda_nm']:.0f} | "
              f"{r['sin_theta_o']:+.3f} | {r['rcwa']:.2e} | {ratio('ideal_over_rcwa')} | {ratio('no_layers_over_rcwa')} | "
              f"{ratio('default_over_rcwa')} |")
    print(json.dumps(summary))


#: Cases: (profile, T nm, depth nm, θi, λ nm) with the first order propagating in back-scatter.
CASES = [
    c for c in itertools.product(("sinusoid", "lamellar"), (190.0, 230.0), (10.0, 20.0, 30.0), (45.0, 60.0, 75.0, 85.0), (420.0, 480.0))
    # first order m = −1 propagates: |sin θi − λ/(n1 T)| < 1, keep it clear of grazing exit
    if abs(np.sin(np.radians(c[3])) - c[4] / (N1 * c[1])) < 0.95
]


def run(cases=CASES) -> list[dict]:
    rows = []
    for kind, t_nm, d_nm, theta, lam in cases:
        ref = rcwa_diffracted_fraction(kind, t_nm * 1e-9, d_nm * 1e-9, theta, lam)
        rr = structcolor_fraction(kind, t_nm * 1e-9, d_nm * 1e-9, theta, lam, "rayleigh-rice")
        kh = structcolor_fraction(kind, t_nm * 1e-9, d_nm * 1e-9, theta, lam, "paper")
        rows.append({"profile": kind, "period_nm": t_nm, "depth_nm": d_nm, "theta_i_deg": theta, "lambda_nm": lam,
                     "sin_theta_o": float(np.sin(np.radians(theta)) - lam / (N1 * t_nm)),
                     "rcwa": ref, "rayleigh_rice": rr, "paper": kh, "rr_over_rcwa": rr / ref, "paper_over_rcwa": kh / ref})
    return rows


def main() -> None:
    t0 = time.perf_counter()
    rows = run()
    rr = np.array([r["rr_over_rcwa"] for r in rows])
    kh = np.array([r["paper_over_rcwa"] for r in rows])
    summary = {"cases": len(rows), "rr_over_rcwa": [float(rr.min()), float(np.median(rr)), float(rr.max())],
               "paper_over_rcwa": [float(kh.min()), float(np.median(kh)), float(kh.max())], "seconds": time.perf_counter() - t0}
    (ROOT / "bench" / "results" / "rcwa.json").write_text(json.dumps({"summary": summary, "rows": rows}, indent=2))
    print("| profile | T nm | depth nm | θi | λ nm | sin θo | RCWA | RR/RCWA | paper/RCWA |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['profile']} | {r['period_nm']:.0f} | {r['depth_nm']:.0f} | {r['theta_i_deg']:.0f}° | {r['lambda_nm']:.0f} | "
              f"{r['sin_theta_o']:+.2f} | {r['rcwa']:.2e} | {r['rr_over_rcwa']:.3f} | {r['paper_over_rcwa']:.2f} |")
    print(json.dumps(summary))


if __name__ == "__main__":
    if "--defaults" in sys.argv[1:]:
        main_defaults()
    else:
        main()
