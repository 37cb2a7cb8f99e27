"""Issue 17's docs image: the egg-sac-like tube with Period Scale painted 1.0 at the middle → 1.2 at the ends.

    .venv/bin/python bench/period_scale_tube.py [--out docs/period_scale_tube.png] [--resolution 640x480]

The paper's inner-curvature effect (Dhillon 2021, Fig. 7d: a larger period, μ 225 nm,
gives the yellowish periphery): two renders of the demo scene (tube in water, a point
light at the camera, the direct path), the left with a constant Period Scale 1, the
right with ``c = 1 + 0.2 |y| / 1.5`` along the tube (object coordinates through Math
nodes into the group's Period Scale socket; a painted attribute or image plugs in the
same way).  Prints the mean colour of the middle and end bands of both.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import _bootstrap  # noqa: E402

_bootstrap.load()

import numpy as np  # noqa: E402

from structcolor.addon import material as scm  # noqa: E402
from structcolor.addon import scene_setup as ss  # noqa: E402
from structcolor.addon.render_cli import _read_exr_rgb, render_scene  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import egg_sac_like  # noqa: E402
from structcolor.precompute.tables import build_tables, write_tables  # noqa: E402

TUBE_HALF_LENGTH = 1.5  # scene_setup's tube: radius 0.5, length 3 along Y
DEMO_LIGHT_W = 3000.0  # the demo's point light at the camera (demo.py, make demo)


def paint_period_scale(mat, middle: float, ends: float) -> None:
    """Period Scale = middle + (ends − middle)·|y|/1.5 from the object's Y coordinate."""
    nt = mat.node_tree
    group = next(n for n in nt.nodes if n.type == "GROUP")
    tc = nt.nodes.new("ShaderNodeTexCoord")
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    ab = nt.nodes.new("ShaderNodeMath")
    ab.operation = "ABSOLUTE"
    ma = nt.nodes.new("ShaderNodeMath")
    ma.operation = "MULTIPLY_ADD"
    ma.inputs[1].default_value = (ends - middle) / TUBE_HALF_LENGTH
    ma.inputs[2].default_value = middle
    nt.links.new(tc.outputs["Object"], sep.inputs[0])
    nt.links.new(sep.outputs["Y"], ab.inputs[0])
    nt.links.new(ab.outputs[0], ma.inputs[0])
    nt.links.new(ma.outputs[0], group.inputs["Period Scale"])


def render(tables: Path, painted: bool, size: tuple[int, int], samples: int, out: Path) -> np.ndarray:
    scene = ss.new_scene()
    ss.configure_render(scene, samples, size)
    ob = ss.add_mesh(scene, "tube")
    cam = ss.add_camera(scene, 30, 180, "tube")
    ss.add_point(scene, cam.location.copy(), DEMO_LIGHT_W)
    mat = scm.apply_material(ob, str(tables), period_scale_range=(1.0, 1.2) if painted else None, base_alpha=0.0)
    if painted:
        paint_period_scale(mat, 1.0, 1.2)
    stats = render_scene(scene, str(out))
    assert stats["nan_count"] == 0 and stats["inf_count"] == 0
    return _read_exr_rgb(str(out))


def _to_srgb(rgb: np.ndarray) -> np.ndarray:
    x = np.clip(rgb, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser()
    p.add_argument("--out", default=str(ROOT / "docs" / "period_scale_tube.png"))
    p.add_argument("--resolution", default="640x480")
    p.add_argument("--samples", type=int, default=16)
    args = p.parse_args(argv)
    w, h = (int(v) for v in args.resolution.split("x"))
    tmp = Path(tempfile.mkdtemp(prefix="structcolor-tube17-"))
    tables = tmp / "tables"
    write_tables(build_tables(egg_sac_like(), BuildParams(medium_ior=1.33, period_mean_m=230e-9, period_std_m=72e-9)), tables)
    imgs = [render(tables, painted, (w, h), args.samples, tmp / f"r{int(painted)}.exr") for painted in (False, True)]
    # Colour of the tube's flanks (the highlight excluded) in its middle and end bands:
    # the tube runs across the frame; its lit columns give its extent.
    lit_cols = np.flatnonzero((imgs[0].sum(axis=-1) > 1e-3).any(axis=0))
    lit_rows = np.flatnonzero((imgs[0].sum(axis=-1) > 1e-3).any(axis=1))
    c0, c1 = int(lit_cols.min()), int(lit_cols.max())
    span = c1 - c0
    cols = np.arange(w)
    bands = {"middle": np.abs(cols - 0.5 * (c0 + c1)) < 0.08 * span,
             "ends": (cols >= c0) & (cols <= c1) & (np.abs(cols - 0.5 * (c0 + c1)) > 0.40 * span)}
    summary = {}
    for name, img in zip(("constant c=1", "painted c 1.0-1.2"), imgs):
        flank = (img.sum(axis=-1) > 1e-3) & (img.max(axis=-1) < 0.9)
        summary[name] = {}
        for band, m in bands.items():
            sel = flank & m[None, :]
            mean = img[sel].mean(axis=0)
            summary[name][band] = {"mean_rgb": [round(float(v), 4) for v in mean],
                                   "chromaticity_rgb": [round(float(v), 3) for v in mean / mean.sum()]}
    # Crop to the tube with a margin for the figure.
    pad = 12
    r0, r1 = max(int(lit_rows.min()) - pad, 0), min(int(lit_rows.max()) + pad, h - 1)
    imgs = [img[r0:r1 + 1, max(c0 - pad, 0):min(c1 + pad, w - 1) + 1] for img in imgs]
    hh, ww = imgs[0].shape[:2]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(ww / 100 + 0.2, 2 * hh / 100 + 0.7), dpi=100)
    for ax, img, title in zip(axes, imgs, ("Period Scale 1 (constant)", "Period Scale painted 1.0 (middle) → 1.2 (ends)")):
        ax.imshow(_to_srgb(img), interpolation="nearest")
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    fig.tight_layout(pad=0.3)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    summary["output"] = str(out)
    print(json.dumps(summary, indent=1))
    return summary


if __name__ == "__main__":
    main()
