"""What accuracy costs in time: render quality against render time, per knob, with a Pareto front.

Scenes (all from the embedded egg-sac-like scan, relative units):

* ``patch``  — the flat patch under a sun at three (ωi, ωo) pairs;
* ``tube``   — the egg-sac-like tube in water with a point light at the camera (the paper's Fig. 9 setup);
* ``sphere`` — a sphere under an HDRI (a synthetic sky written here), path-traced lobes only.

Reference: the same scene converged (many samples, many lobes).  Error: mean
per-pixel CIEDE2000 (colour-science) and relative RMSE in scene-linear.
Knobs swept one at a time: samples per pixel, lobes K, table resolution, path
(direct / lobes).  Every time is a ratio to the ``principled-glossy`` baseline
rendered at the same samples in the same run.  Results: ``bench/results/``
(``renders.csv``, ``summary.json``, PNG plots), summarised in ``bench/README.md``.

Usage::

    .venv/bin/python bench/run.py            # full (published numbers)
    .venv/bin/python bench/run.py --quick    # CI-sized smoke run (part of make test)
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
import _bootstrap  # noqa: E402

_bootstrap.load()
from structcolor.precompute.metrics import delta_e2000, relative_rmse  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like  # noqa: E402
from structcolor.precompute.tables import build_tables, write_tables  # noqa: E402

EGG = dict(period_mean_m=230e-9, period_std_m=72e-9, medium_ior=1.33)


def machine() -> dict[str, object]:
    return {"machine": platform.machine(), "cores": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform()}


def write_sky(path: Path, width: int = 128, sun_strength: float = 2e4, sky_level: float = 1.0) -> Path:
    """A synthetic equirectangular sky: blue gradient plus a bright sun-like patch (float EXR)."""
    import OpenEXR

    h = width // 2
    v = (np.arange(h) + 0.5) / h
    u = (np.arange(width) + 0.5) / width
    vv, uu = np.meshgrid(v, u, indexing="ij")
    # A dim sky and a small, very bright sun: diffraction reflects ~1e-3 of what a
    # white diffuser would, so only a bright source shows its colour (as outdoors).
    sky = sky_level * np.stack([0.03 + 0.02 * vv, 0.05 + 0.02 * vv, 0.09 + 0.01 * vv], axis=-1) * (vv < 0.55)[..., None]
    sun = np.exp(-(((uu - 0.25) / 0.02) ** 2 + ((vv - 0.3) / 0.02) ** 2)) * sun_strength
    img = (sky + sun[..., None]).astype(np.float32)
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, {"RGB": img}).write(str(path))
    return path


class Renderer:
    """Runs ``structcolor render`` in this process (bpy loaded once) and reads the EXR back."""

    def __init__(self, work: Path) -> None:
        from structcolor.addon import render_cli

        self.cli = render_cli
        self.work = work
        self.count = 0

    def __call__(self, args: list[str]) -> tuple[np.ndarray, dict]:
        self.count += 1
        out = self.work / f"r{self.count}.exr"
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            rc = self.cli.main([*args, "--base-alpha", "0", "-o", str(out), "--json"])  # the material alone
        if rc != 0:
            raise RuntimeError(f"render failed ({rc}): {args}")
        info = json.loads(buf.getvalue().strip().splitlines()[-1])
        rgb = self.cli._read_exr_rgb(str(out))
        out.unlink()
        return rgb, info


def scenes(tables: Path, sky: Path, quick: bool) -> dict[str, list[str]]:
    s = {
        "patch_50_50": [str(tables), "--mesh", "plane", "--sun", "50,180,3", "--camera", "50,180"],
        "patch_60_30": [str(tables), "--mesh", "plane", "--sun", "60,180,3", "--camera", "30,180"],
        "patch_70_40": [str(tables), "--mesh", "plane", "--sun", "70,200,3", "--camera", "40,170"],
        "tube": [str(tables), "--mesh", "tube", "--point-at-camera", "200"],
        "sphere_hdri": [str(tables), "--mesh", "sphere", "--hdri", str(sky)],
    }
    if quick:
        s = {k: s[k] for k in ("patch_60_30", "tube")}
    return s


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser()
    p.add_argument("--quick", action="store_true", help="CI smoke run: tiny images, few settings")
    p.add_argument("--out", default=None, help="results folder (default bench/results, quick: bench/results/quick)")
    p.add_argument("--repeats", type=int, default=None)
    args = p.parse_args(argv)
    quick = args.quick
    out = Path(args.out) if args.out else ROOT / "bench" / "results" / ("quick" if quick else "")
    out.mkdir(parents=True, exist_ok=True)
    repeats = args.repeats or (1 if quick else 3)
    res = "16x16" if quick else "160x120"
    ref_spp, ref_k = (16, 8) if quick else (512, 32)
    spp_sweep = [4, 8] if quick else [4, 8, 16, 32, 64, 128]
    k_sweep = [2, 4] if quick else [2, 4, 8, 16, 32]
    table_res = [128] if quick else [128, 256, 512, 1024]
    default_spp, default_k = (4, 4) if quick else (16, 8)
    lobe_widths = [0.03] if quick else [0.02, 0.04, 0.0631, 0.1]

    work = Path(tempfile.mkdtemp(prefix="structcolor-bench-"))
    hf = egg_sac_like(size_px=384 if quick else 1536, extent_m=18e-6 if quick else 72e-6)
    tables: dict[int, Path] = {}
    for r in sorted(set(table_res + [512 if not quick else 128])):
        tables[r] = write_tables(build_tables(hf, BuildParams(resolution=r, **EGG)), work / f"tables{r}")
    main_tables = tables[512 if not quick else 128]
    sky = write_sky(work / "sky.exr", 64 if quick else 256)
    render = Renderer(work)
    rows: list[dict] = []

    def timed(scene_args: list[str], extra: list[str], n: int | None = None) -> tuple[np.ndarray, float, dict]:
        times, rgb, info = [], None, {}
        for _ in range(repeats if n is None else n):
            rgb, info = render([*scene_args, "--resolution", res, *extra])
            times.append(info["seconds"])
        assert rgb is not None
        return rgb, statistics.median(times), info

    bias_rows: list[dict] = []
    for name, sargs in scenes(main_tables, sky, quick).items():
        # One converged reference per path: the lobes converge to their own
        # (GGX-blurred) expectation, the direct path to its table's; the gap
        # between the two converged images is reported separately as bias.
        refs = {"lobes": timed(sargs, ["--samples", str(ref_spp), "--lobes", str(ref_k), "--mode", "lobes"], 1)[0]}
        if "hdri" not in name:
            refs["auto"] = timed(sargs, ["--samples", str(ref_spp), "--lobes", str(ref_k), "--mode", "auto"], 1)[0]
            bias = delta_e2000(refs["auto"], refs["lobes"])
            bias_rows.append({"scene": name, "mean_delta_e2000_lobes_vs_direct": float(np.mean(bias)),
                              "relative_rmse_lobes_vs_direct": relative_rmse(refs["auto"], refs["lobes"])})
        base_cache: dict[int, float] = {}

        def baseline(spp: int) -> float:
            if spp not in base_cache:
                _, t, _ = timed(sargs, ["--samples", str(spp), "--material", "principled-glossy"])
                base_cache[spp] = t
            return base_cache[spp]

        def record(knob: str, value: object, extra: list[str], spp: int, scene_args: list[str] | None = None) -> None:
            rgb, t, info = timed(scene_args or sargs, ["--samples", str(spp), *extra])
            ref = refs["lobes" if "lobes" in extra[extra.index("--mode") + 1] else "auto"]
            de = delta_e2000(ref, rgb)
            # Against the converged image of the path the scene picks by default
            # (auto): what a user compares to; it includes the lobes' blur bias.
            de_default = delta_e2000(refs.get("auto", refs["lobes"]), rgb)
            rows.append(
                {
                    "scene": name,
                    "knob": knob,
                    "value": value,
                    "samples": spp,
                    "mode": info.get("mode"),
                    "seconds": t,
                    "baseline_seconds": baseline(spp),
                    "time_ratio": t / baseline(spp),
                    "mean_delta_e2000": float(np.mean(de)),
                    "mean_delta_e2000_vs_default": float(np.mean(de_default)),
                    "relative_rmse": relative_rmse(ref, rgb),
                    "nan_count": info.get("nan_count"),
                }
            )
            print(json.dumps(rows[-1]), flush=True)

        modes = ["lobes"] if "hdri" in name else ["auto", "lobes"]
        for mode in modes:
            for spp in spp_sweep:
                record(f"samples[{mode}]", spp, ["--lobes", str(default_k), "--mode", mode], spp)
        for spp in spp_sweep:
            record("samples[lobes+OIDN]", spp, ["--lobes", str(default_k), "--mode", "lobes", "--denoise"], spp)
        for alpha in lobe_widths:
            record("lobe_roughness", alpha, ["--lobes", str(default_k), "--mode", "lobes", "--lobe-roughness", str(alpha)], default_spp)
        for k in k_sweep:
            record("lobes", k, ["--lobes", str(k), "--mode", "lobes"], default_spp)
        if not name.startswith("sphere"):
            for r in table_res:
                swapped = [str(tables[r]) if a == str(main_tables) else a for a in sargs]
                record("table_resolution", r, ["--lobes", str(default_k), "--mode", "auto"], default_spp, swapped)

    with open(out / "renders.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    summary = {"machine": machine(), "quick": quick, "repeats": repeats, "resolution": res,
               "reference": {"samples": ref_spp, "lobes": ref_k}, "pareto": pareto(rows), "path_bias": bias_rows}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    plot(rows, out)
    print(json.dumps(summary["pareto"]), flush=True)
    return summary


def pareto(rows: list[dict]) -> dict[str, dict]:
    """Per scene and error target (ΔE 5, 2, 1): the cheapest setting that meets it.

    The error is against the converged image of the scene's default path.
    """
    out: dict[str, dict] = {}
    for scene in sorted({r["scene"] for r in rows}):
        sr = [r for r in rows if r["scene"] == scene]
        out[scene] = {}
        for target in (5.0, 2.0, 1.0):
            ok = [r for r in sr if r["mean_delta_e2000_vs_default"] <= target]
            best = min(ok, key=lambda r: r["seconds"]) if ok else None
            out[scene][f"dE<={target:g}"] = (
                {k: best[k] for k in ("knob", "value", "samples", "mode", "seconds", "time_ratio", "mean_delta_e2000_vs_default")} if best else None
            )
    return out


def plot(rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenes_ = sorted({r["scene"] for r in rows})
    fig, axes = plt.subplots(1, len(scenes_), figsize=(4.2 * len(scenes_), 3.6), squeeze=False)
    for ax, scene in zip(axes[0], scenes_):
        for knob in sorted({r["knob"] for r in rows if r["scene"] == scene}):
            pts = sorted((r["time_ratio"], max(r["mean_delta_e2000"], 1e-3)) for r in rows if r["scene"] == scene and r["knob"] == knob)
            ax.plot(*zip(*pts), "o-", label=knob, ms=3)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.axhline(2.0, color="grey", lw=0.5, ls="--")
        ax.set_title(scene)
        ax.set_xlabel("time / principled-glossy")
        ax.set_ylabel("mean ΔE2000 vs converged (own path)")
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "error_vs_time.png", dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
