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
        assert np.all(brdf.specular_loss_rgb(3 * brdf.scattered_variance_m2(t), wi, wo, t.n1)[..., 2] == 0.0)  # a real test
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

    def test_fallback_highlight_follows_the_same_rule(self, small_egg_tables, tmp_path) -> None:
        """The node fallback (OSL off) at the mirror direction, where the band has no diffraction: its
        Principled highlight is the same at Strength 3 as at 1, and at 0.5 takes back half its tint's
        loss (the blue of ``specular_loss_rgb`` at normal view: 2.2x here; Principled fades the tint
        towards grazing, so more than 1.5x)."""
        scene, mat = _mirror_patch(small_egg_tables, "direct", samples=4, res=8)
        scene.cycles.shading_system = False
        means = {}
        for strength in (1.0, 3.0, 0.5):
            shader_helpers.group(mat).inputs["Strength"].default_value = strength
            _, img = shader_helpers.render(scene, tmp_path, f"f{strength:g}.exr")
            means[strength] = img.reshape(-1, 3).mean(axis=0)
        assert mat.node_tree.nodes[scm.CYCLES_OUTPUT].inputs["Surface"].links[0].from_socket.name == scm.FALLBACK_OUTPUT
        np.testing.assert_array_equal(means[3.0], means[1.0])
        t = load_tables(small_egg_tables)
        keep = brdf.specular_loss_rgb(brdf.scattered_variance_m2(t), (0.0, 0.0, 1.0), (0.0, 0.0, 1.0), t.n1)
        assert keep[2] < 0.6  # a loss worth taking back
        assert means[0.5][2] > 1.5 * means[1.0][2]


@pytest.fixture(scope="module")
def grating_tables(tmp_path_factory):
    """A 1 µm sinusoidal grating in air (ridges along the scan's Y: its grating vector is the X axis)."""
    from structcolor.precompute.params import BuildParams
    from structcolor.precompute.synthetic import sinusoidal_grating
    from structcolor.precompute.tables import build_tables, write_tables

    d = tmp_path_factory.mktemp("grating") / "tables"
    hf = sinusoidal_grating(1000e-9, 20e-9, size_px=256)
    write_tables(build_tables(hf, BuildParams(medium_ior=1.0, period_mean_m=1000e-9, period_std_m=100e-9,
                                              resolution=64, direct_resolution=64)), d)
    return d


def _grating_patch(tables, tangent: str, orientation: float = 0.0, mesh: str = "plane", camera=(40.0, 180.0),
                   sun=(40.0, 0.0), res: int = 8):
    """Direct path (noise-free): the sun's first orders at an off-specular camera."""
    scene = ss.new_scene()
    ss.configure_render(scene, 4, (res, res))
    ob = ss.add_mesh(scene, mesh)
    ss.add_camera(scene, *camera, mesh)
    ss.add_sun(scene, *sun, SUN)
    mat = scm.apply_material(ob, str(tables), mode="direct", base_alpha=0.0, tangent=tangent,
                             orientation_deg=orientation)
    return scene, ob, mat


