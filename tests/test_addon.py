"""The add-on in the bpy module: registration, operators headless, presets, background jobs."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import structcolor  # noqa: E402  (imported by conftest as the package)
from structcolor.addon import jobs, operators, presets, previews  # noqa: E402
from structcolor.precompute.errors import UserError  # noqa: E402
from structcolor.precompute.params import BuildParams  # noqa: E402
from structcolor.precompute.synthetic import sinusoidal_grating  # noqa: E402

CHIP = "SciFiDatasets__GwiddionReader_chip.gsf"


pytestmark = pytest.mark.usefixtures("user_dir")


@pytest.fixture()
def blender():
    """Factory scene with the add-on registered; unregistered afterwards."""
    bpy.ops.wm.read_homefile(use_factory_startup=True)
    structcolor.register()
    yield bpy
    structcolor.unregister()
    bpy.ops.wm.read_homefile(use_factory_startup=True)


def _empty_scene() -> None:
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)


def _plane(name: str = "Patch", uv: bool = True) -> bpy.types.Object:
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    ob = bpy.context.active_object
    ob.name = name
    if not uv:
        while ob.data.uv_layers:
            ob.data.uv_layers.remove(ob.data.uv_layers[0])
    return ob


def _grating_settings() -> "bpy.types.PropertyGroup":
    s = bpy.context.scene.structcolor
    assert bpy.ops.structcolor.use_sample(source="GRATING") == {"FINISHED"}
    s.resolution = "256"
    return s


class TestRegister:
    def test_register_unregister_twice(self, blender) -> None:
        structcolor.unregister()
        for _ in range(2):
            assert not hasattr(bpy.types.Scene, "structcolor")
            assert not hasattr(bpy.types, "STRUCTCOLOR_PT_material")
            structcolor.register()
            assert hasattr(bpy.types.Scene, "structcolor")
            assert hasattr(bpy.types, "STRUCTCOLOR_PT_material")
            assert hasattr(bpy.types, "STRUCTCOLOR_PT_node_previews")
            assert bpy.ops.structcolor.apply.idname() == "STRUCTCOLOR_OT_apply"
            structcolor.unregister()
        assert not hasattr(bpy.types, "STRUCTCOLOR_OT_apply")
        assert previews._collection is None
        handlers = [h for lst in (bpy.app.handlers.depsgraph_update_post, bpy.app.handlers.render_pre) for h in lst]
        assert not any(getattr(h, "__module__", "").startswith("structcolor") for h in handlers)
        structcolor.register()  # the fixture unregisters

    def test_register_is_idempotent(self, blender) -> None:
        structcolor.register()  # second call: no "already registered" error
        assert hasattr(bpy.types.Scene, "structcolor")

    def test_operator_docstrings_are_tooltips(self, blender) -> None:
        for cls in operators.classes:
            assert cls.__doc__ and len(cls.__doc__) > 20, cls.__name__
            base = {p.identifier for p in bpy.types.Operator.bl_rna.properties}
            for prop in cls.bl_rna.properties:
                if prop.identifier in base or prop.identifier == "filter_glob":
                    continue
                assert prop.description, f"{cls.__name__}.{prop.identifier} has no description"


class TestImportScan:
    def test_gsf(self, blender, afm_dir: Path) -> None:
        path = afm_dir / CHIP
        if not path.is_file():
            pytest.skip(f"no {CHIP}")
        assert bpy.ops.structcolor.import_scan(filepath=str(path)) == {"FINISHED"}
        s = bpy.context.scene.structcolor
        assert s.scan_loaded and s.source == "FILE"
        assert (s.scan_rows, s.scan_cols) == (300, 300)
        assert s.scan_pixel_x_nm > 0 and s.detected_period_nm > 0
        assert s.use_detected_period and s.period_mean_nm == pytest.approx(s.detected_period_nm, rel=1e-5)
        assert s.channel == "Topography"
        assert previews.IMAGES["height"].shape[2] == 3

    def test_npy_needs_pixel_size(self, blender, tmp_path: Path) -> None:
        path = tmp_path / "scan.npy"
        hf = sinusoidal_grating(1e-6, 100e-9, size_px=128)
        np.save(path, hf.heights_m)
        with pytest.raises(RuntimeError, match="set Pixel Size"):
            bpy.ops.structcolor.import_scan(filepath=str(path))
        assert not bpy.context.scene.structcolor.scan_loaded
        px_nm = hf.pixel_size_m[1] * 1e9
        assert bpy.ops.structcolor.import_scan(filepath=str(path), pixel_size_nm=px_nm) == {"FINISHED"}
        s = bpy.context.scene.structcolor
        assert s.detected_period_nm == pytest.approx(1000.0, rel=0.02)

    def test_no_clear_period_keeps_the_preset_band_and_says_why(self, blender, tmp_path: Path) -> None:
        """A scan of 1/f² noise: no period, the preset's μ and σ stay, the panel shows the reason."""
        from structcolor.addon import panels

        rng = np.random.default_rng(3)
        f = np.hypot(np.fft.fftfreq(128)[:, None], np.fft.fftfreq(128)[None, :])
        f[0, 0] = 1.0
        noise = np.fft.ifft2((rng.normal(size=(128, 128)) + 1j * rng.normal(size=(128, 128))) / f).real
        path = tmp_path / "noise.npy"
        np.save(path, noise / noise.std() * 5e-9)
        s = bpy.context.scene.structcolor
        mu, sigma = s.period_mean_nm, s.period_std_nm
        assert bpy.ops.structcolor.import_scan(filepath=str(path), pixel_size_nm=10.0) == {"FINISHED"}
        assert s.scan_loaded and s.detected_period_nm == 0.0 and not s.use_detected_period
        assert (s.period_mean_nm, s.period_std_nm) == (mu, sigma)
        assert s.detected_reason.startswith("no clear period") and 0.0 <= s.detected_confidence < 0.5

        class Recorder:
            """Stands in for a UILayout: records label texts, accepts everything else."""

            def __init__(self, texts: list[str]) -> None:
                self.texts = texts

            def label(self, text: str = "", **_kw) -> None:
                self.texts.append(text)

            def __getattr__(self, _name):
                return lambda *a, **k: Recorder(self.texts)

            def __setattr__(self, name, value):
                object.__setattr__(self, name, value)

        texts: list[str] = []
        panels.draw_scan(Recorder(texts), bpy.context)
        assert "No clear period in the scan: the preset's band is kept" in texts
        assert any(t.startswith("no clear period between") for t in texts)

    def test_unreadable_file_reports_reader_message(self, blender, tmp_path: Path) -> None:
        path = tmp_path / "broken.gwy"
        path.write_bytes(b"GWYP" + b"\x00garbage" * 10)
        with pytest.raises(RuntimeError, match="broken.gwy"):
            bpy.ops.structcolor.import_scan(filepath=str(path))

    def test_missing_file(self, blender, tmp_path: Path) -> None:
        with pytest.raises(RuntimeError, match="no such file"):
            bpy.ops.structcolor.import_scan(filepath=str(tmp_path / "nope.gsf"))

    def test_unknown_channel_lists_channels(self, blender, afm_dir: Path) -> None:
        path = afm_dir / CHIP
        if not path.is_file():
            pytest.skip(f"no {CHIP}")
        with pytest.raises(RuntimeError, match="Topography"):
            bpy.ops.structcolor.import_scan(filepath=str(path), channel="Phase")


