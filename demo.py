"""``make demo``: tables and a BRDF slice from the default scan (or FILE), then a Cycles render.

Prints where everything was written.
"""

from __future__ import annotations

import json
import sys

from .precompute.errors import UserError

__all__ = ["main"]


def main(argv: list[str]) -> int:
    from .cli import Parser

    p = Parser(prog="structcolor demo")
    p.add_argument("file", nargs="?", help="your AFM file (default: the embedded egg-sac-like scan)")
    p.add_argument("-o", "--output", default="out", help="output folder (out)")
    p.add_argument("--samples", type=int, default=32)
    p.add_argument("--resolution", default="480x360")
    args = p.parse_args(argv)
    from .precompute.params import BuildParams
    from .precompute.slices import slice_image, write_png
    from .precompute.tables import build_tables, cache_key, load_tables, tables_up_to_date, write_tables
    from .cli import load_scan_or_default

    from .precompute.validate import check_folder_target

    out = check_folder_target(args.output, "-o")
    out.mkdir(parents=True, exist_ok=True)
    hf = load_scan_or_default(args.file)
    # The paper's egg-sac-in-water preset; a user's file gets its detected period.
    params = BuildParams(medium_ior=1.33)
    if args.file is None:
        params = params.replace(period_mean_m=230e-9, period_std_m=72e-9)
    tdir = out / "tables"
    if not tables_up_to_date(tdir, cache_key(hf.content_hash(), params)):
        write_tables(build_tables(hf, params), tdir)
    tables = load_tables(tdir)
    slice_png = out / "brdf_slice.png"
    write_png(slice_png, slice_image(tables, 60.0, 180.0, 256))
    print(f"tables:     {tdir.resolve()}")
    print(f"BRDF slice: {slice_png.resolve()}  (light at θ=60°, φ=180°)")
    try:
        from .addon import render_cli
    except ImportError:
        print("render: skipped (the Cycles renderer is not available in this build)")
        return 0
    demo_png = out / "demo.png"
    # Relative units put the diffraction peak at the highlight's level, capped by energy
    # (issue 12: for the egg sac in water the colour's peak is 0.052 of the highlight's), so
    # the lamp is exposed for the colour: 18 kW at 7 m (~29 W/m²) shows the blue flanks and
    # the highlight just clips.
    rc = render_cli.main(
        [str(tdir), "-o", str(demo_png), "--mesh", "tube", "--medium", "water", "--point-at-camera", "18000",
         "--samples", str(args.samples), "--resolution", args.resolution, "--json"]
    )
    if rc == 0:
        print(f"demo render: {demo_png.resolve()}")
    return int(rc or 0)
