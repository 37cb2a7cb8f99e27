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
    # Relative units put the diffraction peak at the highlight's level (the paper's
    # normalisation), so an ordinary light shows the colour: 3 kW at 7 m is an
    # irradiance of ~4.9 W/m², the highlight peaks near 0.6 (not clipped).
    rc = render_cli.main(
        [str(tdir), "-o", str(demo_png), "--mesh", "tube", "--medium", "water", "--point-at-camera", "3000",
         "--samples", str(samples), "--resolution", resolution, "--json"]
    )
    if rc == 0:
        print(f"demo render: {demo_png.resolve()}")
    return int(rc or 0)