class TestApply:
    def test_apply_to_uv_mesh_and_reapply_from_cache(self, blender) -> None:
        _empty_scene()
        ob = _plane()
        s = _grating_settings()
        assert bpy.ops.structcolor.apply() == {"FINISHED"}
        mat = ob.active_material
        assert mat is not None and mat.name == "structcolor"
        assert Path(mat[operators.MATERIAL_MARKER]).is_dir()
        assert bpy.context.scene.render.engine == "CYCLES" and bpy.context.scene.cycles.shading_system
        assert s.tables_ready and Path(s.table_dir, "manifest.json").is_file()
        stamp = os.stat(Path(s.table_dir, "manifest.json")).st_mtime_ns
        assert "spectrum" in previews.IMAGES
        # unchanged inputs: the cache answers, nothing is rebuilt, no .001 copy
        assert bpy.ops.structcolor.apply() == {"FINISHED"}
        assert os.stat(Path(s.table_dir, "manifest.json")).st_mtime_ns == stamp
        assert [m.name for m in bpy.data.materials if m.name.startswith("structcolor")] == ["structcolor"]
        # The direct path's Δλ knob reaches the shader: table (0) below 0.5 nm, the fixed step above.
        from structcolor.addon.material import script_node

        assert script_node(mat).inputs["DirectSpectralStep"].default_value == 0.0
        # From now on the panel (and Apply) edit the material's own settings.
        from structcolor.addon.properties import settings_for

        s = settings_for(bpy.context)
        assert s == mat.structcolor and s.tables_ready
        s.direct_step_nm = 10.0
        assert bpy.ops.structcolor.apply() == {"FINISHED"}
        assert script_node(ob.active_material).inputs["DirectSpectralStep"].default_value == 10.0
        s.direct_step_nm = 0.2
        assert bpy.ops.structcolor.apply() == {"FINISHED"}
        assert script_node(ob.active_material).inputs["DirectSpectralStep"].default_value == 0.0

    def test_existing_foreign_material_is_not_overwritten(self, blender) -> None:
        _empty_scene()
        mine = bpy.data.materials.new("structcolor")
        mine.diffuse_color = (0.1, 0.2, 0.3, 1.0)
        ob = _plane()
        _grating_settings()
        assert bpy.ops.structcolor.apply() == {"FINISHED"}
        assert ob.active_material.name == "structcolor.001"
        assert operators.MATERIAL_MARKER not in mine
        assert mine.node_tree is None or not any(n.type == "GROUP" for n in mine.node_tree.nodes)
        assert tuple(mine.diffuse_color) == pytest.approx((0.1, 0.2, 0.3, 1.0))

    def test_mesh_without_uv_is_an_error(self, blender) -> None:
        _empty_scene()
        _plane("NoUV", uv=False)
        _grating_settings()
        with pytest.raises(RuntimeError, match=r"NoUV: no UV map.*Unwrap"):
            bpy.ops.structcolor.apply()
        assert bpy.data.objects["NoUV"].active_material is None

    def test_nothing_selected_is_an_error(self, blender) -> None:
        _empty_scene()
        _grating_settings()
        with pytest.raises(RuntimeError, match="no mesh selected"):
            bpy.ops.structcolor.apply()

    def test_cycles_not_active_without_setup_is_an_error(self, blender) -> None:
        _empty_scene()
        _plane()
        _grating_settings()
        bpy.context.scene.render.engine = "BLENDER_EEVEE"
        with pytest.raises(RuntimeError, match="Render Engine to Cycles"):
            bpy.ops.structcolor.apply(setup_render=False)

    def test_osl_off_without_setup_is_an_error(self, blender) -> None:
        _empty_scene()
        _plane()
        _grating_settings()
        bpy.context.scene.render.engine = "CYCLES"
        bpy.context.scene.cycles.shading_system = False
        with pytest.raises(RuntimeError, match="Open Shading Language"):
            bpy.ops.structcolor.apply(setup_render=False)

    def test_no_scan_is_an_error(self, blender) -> None:
        _empty_scene()
        _plane()
        with pytest.raises(RuntimeError, match="import one"):
            bpy.ops.structcolor.apply()

    def test_bad_band_is_an_error(self, blender) -> None:
        _empty_scene()
        _plane()
        s = _grating_settings()
        s.use_detected_period = False
        s.period_mean_nm, s.period_std_nm = 500.0, 600.0
        with pytest.raises(RuntimeError, match="Period Spread"):
            bpy.ops.structcolor.precompute()

    def test_precompute_fills_previews(self, blender) -> None:
        s = _grating_settings()
        assert bpy.ops.structcolor.precompute() == {"FINISHED"}
        assert s.tables_ready and s.diffraction_visible and s.band_text
        spec = previews.IMAGES["spectrum"]
        assert spec.shape == (128, 128, 3) and spec.max() > 0.5
        # a parameter change makes the previews stale; changing it back finds the cache
        before = s.material_ior
        s.material_ior = 1.7
        assert not s.tables_ready
        s.material_ior = before
        assert s.tables_ready


