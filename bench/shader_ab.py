"""The shader of a git revision against the working tree's, rendered alternately (robust on a busy machine).

    .venv/bin/python bench/shader_ab.py [--rev HEAD] [--pairs 5] [--samples 64,1] [--resolution 64]

``bench/shader_cost.py``'s flat patch (sun at 60°, camera at 60° back-scatter,
the egg-sac-like tables) for three materials: the Principled glossy baseline,
the lobes (K = 8) and the direct path.  Each pair renders, in turn, the
baseline, revision ``--rev``'s shader (``osl/`` of that commit, its headers
inlined as ``addon.material.shader_source`` does) and the working tree's, once
each (best of 2); the figures are medians over pairs of each time and of the
ratio to the baseline rendered in the same pair, so a load change between
pairs moves all three alike.  At 1 spp the time is nearly all fixed cost (scene
sync, OSL optimisation and JIT compilation at the render's start).

``--oso-only`` prints the size of each compiled shader (lines of its .oso,
about one per op: what Cycles' OSL optimises and JIT-compiles at each render
start) and renders nothing.

Prints JSON and writes ``bench/results/shader_ab.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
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


def revision_shader(rev: str, dest: Path) -> Path:
    """``osl/`` of commit ``rev`` written under ``dest``; the path of its structcolor.osl."""
    names = subprocess.run(["git", "-C", str(ROOT), "ls-tree", "--name-only", f"{rev}:osl"],
                           check=True, capture_output=True, text=True).stdout.split()
    for name in names:
        text = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:osl/{name}"],
                              check=True, capture_output=True, text=True).stdout
        (dest / name).write_text(text)
    return dest / "structcolor.osl"


def oso_lines(osl_path: Path) -> int:
    """Lines of the .oso that Cycles' compiler makes of the shader (its headers inlined)."""
    import _cycles

    d = Path(tempfile.mkdtemp(prefix="structcolor-oso-"))
    src, oso = d / "s.osl", d / "s.oso"
    src.write_text(scm.shader_source(osl_path))
    if not _cycles.osl_compile(str(src), str(oso)):
        raise SystemExit(f"shader_ab: {osl_path} does not compile")
    return len(oso.read_text().splitlines())


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser()
    p.add_argument("--rev", default="HEAD", help="git revision whose osl/ is the 'before' shader")
    p.add_argument("--pairs", type=int, default=5)
    p.add_argument("--samples", default="64,1", help="comma-separated sample counts")
    p.add_argument("--resolution", type=int, default=64)
    p.add_argument("--out", default=str(ROOT / "bench" / "results"), help="results folder ('' prints only)")
    p.add_argument("--oso-only", action="store_true", help="print the compiled shaders' sizes only")
    args = p.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="structcolor-bench-"))
    (tmp / "rev").mkdir()
    shaders = {"before": revision_shader(args.rev, tmp / "rev"), "after": scm.SHADER_PATH}
    if args.oso_only:
        sizes = {name: oso_lines(path) for name, path in shaders.items()}
        print(json.dumps({"rev": args.rev, "oso_lines": sizes}))
        return sizes
    tables = build_tables(egg_sac_like(), BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9))
    egg = write_tables(tables, tmp / "egg")
    sh = tables.manifest["shading"]
    out = str(tmp / "r.exr")
    shipped = scm.SHADER_PATH
    res: dict[str, object] = {"rev": subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", args.rev],
                                                    capture_output=True, text=True).stdout.strip(),
                              "pairs": args.pairs, "resolution": args.resolution, "runs": {}}

    class _Args:
        resolution = args.resolution

    for spp in (int(x) for x in args.samples.split(",")):
        _Args.samples = spp
        times: dict[str, list[float]] = {}
        for _ in range(args.pairs):
            for name in ("principled-glossy", "lobes K=8 before", "lobes K=8 after", "direct before", "direct after"):
                scene, ob = sc._patch_scene(_Args, (60, 0), (60, 0))
                if name == "principled-glossy":
                    ss.principled_glossy(ob, sh["glossy_alpha"], sh["n1"], sh["n2"])
                else:
                    scm.SHADER_PATH = shaders[name.rsplit(" ", 1)[1]]
                    try:
                        scm.apply_material(ob, str(egg), mode=name.split()[0], lobes=8, base_alpha=0.0)
                    finally:
                        scm.SHADER_PATH = shipped
                times.setdefault(name, []).append(min(sc.render_scene(scene, out)["seconds"] for _ in range(2)))
        base = times["principled-glossy"]
        run = {name: {"seconds": statistics.median(t),
                      "x_principled": statistics.median(x / b for x, b in zip(t, base)),
                      "x_principled_range": [min(x / b for x, b in zip(t, base)), max(x / b for x, b in zip(t, base))]}
               for name, t in times.items()}
        res["runs"][f"{spp} spp"] = run
        print(json.dumps({f"{spp} spp": run}), flush=True)
    res["load_average"] = os.getloadavg()
    text = json.dumps(res, indent=1)
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "shader_ab.json").write_text(text + "\n")
    return res


if __name__ == "__main__":
    main()
