"""Helpers the shader tests share (test_shader, test_shader_hard_cases, test_shader_period_scale).

A flat patch seen by an orthographic camera under a delta sun: every pixel sees one (ωi, ωo)
pair, so the image mean estimates ρ(ωi, ωo) · E · cos θi, and the pixel spread its standard error.
"""

from __future__ import annotations

import math

import numpy as np

from structcolor.addon.render_cli import _read_exr_rgb, render_scene
from structcolor.precompute import brdf
from structcolor.precompute.tables import load_tables


def group(mat):
    """The structcolor node group of a material."""
    return next(n for n in mat.node_tree.nodes if n.type == "GROUP")


def render(scene, tmp_path, name="r.exr"):
    """Render ``scene`` to ``tmp_path/name``: (render_scene's stats, the image as float RGB)."""
    out = tmp_path / name
    stats = render_scene(scene, str(out))
    return stats, _read_exr_rgb(str(out))


def finite(stats, img):
    """No NaN or Inf reached a pixel, and nothing is negative."""
    assert stats["nan_count"] == 0 and stats["inf_count"] == 0, stats
    assert np.all(np.isfinite(img))
    assert img.min() >= 0.0, img.min()


def reference(tables_dir, wi_deg, wo_deg, sun, model=None, period_scale=1.0, orientation_deg=0.0):
    """What both shading paths must render: the material's BRDF × E_sun cos θi (brdf.material_rgb_per_sr)."""
    t = load_tables(tables_dir).with_model(model)
    wi, wo = brdf.direction(*wi_deg), brdf.direction(*wo_deg)
    rho = brdf.material_rgb_per_sr(t, wi, wo, period_scale=period_scale, orientation_deg=orientation_deg)
    return rho * sun * max(wi[2], 0.0)


def check_mean(img, ref, systematic, floor):
    """Mean within 5 standard errors (from the pixel spread) + a relative systematic term + ``floor``.

    Returns (mean, standard error) per channel.
    """
    pix = img.reshape(-1, 3)
    mean = pix.mean(axis=0)
    se = pix.std(axis=0, ddof=1) / math.sqrt(pix.shape[0])
    tol = 5.0 * se + systematic * np.abs(ref) + floor
    assert np.all(np.abs(mean - ref) <= tol), f"mean {mean} ref {ref} tol {tol} (se {se})"
    return mean, se