class _FakeLayout:
    """Stands in for ``UILayout``: checks every ``prop`` names a real property, records operators."""

    def __init__(self, log: list) -> None:
        self.log = log
        self.enabled = True
        self.use_property_split = False
        self.scale_y = 1.0

    def prop(self, data, name: str, **kw) -> None:
        assert name in data.bl_rna.properties, f"no property {name}"
        self.log.append(("prop", name))

    def operator(self, idname: str, **kw):
        mod, op = idname.split(".")
        assert hasattr(getattr(bpy.ops, mod), op), idname
        self.log.append(("operator", idname))
        return type("Props", (), {})()

    def operator_menu_enum(self, idname: str, prop: str, **kw) -> None:
        self.operator(idname)

    def label(self, **kw) -> None:
        self.log.append(("label", kw.get("text", "")))

    def template_icon(self, **kw) -> None:
        self.log.append(("icon", kw["icon_value"]))

    def row(self, **kw) -> "_FakeLayout":
        return _FakeLayout(self.log)

    column = box = row


class TestPanels:
    def test_every_section_draws(self, blender, afm_dir: Path) -> None:
        from types import SimpleNamespace

        from structcolor.addon import panels

        ctx = SimpleNamespace(scene=bpy.context.scene, space_data=None)
        s = bpy.context.scene.structcolor
        for step in ("empty", "scan", "custom"):
            if step == "scan":
                _grating_settings()
                bpy.ops.structcolor.precompute()
            if step == "custom":
                s.medium = "CUSTOM"
                s.source = "FILE"
            log: list = []
            for draw in (panels.draw_main, panels.draw_scan, panels.draw_band, panels.draw_optics,
                         panels.draw_quality, panels.draw_previews, panels.draw_farm):
                draw(_FakeLayout(log), ctx)
            assert ("operator", "structcolor.apply") in log
        assert ("prop", "medium_ior_custom") in log
        assert ("operator", "structcolor.pack_tables") in log
        # The panel says which light path is active and why.
        assert any(entry[0] == "label" and entry[1].startswith("Now: ") for entry in log), [e for e in log if e[0] == "label"]

    def test_panels_in_both_spaces(self, blender) -> None:
        spaces = {(c.bl_space_type, getattr(c, "bl_category", None)) for c in __import__(
            "structcolor.addon.panels", fromlist=["classes"]).classes}
        assert ("PROPERTIES", None) in spaces and ("NODE_EDITOR", "structcolor") in spaces