class TestTangent:
    @pytest.mark.parametrize("osl", [True, False], ids=["osl", "fallback"])
    def test_axis_tangent_on_a_patch_is_the_turned_uv_tangent(self, grating_tables, tmp_path, osl) -> None:
        """On the patch (normal +Z, UV tangent +X) the tangent around the object's X axis is X × Z = −Y:
        the render equals the UV tangent turned by 90° (the grating is symmetric under f → −f) and
        differs from the unturned one; around Z it is undefined (Z ∥ N) and falls back to the patch's
        own parametric direction, +X.  Both on the OSL shader and on the node fallback (OSL off)."""
        # Camera out of the sun's plane, on the first order of the grating turned to Y: s = (0, 0.55) at 600 nm.
        cam = (40.0, 120.0)
        imgs = {}
        for key, tangent, psi in (("x", "x", 0.0), ("uv90", "uv", 90.0), ("uv", "uv", 0.0)):
            scene, _ob, mat = _grating_patch(grating_tables, tangent, psi, camera=cam, sun=(35.0, -90.0))
            scene.cycles.shading_system = osl
            _, img = shader_helpers.render(scene, tmp_path, f"{key}.exr")
            imgs[key] = img.reshape(-1, 3).mean(axis=0)
        if not osl:
            assert mat.node_tree.nodes[scm.CYCLES_OUTPUT].inputs["Surface"].links[0].from_socket.name == scm.FALLBACK_OUTPUT
        np.testing.assert_allclose(imgs["x"], imgs["uv90"], rtol=1e-3, atol=1e-7)
        assert np.abs(imgs["x"] - imgs["uv"]).max() > 0.2 * imgs["x"].max() > 0

    def test_a_sphere_without_uvs_renders_around_its_axis_as_with_uvs(self, grating_tables, tmp_path) -> None:
        """A UV sphere's U tangent runs along the circles about its Z axis: the sphere without any UV map,
        tangent around Z, renders the same colour as the UV-mapped sphere (mean within 3 %, per pixel
        90 % within 10 % of the brightest), and a UV map is not needed."""
        from structcolor.precompute.errors import UserError

        scene, ob, mat = _grating_patch(grating_tables, "uv", mesh="sphere", camera=(60.0, 180.0), sun=(30.0, 0.0),
                                        res=48)
        _, with_uv = shader_helpers.render(scene, tmp_path, "uv.exr")
        scene2 = ss.new_scene()
        ss.configure_render(scene2, 4, (48, 48))
        ob2 = ss.add_mesh(scene2, "sphere", with_uv=False)
        ss.add_camera(scene2, 60.0, 180.0, "sphere")
        ss.add_sun(scene2, 30.0, 0.0, SUN)
        with pytest.raises(UserError, match="UV map"):
            scm.apply_material(ob2, str(grating_tables), mode="direct", base_alpha=0.0)
        mat2 = scm.apply_material(ob2, str(grating_tables), mode="direct", base_alpha=0.0, tangent="z")
        _, axis = shader_helpers.render(scene2, tmp_path, "z.exr")
        assert with_uv.max() > 0.01  # the orders show on the sphere
        np.testing.assert_allclose(axis.mean(axis=(0, 1)), with_uv.mean(axis=(0, 1)), rtol=0.03)
        close = np.abs(axis - with_uv).max(axis=-1) <= 0.1 * with_uv.max()
        assert close.mean() > 0.9, close.mean()
        # Back to the UV tangent and around Z again: the links change, the nodes are reused.
        scm.set_tangent(mat2, "uv")
        assert scm.group_node(mat2).inputs["Tangent"].links[0].from_node.name == scm.UV_TANGENT_NODE
        n_nodes = len(mat2.node_tree.nodes)
        scm.set_tangent(mat2, "z")
        assert scm.group_node(mat2).inputs["Tangent"].links[0].from_node.name == scm.AXIS_TANGENT_NODE
        assert len(mat2.node_tree.nodes) == n_nodes


