"""An artist's first look: Strength as a gain on the colour alone, defaults for an ordinary scene,
the node fallback when Cycles runs without OSL, the tangent around an object axis."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import shader_helpers  # noqa: E402
import structcolor  # noqa: E402
from structcolor.addon import material as scm  # noqa: E402
from structcolor.addon import scene_setup as ss  # noqa: E402
from structcolor.precompute import brdf  # noqa: E402
from structcolor.precompute.tables import load_tables  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SUN = 3.0


def _mirror_patch(tables, mode: str, samples: int = 16, res: int = 12):
    """A flat patch seen at the glossy's mirror direction: sun at (30°, 0), camera at (30°, 180°)."""
    scene = ss.new_scene()
    ss.configure_render(scene, samples, (res, res))
    ob = ss.add_mesh(scene, "plane")
    ss.add_camera(scene, 30.0, 180.0)
    ss.add_sun(scene, 30.0, 0.0, SUN)
    mat = scm.apply_material(ob, str(tables), mode=mode, base_alpha=0.0)
    return scene, mat


class TestStrength:
    """Strength scales the diffraction; above 1 the highlight stays Strength 1's (brdf.loss_strength)."""

    def test_loss_strength_is_clipped_to_one(self) -> None:
        assert [brdf.loss_strength(s) for s in (0.0, 0.25, 1.0, 3.0, 20.0)] == [0.0, 0.25, 1.0, 1.0, 1.0]
        for bad in (-1.0, float("nan"), float("inf")):
            with pytest.raises(Exception, match="strength"):
                brdf.loss_strength(bad)

    def test_highlight_at_strength_3_is_strength_1s(self, small_egg_tables, tmp_path) -> None:
        """Mirror direction, direct path (no noise): Strength 3 renders 3 × the diffraction plus the
        highlight of Strength 1, as the NumPy BRDF says; the unfixed shader's glossy lost 3 × the
        scatter (its blue clamped to 0: a yellow highlight)."""
        t = load_tables(small_egg_tables)
        wi, wo = brdf.direction(30.0, 0.0), brdf.direction(30.0, 180.0)
        glossy = brdf.glossy_rgb_per_sr(t, wi, wo)
        assert np.all(brdf.specular_loss_rgb(3 * brdf.scattered_variance_m2(t), wo, t.n1)[..., 2] == 0.0)  # a real test
        scene, mat = _mirror_patch(small_egg_tables, "direct")
        means = {}
        for strength in (1.0, 3.0):
            shader_helpers.group(mat).inputs["Strength"].default_value = strength
            _, img = shader_helpers.render(scene, tmp_path, f"s{strength:g}.exr")
            means[strength] = img.reshape(-1, 3).mean(axis=0)
            ref = brdf.material_rgb_per_sr(t, wi, wo, strength=strength) * SUN * wi[2]
            np.testing.assert_allclose(means[strength], ref, rtol=0.02)
        # What Strength 3 adds over Strength 1 is twice the diffraction alone: the highlight is the same.
        diff = (brdf.material_rgb_per_sr(t, wi, wo) - glossy) * SUN * wi[2]
        np.testing.assert_allclose(means[3.0] - means[1.0], 2 * diff, rtol=0.05, atol=1e-4 * means[1.0].max())

    def test_glossy_closure_does_not_follow_strength_above_one(self, small_egg_tables, tmp_path) -> None:
        """Lobes path with no lobes: only the glossy closure (and its environment reflections) renders;
        Strength 3 leaves it exactly as Strength 1, Strength 0.5 keeps half the loss back."""
        t = load_tables(small_egg_tables)
        wi, wo = brdf.direction(30.0, 0.0), brdf.direction(30.0, 180.0)
        scene, mat = _mirror_patch(small_egg_tables, "lobes", samples=64)
        g = shader_helpers.group(mat)
        g.inputs["Lobes"].default_value = 0
        g.inputs["Lobes Diffuse"].default_value = 0
        imgs = {}
        for strength in (1.0, 3.0, 0.5):
            g.inputs["Strength"].default_value = strength
            _, imgs[strength] = shader_helpers.render(scene, tmp_path, f"g{strength:g}.exr")
        np.testing.assert_array_equal(imgs[3.0], imgs[1.0])
        for strength in (1.0, 0.5):
            ref = brdf.glossy_rgb_per_sr(t, wi, wo, strength=strength) * SUN * wi[2]
            shader_helpers.check_mean(imgs[strength], ref, 0.03, 1e-6)
        assert imgs[0.5].mean(axis=(0, 1))[2] > 1.2 * imgs[1.0].mean(axis=(0, 1))[2]  # the blue taken back