class _FakeWM:
    def __init__(self) -> None:
        self.calls: list = []

    def progress_update(self, value: int) -> None:
        self.calls.append(("update", value))

    def progress_end(self) -> None:
        self.calls.append(("end",))

    def event_timer_remove(self, timer) -> None:
        self.calls.append(("timer_remove",))


class _FakeWorkspace:
    def __init__(self) -> None:
        self.texts: list = []

    def status_text_set(self, text) -> None:
        self.texts.append(text)


class _ModalProbe(operators._TableBuild):
    """The modal mixin outside Blender's operator machinery (no window in the bpy module)."""

    def __init__(self) -> None:
        self.reports: list = []

    def report(self, level, message) -> None:
        self.reports.append((set(level), message))


class TestModal:
    def _run(self, blender, events: list[str]) -> tuple[set, _ModalProbe, object]:
        from types import SimpleNamespace

        s = bpy.context.scene.structcolor
        s.source, s.grating_period_nm, s.resolution = "GRATING", 1370.0, "256"
        hf = jobs.load_scan(structcolor.addon.properties.scan_spec(s))
        params = structcolor.addon.properties.build_params(s)
        op = _ModalProbe()
        op._job = jobs.TableJob(hf, params, float(s.glossy_exponent)).start()
        op._timer = object()
        ctx = SimpleNamespace(window_manager=_FakeWM(), workspace=_FakeWorkspace(), area=None, scene=bpy.context.scene)
        result = {"RUNNING_MODAL"}
        for _ in range(600):
            ev = SimpleNamespace(type=events.pop(0) if events else "TIMER")
            result = op.modal(ctx, ev)
            if result != {"PASS_THROUGH"}:
                break
            import time

            time.sleep(0.02)
        return result, op, ctx

    def test_timer_polls_until_done_then_cleans_up(self, blender) -> None:
        result, op, ctx = self._run(blender, ["MOUSEMOVE"])
        assert result == {"FINISHED"}
        assert ("end",) in ctx.window_manager.calls and ("timer_remove",) in ctx.window_manager.calls
        assert ctx.workspace.texts[-1] is None  # status text cleared
        assert bpy.context.scene.structcolor.tables_ready
        assert operators._active_job is None

    def test_escape_cancels(self, blender) -> None:
        result, op, ctx = self._run(blender, ["ESC"])
        assert result == {"CANCELLED"}
        assert op._job.done and ("end",) in ctx.window_manager.calls
        assert any("cancelled" in m for _, m in op.reports)


