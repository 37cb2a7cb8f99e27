"""Where the lobe path's time goes: K = 8 lobes against Principled glossy, with shader variants.

Each variant is the shipped ``osl/structcolor.osl`` with one textual edit,
written to a temporary file that ``addon.material`` compiles instead:

* ``shipped``     — as is (lobes k and k + ⌈K/2⌉ share one alias-table draw; the
  draws of a shade read consecutive shuffled buckets);
* ``random-buckets`` — each draw reads its own uniform bucket (the access pattern
  before the shuffled buckets: one cache miss per draw);
* ``unshared``    — one alias-table draw per lobe (the shader before the sharing);
* ``extra-read``  — shipped plus one more random alias-table read per draw, result unused;
* ``extra-read-same`` — the same, re-reading the draw's own bucket (call cost without the miss);
* ``extra-hash``  — shipped plus one more ``noise("hash")`` call per draw;
* ``shared4``     — four lobes share one draw instead of two (cost only; more noise);
* ``no-alias-read`` — a constant bucket instead of the read (note: half the draws then land
  on a corner texel, evanescent, so it also skips lobes: a lower bound, not the read's cost);
* ``min-options`` — ``sc_texel`` without the "width" and "wrap" options;
* ``tiled-one`` / ``tiled-64`` — alias.exr rewritten as a tiled OpenEXR (one tile; 64² tiles);
* ``no-closures`` — every per-lobe computation kept, but no lobe closure emitted;
* ``ggx-lobes``   — the lobes as GGX closures (before issue 12's Beckmann lobes: their cost).
* ``no-table-check`` — without the texel probe that detects a missing table file (issue 15;
  since issue 12's cost pass it runs only where no table read of the shade already told).

Renders alternate baseline and variant (flat patch, sun at 60°, 64², 256 spp),
best of 2 per pair, median over pairs; prints the ratio per variant (wall and
CPU seconds) and the lobe image's pixel noise (std/mean per channel) and mean.  Usage::

    .venv/bin/python bench/lobe_cost.py [--variants shipped,unshared] [--pairs 5] [--samples 256] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
import shader_cost as sc  # noqa: E402  (bpy set-up, scenes, render timing)

from structcolor.addon import material as scm  # noqa: E402
from structcolor.addon import scene_setup as ss  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like  # noqa: E402
from structcolor.precompute.tables import build_tables, write_tables  # noqa: E402

_DRAW = "int n_draws = (k_lobes + 1) / 2;"
_READ = "color at = sc_texel(AliasTable, brow, bucket - brow * res, res);"
_BUCKET = "int bucket = (first_bucket + k) % (res * res);"
_LOBE = 'acc = w * microfacet("beckmann", h, LobeRoughness, 0.0, 0) + acc;'
_CHECK = ('color probe = (color)texture(need, 0.5, 0.5, "interp", "closest", "width", 0.0, '
          '"missingcolor", color(-1));')
_TEXEL = ('return (color)texture(path, ((float)col + 0.5) / (float)res, ((float)(res - row) - 0.5) / (float)res,\n'
          '                        "interp", "closest", "width", 0.0, "wrap", "clamp", "missingcolor", color(-1));')
#: variant → list of (text in the shipped shader, replacement).
VARIANTS: dict[str, list[tuple[str, str]]] = {
    "shipped": [],
    "unshared": [(_DRAW, "int n_draws = k_lobes;")],
    "extra-read": [(_READ, _READ + "\n          color extra = sc_texel(AliasTable, bucket - brow * res, brow, res);"
                           "\n          at[2] += 1e-30 * extra[2];")],
    "extra-read-same": [(_READ, _READ + "\n          color extra = sc_texel(AliasTable, brow, bucket - brow * res, res);"
                                "\n          at[2] += 1e-30 * extra[2];")],
    "extra-hash": [(_READ, _READ + "\n          vector extra = sc_rand3(P, Seed, k, 7);"
                           "\n          at[2] += 1e-30 * extra[2];")],
    "no-closures": [(_LOBE, "acc = (1e-30 * w * h[2]) * emission() + acc;")],
    "ggx-lobes": [(_LOBE, _LOBE.replace('"beckmann"', '"ggx"'))],
    "no-table-check": [(_CHECK, "color probe = color(0);")],
    "no-alias-read": [(_READ, "color at = color(0.5, 3, 0);")],
    # Each draw its own uniform bucket (the layout before the shuffled buckets; as unbiased).
    "random-buckets": [(_BUCKET, "int bucket = min((int)floor(rd[0] * texels), res * res - 1);")],
    "min-options": [(_TEXEL, 'return (color)texture(path, ((float)col + 0.5) / (float)res, '
                             '((float)(res - row) - 0.5) / (float)res, "interp", "closest", "missingcolor", color(-1));')],
    "shared4": [(_DRAW, "int n_draws = (k_lobes + 3) / 4;")],
    # Fixed per-render cost: the direct-light block removed from the source (lobes mode never runs it).
    "no-direct-code": [("  if (Mode == 1 || Mode == 2) {\n    float hs", "  if (0) {\n    float hs")],
    "tiled-one": [],
    "tiled-64": [],
}
#: variant → alias.exr rewritten as a tiled OpenEXR with tiles of this many texels a side
#: (0: the whole table in one tile); the shader is the shipped one.
TILED: dict[str, int] = {"tiled-one": 0, "tiled-64": 64}


def _tiled_alias(src: Path, dst: Path, tile: int) -> Path:
    """Copy of the alias table ``src`` as a tiled OpenEXR (same texels, same channels)."""
    import OpenEXR

    with OpenEXR.File(str(src)) as f:
        rgb = f.channels()["RGB"].pixels.copy()
    td = OpenEXR.TileDescription()
    td.xSize = td.ySize = tile or rgb.shape[0]
    td.mode = OpenEXR.ONE_LEVEL
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.tiledimage, "tiles": td},
                 {"RGB": rgb}).write(str(dst))
    return dst


def variant_source(name: str) -> str:
    src = scm.shader_source()
    for old, new in VARIANTS[name]:
        if old not in src:
            raise SystemExit(f"lobe_cost: variant {name}: the shader no longer contains {old!r}")
        src = src.replace(old, new)
    return src


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser()
    p.add_argument("--variants", default=",".join(VARIANTS))
    p.add_argument("--pairs", type=int, default=5)
    p.add_argument("--samples", type=int, default=256)
    p.add_argument("--resolution", type=int, default=64)
    p.add_argument("--out", default="", help="write the results as JSON to this file")
    args = p.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="structcolor-bench-"))
    tables = build_tables(egg_sac_like(), BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9))
    egg = write_tables(tables, tmp / "egg")
    sh = tables.manifest["shading"]
    out = str(tmp / "r.exr")
    shipped_path = scm.SHADER_PATH
    result: dict = {"load_average_before": list(os.getloadavg())}
    for name in args.variants.split(","):
        path = tmp / f"{name}.osl"
        path.write_text(variant_source(name))
        if name in TILED:
            alias_file = _tiled_alias(egg / "alias.exr", tmp / f"{name}.exr", TILED[name])
        base_t, lobe_t, base_c, lobe_c = [], [], [], []
        for _ in range(args.pairs):
            scene, ob = sc._patch_scene(args, (60, 0), (60, 0))
            ss.principled_glossy(ob, sh["glossy_alpha"], sh["n1"], sh["n2"])
            t = [sc.timed_render(scene, out) for _ in range(2)]
            base_t.append(min(x[0] for x in t))
            base_c.append(min(x[1] for x in t))
            scm.SHADER_PATH = path
            try:
                scene, ob = sc._patch_scene(args, (60, 0), (60, 0))
                mat = scm.apply_material(ob, str(egg), mode="lobes", lobes=8, base_alpha=0.0)
                if name in TILED:
                    scm.script_node(mat).inputs["AliasTable"].default_value = str(alias_file)
                t = [sc.timed_render(scene, out) for _ in range(2)]
                lobe_t.append(min(x[0] for x in t))
                lobe_c.append(min(x[1] for x in t))
                stats = sc.render_stats[-1]
            finally:
                scm.SHADER_PATH = shipped_path
        result[name] = {"baseline_s": statistics.median(base_t), "lobes_s": statistics.median(lobe_t),
                        "ratio": statistics.median(lobe_t) / statistics.median(base_t),
                        "ratio_cpu": statistics.median(lobe_c) / statistics.median(base_c),
                        # Pixel noise of the flat patch (std/mean per channel; the render is deterministic).
                        "noise_rel": [sd / m if m > 0 else 0.0 for sd, m in zip(stats["std_rgb"], stats["mean_rgb"])],
                        "mean_rgb": stats["mean_rgb"]}
        print(json.dumps({name: result[name]}), flush=True)
    if args.out:
        result["load_average_after"] = list(os.getloadavg())
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    return result


if __name__ == "__main__":
    main()