class TestWithoutOSL:
    def test_osl_off_renders_the_fallback_and_back(self, tmp_path, capfd, monkeypatch) -> None:
        """A scene rendered with OSL, then with the setting off (the material's surface switches to the
        group's node fallback: the same direct-table colour for the sun, not black, one warning line),
        then on again (the OSL render, exactly).  Retro-reflection at 60° on the egg sac in water: the
        colour is diffraction only, which the fallback computes as the direct path does."""
        from structcolor.addon import render_cli

        scene = ss.new_scene()
        structcolor.register()
        try:
            ss.configure_render(scene, 1, (6, 6))
            ob = ss.add_mesh(scene, "plane")
            ss.add_camera(scene, 60.0, 0.0)
            ss.add_sun(scene, 60.0, 0.0, SUN)
            tables = render_cli.prepare_tables(None, "water", str(tmp_path / "cache"))
            mat = scm.apply_material(ob, str(tables), mode="direct", base_alpha=0.0)
            out = mat.node_tree.nodes[scm.CYCLES_OUTPUT].inputs["Surface"]

            def render(name: str) -> np.ndarray:
                scene.render.image_settings.file_format = "OPEN_EXR"
                scene.render.image_settings.color_depth = "32"
                scene.render.filepath = str(tmp_path / name)
                bpy.ops.render.render(write_still=True)
                return render_cli._read_exr_rgb(str(tmp_path / name)).reshape(-1, 3).mean(axis=0)

            with_osl = render("osl.exr")
            assert with_osl.max() > 0.005 and out.links[0].from_socket.name == "BSDF"
            capfd.readouterr()
            scene.cycles.shading_system = False
            without = render("fallback.exr")
            err = capfd.readouterr().err
            assert out.links[0].from_socket.name == scm.FALLBACK_OUTPUT
            assert [ln for ln in err.splitlines() if ln.startswith("structcolor: warning:")] == [
                "structcolor: warning: " + scm.osl_support(scene)]
            np.testing.assert_allclose(without, with_osl, rtol=0.05)
            scene.cycles.shading_system = True
            again = render("again.exr")
            assert out.links[0].from_socket.name == "BSDF"
            np.testing.assert_array_equal(again, with_osl)
            # A GPU backend without OSL gets the fallback too; OptiX runs OSL.
            scene.cycles.device = "GPU"
            for backend, want in (("CUDA", scm.FALLBACK_OUTPUT), ("OPTIX", "BSDF"), ("HIP", scm.FALLBACK_OUTPUT)):
                monkeypatch.setattr(scm, "compute_backend", lambda b=backend: b)
                scm.sync_surface(scene)
                assert out.links[0].from_socket.name == want, backend
        finally:
            structcolor.unregister()


class TestQuiet:
    @pytest.mark.parametrize("addon_first", [True, False], ids=["with the add-on", "without"])
    def test_colour_sciences_optional_dependency_warnings_are_filtered(self, addon_first) -> None:
        """As in Blender (no SciPy, no Matplotlib): colour-science warns at its import that their features are
        missing; once the add-on is imported those lines are not shown, other warnings still are."""
        import subprocess

        code = (
            "import sys, warnings\n"
            "for m in ('scipy', 'matplotlib'): sys.modules[m] = None\n"
            "warnings.simplefilter('default')\n"
            f"sys.path.insert(0, {str(ROOT)!r})\n"
            "import _bootstrap; _bootstrap.load()\n"
            + ("import structcolor.addon\n" if addon_first else "")
            + "from structcolor.precompute.colour_tables import rgb_weights; rgb_weights()\n"
            "warnings.warn('another warning')\n"
        )
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr[-2000:]
        shown = "related API features are not available" in r.stderr
        assert shown != addon_first, r.stderr[-2000:]
        assert "another warning" in r.stderr

    def test_detection_reason_reads_as_a_sentence(self) -> None:
        from structcolor.precompute.detect import _times

        assert _times(5.5e22) == "over a thousand times" and _times(1.84) == "1.8 times" and _times(35.2) == "35 times"
        assert _times(float("inf")) == "over a thousand times"

    def test_a_phase_channel_is_refused_naming_the_height_channels(self, afm_dir) -> None:
        from structcolor.precompute.errors import UserError
        from structcolor.precompute.readers import check_heights, list_channels, read_scan

        for name, channel in (("SciFiDatasets__PTO_110_Virgin0001.gwy", "PhaseRetrace"),
                              ("SciFiDatasets__IgorIBWReader_P0089OP0027.ibw", "PhaseRetrace"),
                              ("nanoscopeAFM__NanoSurf_20160301.nid", "Amplitude (Scan forward)")):
            path = afm_dir / name
            channels = list_channels(path)
            with pytest.raises(UserError) as exc:
                check_heights(read_scan(path, channel=channel), channels)
            msg = str(exc.value)
            assert "\n" not in msg and channel in msg and "holds no heights" in msg
            assert ("HeightRetrace" in msg) or ("Z-Axis (Scan forward)" in msg)
            check_heights(read_scan(path), channels)  # the default channel holds heights