class TestPresets:
    def test_builtin_presets_load(self, blender) -> None:
        s = bpy.context.scene.structcolor
        for name in presets.BUILTIN:
            assert bpy.ops.structcolor.preset_load(name=name) == {"FINISHED"}
            assert s.preset == name
        assert bpy.ops.structcolor.preset_load(name="Egg Sac in Water") == {"FINISHED"}
        assert (s.period_mean_nm, s.period_std_nm, s.filter) == (230.0, 72.0, "ideal")
        assert s.layers_sigma_per_um == pytest.approx(0.41)
        assert (s.glossy_exponent, s.medium, s.use_detected_period) == (500.0, "WATER", False)
        assert s.source == "EGG_SAC" and s.scan_loaded  # no scan of the user's: the built-in sample
        assert bpy.ops.structcolor.preset_load(name="Egg Sac in Air") == {"FINISHED"}
        assert s.medium == "AIR"

    def test_air_preset_says_what_the_medium_limits(self, blender) -> None:
        """Egg sac in air: the band's long periods still reach blue at oblique light; the panel says so."""
        from types import SimpleNamespace

        from structcolor.addon import panels

        s = bpy.context.scene.structcolor
        bpy.ops.structcolor.preset_load(name="Egg Sac in Air")
        s.resolution = "256"
        assert bpy.ops.structcolor.precompute() == {"FINISHED"}
        assert s.diffraction_visible and s.reach_text.startswith("Only λ ≤ "), s.reach_text
        log: list = []
        panels.draw_main(_FakeLayout(log), SimpleNamespace(scene=bpy.context.scene, space_data=None))
        assert ("label", s.reach_text.split(";")[0]) in log
        # In water every visible wavelength reaches: no notice.
        bpy.ops.structcolor.preset_load(name="Egg Sac in Water")
        s.resolution = "256"
        assert bpy.ops.structcolor.precompute() == {"FINISHED"}
        assert s.reach_text == ""

    def test_egg_sac_preset_keeps_the_users_scan(self, blender, afm_dir: Path) -> None:
        path = afm_dir / CHIP
        if not path.is_file():
            pytest.skip(f"no {CHIP}")
        bpy.ops.structcolor.import_scan(filepath=str(path))
        bpy.ops.structcolor.preset_load(name="Egg Sac in Water")
        assert bpy.context.scene.structcolor.source == "FILE"

    def test_user_preset_round_trip(self, blender, user_dir: Path) -> None:
        s = bpy.context.scene.structcolor
        s.filter, s.coherence_um, s.medium = "butterworth", 12.5, "CUSTOM"
        s.medium_ior_custom = 1.47
        assert bpy.ops.structcolor.preset_save(name="My Oil", description="oil") == {"FINISHED"}
        assert (user_dir / "presets" / "My_Oil.json").is_file()
        with pytest.raises(RuntimeError, match="exists"):
            bpy.ops.structcolor.preset_save(name="My Oil")
        with pytest.raises(RuntimeError, match="built in"):
            bpy.ops.structcolor.preset_save(name="Plain Grating")
        bpy.ops.structcolor.preset_load(name="Plain Grating")
        assert s.filter == "gaussian"
        assert bpy.ops.structcolor.preset_load(name="My Oil") == {"FINISHED"}
        assert (s.filter, s.medium) == ("butterworth", "CUSTOM")
        assert s.coherence_um == pytest.approx(12.5) and s.medium_ior_custom == pytest.approx(1.47)
        assert ("My Oil", "oil", False) in presets.list_presets()


