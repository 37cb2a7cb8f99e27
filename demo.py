"""``make demo``: tables and a BRDF slice from the default scan (or FILE), then a Cycles render.

``structcolor demo [-o out] [FILE]`` (its options: ``cli.add_demo_options``).
Prints where everything was written.
"""

from __future__ import annotations

__all__ = ["run"]


def run(output: str, hf, user_file: bool = False, samples: int = 32, resolution: str = "480x360") -> int:
    """Build the tables of ``hf`` into ``output``/tables, write a BRDF slice, render the demo image.

    The egg-sac-in-water set-up (:data:`~.precompute.params.EGG_SAC_IN_WATER`);
    a user's scan (``user_file``) gets its detected period instead.
    """
    from .precompute.params import EGG_SAC_IN_WATER
    from .precompute.slices import slice_image, write_png
    from .precompute.tables import build_tables, cache_key, load_tables, tables_up_to_date, write_tables
    from .precompute.validate import check_folder_target

    out = check_folder_target(output, "-o")
    out.mkdir(parents=True, exist_ok=True)
    params = EGG_SAC_IN_WATER
    if user_file:
        params = params.replace(period_mean_m=None, period_std_m=None)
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
    # the highlight just clips.  The structure alone, as the paper renders it: under a lamp exposed
    # for the colour a diffuse base layer would outshine it.
    rc = render_cli.main(
        [str(tdir), "-o", str(demo_png), "--mesh", "tube", "--medium", "water", "--base-alpha", "0",
         "--point-at-camera", "18000",
         "--samples", str(samples), "--resolution", resolution, "--json"]
    )
    if rc == 0:
        print(f"demo render: {demo_png.resolve()}")
    return int(rc or 0)