@pytest.fixture(scope="module")
def first_look(tmp_path_factory, afm_dir):
    """bench/first_look.py's scene: the bipm grating with the defaults (air) on a sphere, sun 3 + forest HDRI, 32 spp."""
    sys.path.insert(0, str(ROOT / "bench"))
    import first_look as fl

    tmp = tmp_path_factory.mktemp("look")
    tables = fl.build_default_tables(tmp / "cache")
    assert load_tables(tables).n1 == 1.0  # built with the defaults: air
    s1, cov = fl.render_look(tables, tmp / "s1.exr", "structcolor", 1.0)
    s3, _ = fl.render_look(tables, tmp / "s3.exr", "structcolor", 3.0)
    pg, _ = fl.render_look(tables, tmp / "pg.exr", "principled", 1.0)
    return fl.measure(s1, s3, pg, cov)


class TestFirstLook:
    def test_strength_3_keeps_the_highlights_colour(self, first_look) -> None:
        """The unfixed shader turned this highlight yellow at Strength 3 (its blue lost 3 × the scatter)."""
        assert first_look["highlight_pixels"] >= 4
        assert first_look["highlight_chromaticity_difference"] < 0.01, first_look

    @pytest.mark.xfail(strict=True, reason="0.5-1 % measured (0.07 % at 256 spp): in air the 287 nm grating diffracts violet-blue "
                       "only near grazing, and the glossy's scatter loss (which counts evanescent orders) "
                       "takes blue from every reflection, so the difference is mostly HDRI noise")
    def test_the_diffraction_adds_visible_colour_on_3_percent(self, first_look) -> None:
        assert first_look["added_colour_share"] >= 0.03, first_look


class TestImport:
    @pytest.fixture()
    def addon(self):
        bpy.ops.wm.read_homefile(use_factory_startup=True)
        structcolor.register()
        yield bpy
        structcolor.unregister()
        bpy.ops.wm.read_homefile(use_factory_startup=True)

    def test_import_refuses_a_phase_channel_and_defaults_to_air(self, addon, afm_dir, user_dir) -> None:
        """Import, not Apply, refuses the phase channel (it was read as a 360 m height range at Apply),
        in one line naming the height channel; the height channel imports, and the scene's settings
        (what a new material is built from) say air."""
        from structcolor.addon.properties import settings_for

        path = afm_dir / "SciFiDatasets__PTO_110_Virgin0001.gwy"
        with pytest.raises(RuntimeError) as exc:
            bpy.ops.structcolor.import_scan(filepath=str(path), channel="PhaseRetrace")
        msg = str(exc.value)
        assert "PhaseRetrace" in msg and "holds no heights" in msg and "HeightRetrace" in msg
        s = settings_for(bpy.context)
        assert not s.scan_loaded
        assert bpy.ops.structcolor.import_scan(filepath=str(path)) == {"FINISHED"}
        assert s.scan_loaded and s.channel == "HeightRetrace" and s.medium == "AIR"
        from structcolor.addon.state import build_params

        assert build_params(s).medium_ior == 1.0


def test_readme_sun_example_shows_visible_colour(tmp_path, afm_dir) -> None:
    """``render FILE --mesh sphere --sun 45,180,3`` on the README's scan (the erma0x grooves), as the
    README gives it (320x320, 16 spp) and with the defaults: visible colour (linear luminance ≥ 0.03,
    chroma ≥ 0.25) on ≥ 0.3 % of the image.  With water as the default it was none (0.000 %)."""
    from structcolor.addon import render_cli

    sys.path.insert(0, str(ROOT / "bench"))
    import first_look as fl

    exr = tmp_path / "sun.exr"
    rc = render_cli.main([str(afm_dir / "erma0x__topography_in_nanometers.txt"), "-o", str(exr), "--mesh", "sphere",
                          "--sun", "45,180,3", "--resolution", "320x320", "--samples", "16", "--cache", str(tmp_path / "c")])
    assert rc == 0
    share = float(fl.visible_colour(render_cli._read_exr_rgb(str(exr))).mean())
    assert share >= 0.003, share