class TestJobs:
    def test_background_job_builds_then_cache_hits(self) -> None:
        hf = sinusoidal_grating(1e-6, 100e-9, size_px=128)
        params = BuildParams(resolution=64, direct_resolution=32, medium_ior=1.0)
        job = jobs.TableJob(hf, params, 500.0).start()
        job._thread.join(60)
        assert job.done and job.error is None and job.result is not None
        assert (job.result / "manifest.json").is_file()
        assert jobs.build_sync(hf, params, 500.0, progress=lambda f, m: pytest.fail("rebuilt")) == job.result

    def test_cancel_stops_the_build_and_writes_nothing(self) -> None:
        hf = sinusoidal_grating(0.8e-6, 100e-9, size_px=128)
        params = BuildParams(resolution=64, direct_resolution=32, medium_ior=1.0)
        job = jobs.TableJob(hf, params, 300.0)
        job._cancel.set()  # cancelled before the first progress report
        job.start()
        job._thread.join(60)
        assert job.done and isinstance(job.error, jobs.Cancelled)
        folder, _ = jobs.table_location(hf, params, 300.0)
        assert not folder.exists()

    def test_glossy_exponent_changes_the_folder(self) -> None:
        hf = sinusoidal_grating(1e-6, 100e-9, size_px=64)
        a, key_a = jobs.table_location(hf, BuildParams(), 500.0)
        b, key_b = jobs.table_location(hf, BuildParams(), 100.0)
        # The exponent shapes the direct-light table, so it is part of the cache key.
        assert a != b and key_a != key_b

    def test_user_folder_outside_an_extension(self, monkeypatch: pytest.MonkeyPatch) -> None:
        monkeypatch.delenv(jobs.ENV_USER_DIR)
        path = jobs.user_folder("tables")
        assert path.is_dir() and "structcolor" in str(path)

    def test_scan_spec_without_file_is_a_user_error(self) -> None:
        with pytest.raises(UserError, match="import one"):
            jobs.load_scan(jobs.ScanSpec())


class TestPreviewImages:
    def test_spectrum_rgb_log_scale(self) -> None:
        s = np.zeros((512, 512))
        s[300, 200] = 1e6
        s[10, 10] = 1.0
        img = previews.spectrum_rgb(s)
        assert img.shape == (128, 128, 3) and img.dtype == np.float32
        assert img.max() == pytest.approx(1.0) and img.min() == 0.0

    def test_height_rgb_marks_invalid(self) -> None:
        h = np.random.default_rng(1).normal(size=(64, 64))
        h[0, 0] = np.nan
        img = previews.height_rgb(h)
        assert img.shape == (64, 64, 3)
        assert tuple(img[0, 0]) == pytest.approx((0.4, 0.0, 0.0))

    def test_slice_preview_is_the_precompute_slice_tone_mapped_once(self, tmp_path: Path) -> None:
        """The preview shows precompute's 8-bit slice as is (it used to run a second tone map and sRGB curve over it)."""
        from structcolor.precompute.slices import slice_image
        from structcolor.precompute.tables import build_tables, load_tables, write_tables

        hf = sinusoidal_grating(1e-6, 100e-9, size_px=64)
        write_tables(build_tables(hf, BuildParams(resolution=32, direct_resolution=32, medium_ior=1.0)), tmp_path / "t")
        tables = load_tables(tmp_path / "t")
        previews.draw_tables(tables, 30.0)
        shown = previews.IMAGES["slice"]
        want = slice_image(tables, 30.0, 0.0, size=previews.PREVIEW_PX)
        assert shown.shape == want.shape and want.max() > 0
        assert np.array_equal(np.round(shown * 255.0).astype(np.uint8), want)


class TestState:
    def test_suspended_nests_and_ends_on_an_error(self) -> None:
        from structcolor.addon import state

        assert not state.updates_suspended()
        with state.suspended():
            with state.suspended():
                assert state.updates_suspended()
            assert state.updates_suspended()
            with pytest.raises(RuntimeError), state.suspended():
                raise RuntimeError("a failed batch edit")
            assert state.updates_suspended()
        assert not state.updates_suspended()

    def test_no_cycle_between_properties_operators_previews(self) -> None:
        """previews draws (imports no add-on module); properties and state never import operators or panels."""
        import ast

        def addon_imports(name: str) -> set[str]:
            tree = ast.parse((Path(structcolor.__file__).parent / "addon" / f"{name}.py").read_text())
            out = set()
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and node.level == 1:
                    out |= {node.module} if node.module else {a.name for a in node.names}
            return out

        assert addon_imports("previews") == set()
        assert not addon_imports("state") & {"properties", "operators", "panels"}
        assert not addon_imports("properties") & {"operators", "previews", "panels"}
