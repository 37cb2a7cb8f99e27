"""The paper's anchor: 10.12 fps at 800×600, 50 nm spectral step, one light, GTX 1050 (GPU pixel shader).

Our figure on this machine's CPU at the same resolution: the flat patch fills
an orthographic 800×600 view (every pixel one shading evaluation per sample),
one sun, direct path (the paper's per-light evaluation) with its spectral
integral read from the table L(s) and, as the paper does it, summed in the
shader at Δλ = 50 nm; 1 and 4 samples per pixel; reported as shading
evaluations per second and frames per second, beside a Principled glossy
material in the same run.  Cycles' render
call includes scene sync and kernel set-up, so the figure is a lower bound on
the shading rate.  Usage: ``.venv/bin/python bench/anchor.py [--out bench/results]``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import platform
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import _bootstrap  # noqa: E402

_bootstrap.load()


def render_seconds(cli, args: list[str], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            assert cli.main([*args, "--json"]) == 0
        times.append(json.loads(buf.getvalue().strip().splitlines()[-1])["seconds"])
    return statistics.median(times)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser()
    p.add_argument("--out", default=str(ROOT / "bench" / "results"))
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--resolution", default="800x600")
    args = p.parse_args(argv)
    from structcolor.addon import render_cli

    w, h = (int(v) for v in args.resolution.split("x"))
    rows = []
    with tempfile.TemporaryDirectory() as d:
        base = ["--mesh", "plane", "--sun", "60,180,3", "--camera", "30,180", "--resolution", args.resolution, "-o", str(Path(d) / "a.exr")]
        for spp in (1, 4):
            # The table, the paper's own 50 nm loop in the shader, and the baseline.
            for material, mode, step in (("structcolor", "direct", None), ("structcolor", "direct", 50.0),
                                         ("principled-glossy", "auto", None)):
                extra = [] if step is None else ["--direct-spectral-step", f"{step:g}"]
                t = render_seconds(render_cli, [*base, "--samples", str(spp), "--material", material, "--mode", mode, *extra],
                                   args.repeats)
                rows.append({"material": material, "mode": mode, "spectral_step_nm": step, "samples": spp, "seconds": t,
                             "fps": 1.0 / t, "shading_evals_per_s": w * h * spp / t})
                print(json.dumps(rows[-1]), flush=True)
    result = {"machine": {"cores": os.cpu_count(), "machine": platform.machine()}, "resolution": args.resolution,
              "paper": {"fps": 10.12, "resolution": "800x600", "spectral_step_nm": 50, "device": "GTX 1050 GPU pixel shader"},
              "rows": rows}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "anchor.json").write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
