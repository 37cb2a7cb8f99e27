"""Where the lobe path's time goes: K = 8 lobes against Principled glossy, with shader variants.

Each variant is the shipped ``osl/structcolor.osl`` with one textual edit,
written to a temporary file that ``addon.material`` compiles instead:

* ``shipped``     — as is (lobes k and k + ⌈K/2⌉ share one alias-table draw);
* ``unshared``    — one alias-table draw per lobe (the shader before the sharing);
* ``extra-read``  — shipped plus one more random alias-table read per lobe, result unused;
* ``no-closures`` — every per-lobe computation kept, but no GGX closure emitted.
* ``no-table-check`` — without the texel probe that detects a missing table file (issue 15;
  since issue 12's cost pass it runs only where no table read of the shade already told).

Renders alternate baseline and variant (flat patch, sun at 60°, 64², 256 spp),
best of 2 per pair, median over pairs; prints the ratio per variant.  Usage::

    .venv/bin/python bench/lobe_cost.py [--variants shipped,unshared] [--pairs 5]
"""

from __future__ import annotations

import argparse
import json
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
_READ = "color at = sc_texel(AliasTable, row, col, res);"
_LOBE = 'acc = w * microfacet("beckmann", h, LobeRoughness, 0.0, 0) + acc;'
_CHECK = ('color probe = (color)texture(need, 0.5, 0.5, "interp", "closest", "width", 0.0, '
          '"missingcolor", color(-1));')
#: variant → list of (text in the shipped shader, replacement).
VARIANTS: dict[str, list[tuple[str, str]]] = {
    "shipped": [],
    "unshared": [(_DRAW, "int n_draws = k_lobes;")],
    "extra-read": [(_READ, _READ + "\n          color extra = sc_texel(AliasTable, col, row, res);"
                           "\n          at[2] += 1e-30 * extra[2];")],
    "no-closures": [(_LOBE, "acc = (1e-30 * w * h[2]) * emission() + acc;")],
    "no-table-check": [(_CHECK, "color probe = color(0);")],
}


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
    args = p.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="structcolor-bench-"))
    tables = build_tables(egg_sac_like(), BuildParams(period_mean_m=230e-9, period_std_m=72e-9))
    egg = write_tables(tables, tmp / "egg")
    sh = tables.manifest["shading"]
    out = str(tmp / "r.exr")
    shipped_path = scm.SHADER_PATH
    result = {}
    for name in args.variants.split(","):
        path = tmp / f"{name}.osl"
        path.write_text(variant_source(name))
        base_t, lobe_t = [], []
        for _ in range(args.pairs):
            scene, ob = sc._patch_scene(args, (60, 0), (60, 0))
            ss.principled_glossy(ob, sh["glossy_alpha"], sh["n1"], sh["n2"])
            base_t.append(min(sc.render_scene(scene, out)["seconds"] for _ in range(2)))
            scm.SHADER_PATH = path
            try:
                scene, ob = sc._patch_scene(args, (60, 0), (60, 0))
                scm.apply_material(ob, str(egg), mode="lobes", lobes=8)
                lobe_t.append(min(sc.render_scene(scene, out)["seconds"] for _ in range(2)))
            finally:
                scm.SHADER_PATH = shipped_path
        result[name] = {"baseline_s": statistics.median(base_t), "lobes_s": statistics.median(lobe_t),
                        "ratio": statistics.median(lobe_t) / statistics.median(base_t)}
        print(json.dumps({name: result[name]}), flush=True)
    return result


if __name__ == "__main__":
    main()
