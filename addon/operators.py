# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators: import a scan, build the tables, apply the material, presets.

Every operator works from scripts and ``blender -b``::

    bpy.ops.structcolor.import_scan(filepath="/scans/egg_sac.gwy", channel="Height")
    bpy.ops.structcolor.apply(material_name="structcolor")

Called from a script (``EXEC_DEFAULT``) or in background mode they run
synchronously.  Invoked from the UI, the table build runs in a background
thread under a modal timer: progress in the status bar, ESC cancels.
"""

from __future__ import annotations

import traceback
from pathlib import Path

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, StringProperty

from ..precompute.errors import UserError, os_error_line
from . import jobs, portable, state
from .properties import MATERIAL_MARKER, active_material, copy_settings, is_structcolor, settings_for
from .state import build_params, in_blender_terms as _in_blender_terms, load_scan_into, scan_spec

__all__ = ["classes", "load_scan_into", "MATERIAL_MARKER"]  # load_scan_into: from .state, MATERIAL_MARKER: from .properties


_active_job: jobs.TableJob | None = None


def _suffix_glob() -> str:
    from ..precompute.readers import supported_suffixes

    return ";".join(f"*{s}" for s in supported_suffixes())


class STRUCTCOLOR_OT_import_scan(bpy.types.Operator):
    """Import an AFM height scan (Gwyddion, Nanoscope, JPK, Igor, NID, MI, TIFF, NumPy, text) as the structcolor source"""

    bl_idname = "structcolor.import_scan"
    bl_label = "Import AFM Scan"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(name="File Path", subtype="FILE_PATH",
                             description="The scan file to read")  # type: ignore[valid-type]
    filter_glob: StringProperty(default="*", options={"HIDDEN"})  # type: ignore[valid-type]
    channel: StringProperty(name="Channel", default="",
                            description="Channel to read (case-insensitive); empty = the height/topography channel")  # type: ignore[valid-type]
    pixel_size_nm: FloatProperty(name="Pixel Size (nm)", default=0.0, min=0.0,
                                 description="Pixel size in nm for files without one (NumPy, text); 0 = from the file")  # type: ignore[valid-type]

    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        self.filter_glob = _suffix_glob()
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context: bpy.types.Context) -> set[str]:
        from ..precompute.readers import list_channels

        settings = settings_for(context)
        path = bpy.path.abspath(self.filepath)
        try:
            try:
                channels = list_channels(path)
            except UserError:
                if self.pixel_size_nm <= 0:
                    raise
                # plain arrays list their one channel only once they have a pixel size
                from ..precompute.readers import read_scan

                channels = [read_scan(path, pixel_size_m=self.pixel_size_nm * 1e-9).channel]
        except UserError as exc:
            self.report({"ERROR"}, _in_blender_terms(str(exc)))
            return {"CANCELLED"}
        chosen = ""
        if self.channel:
            match = [c for c in channels if c.lower() == self.channel.lower()]
            if not match:
                self.report({"ERROR"}, f"{Path(path).name} has no channel '{self.channel}' (channels: {', '.join(channels)})")
                return {"CANCELLED"}
            chosen = match[0]
        with state.suspended():
            settings.source = "FILE"
            settings.filepath = self.filepath
            settings.channels_csv = "\t".join(channels)
            if self.pixel_size_nm > 0:
                settings.pixel_size_nm = self.pixel_size_nm
            if not chosen:
                # the reader's default (the height channel), shown in the enum
                spec = scan_spec(settings)
                try:
                    hf = jobs.load_scan(spec.replace(channel=None))
                except UserError as exc:
                    settings.scan_loaded = False
                    settings.status = _in_blender_terms(str(exc))
                    self.report({"ERROR"}, settings.status)
                    return {"CANCELLED"}
                match = [c for c in channels if c.lower() == hf.channel.lower()]
                chosen = match[0] if match else channels[0]
                jobs.remember(spec.replace(channel=chosen), hf)
            settings.channel = chosen
        if not load_scan_into(settings, report=self.report):
            return {"CANCELLED"}
        found = (f"detected period {settings.detected_period_nm:.0f} nm" if settings.detected_period_nm > 0
                 else "no clear period, so the band stays as set")
        self.report({"INFO"}, f"structcolor: {settings.status}; {found}")
        return {"FINISHED"}


def _direct_step(value_nm: float) -> float:
    """The panel's Direct Δλ as apply_material takes it: below the range's minimum means the table (0)."""
    from .material import DIRECT_STEP_RANGE_NM

    return float(value_nm) if value_nm >= DIRECT_STEP_RANGE_NM[0] else 0.0


def _selected_meshes(context: bpy.types.Context) -> list[bpy.types.Object]:
    objs = list(getattr(context, "selected_objects", None) or [])
    active = getattr(context, "active_object", None)
    if not objs and active is not None:
        objs = [active]
    return [o for o in objs if o.type == "MESH"]


def _ensure_render(scene: bpy.types.Scene, setup: bool, report) -> bool:
    """Cycles with OSL on; switches to it when ``setup``, else reports how to."""
    cycles = getattr(scene, "cycles", None)
    ok = scene.render.engine == "CYCLES" and cycles is not None and bool(cycles.shading_system)
    if ok:
        pass
    elif not setup:
        if scene.render.engine != "CYCLES":
            report({"ERROR"}, f"the render engine is {scene.render.engine}, structcolor needs Cycles: set Render "
                   "Properties ▸ Render Engine to Cycles (or apply with 'Set Up Cycles + OSL' ticked)")
        else:
            report({"ERROR"}, "Open Shading Language is off: tick Render Properties ▸ Open Shading Language "
                   "(or apply with 'Set Up Cycles + OSL' ticked)")
        return False
    else:
        try:
            from .material import ensure_cycles_osl
        except ImportError:
            ensure_cycles_osl = None
        if ensure_cycles_osl is not None:
            ensure_cycles_osl(scene)
        else:
            scene.render.engine = "CYCLES"
            scene.cycles.shading_system = True
        report({"INFO"}, "switched the render engine to Cycles with Open Shading Language on")
    from .material import osl_support

    warn = osl_support(scene)
    if warn:
        report({"WARNING"}, warn)
    return True


def _unique_material_name(name: str) -> tuple[str, bool]:
    """``name`` if no material has it, else the first free ``name.NNN``; and whether it changed.

    A new structcolor material never takes over an existing one (ours or not):
    re-applying updates the *active* material instead (:class:`STRUCTCOLOR_OT_apply`).
    """
    if bpy.data.materials.get(name) is None:
        return name, False
    i = 1
    while bpy.data.materials.get(f"{name}.{i:03d}") is not None:
        i += 1
    return f"{name}.{i:03d}", True


class _TableBuild:
    """Shared by the precompute and apply operators: sync build or a modal background job."""

    _job: jobs.TableJob | None = None
    _timer = None

    def _inputs(self, context: bpy.types.Context):
        settings = settings_for(context)
        hf = jobs.load_scan(scan_spec(settings))
        params = build_params(settings)
        return settings, hf, params, float(settings.glossy_exponent)

    def _fail(self, exc: BaseException) -> set[str]:
        if isinstance(exc, UserError):
            self.report({"ERROR"}, _in_blender_terms(str(exc)))
        elif isinstance(exc, OSError):  # the system refused a file (disk full, permission): the path and why
            self.report({"ERROR"}, f"structcolor: {os_error_line(exc)}")
        else:
            traceback.print_exception(exc)
            self.report({"ERROR"}, f"structcolor: {type(exc).__name__}: {exc} (details in the system console)")
        return {"CANCELLED"}

    def _prepare(self, context: bpy.types.Context) -> bool:
        """Checks before the build (override); report and return False to stop."""
        return True

    def _finish(self, context: bpy.types.Context, folder: Path) -> set[str]:
        settings = settings_for(context)
        settings.table_dir = str(folder)
        settings.tables_ready = True
        try:
            with state.suspended():
                state.show_tables(settings, folder)
        except Exception as exc:  # previews are a nicety; never block the result
            traceback.print_exception(exc)
        if not settings.diffraction_visible:
            self.report({"WARNING"}, "no visible diffraction: the structure is too fine to diffract visible light "
                        "into this medium (only the specular and diffuse parts render)")
        return self._done(context, folder)

    def _done(self, context: bpy.types.Context, folder: Path) -> set[str]:
        return {"FINISHED"}

    def execute(self, context: bpy.types.Context) -> set[str]:
        try:
            if not self._prepare(context):
                return {"CANCELLED"}
            settings, hf, params, glossy = self._inputs(context)
            folder = jobs.build_sync(hf, params, glossy)
            settings.table_key = jobs.table_location(hf, params, glossy)[1]
            return self._finish(context, folder)
        except Exception as exc:
            return self._fail(exc)

    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        global _active_job
        if bpy.app.background or context.window is None:
            return self.execute(context)
        if _active_job is not None and not _active_job.done:
            self.report({"WARNING"}, "structcolor is already building tables (ESC in the viewport cancels)")
            return {"CANCELLED"}
        from ..precompute.tables import tables_up_to_date

        try:
            if not self._prepare(context):
                return {"CANCELLED"}
            settings, hf, params, glossy = self._inputs(context)
            folder, key = jobs.table_location(hf, params, glossy)
            settings.table_key = key
            if tables_up_to_date(folder, key):
                return self._finish(context, folder)
        except Exception as exc:
            return self._fail(exc)
        self._job = _active_job = jobs.TableJob(hf, params, glossy).start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _cleanup(self, context: bpy.types.Context) -> None:
        global _active_job
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        if context.area is not None:
            context.area.header_text_set(None)
        _active_job = None

    def modal(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        job = self._job
        assert job is not None
        if event.type == "ESC":
            job.cancel()
            self._cleanup(context)
            settings_for(context).status = "table build cancelled"
            self.report({"WARNING"}, "structcolor: table build cancelled")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        if not job.done:
            pct = int(100 * job.fraction)
            context.window_manager.progress_update(pct)
            text = f"structcolor: {job.message} {pct}%  (Esc to cancel)"
            if context.workspace is not None:
                context.workspace.status_text_set(text)
            if context.area is not None:
                context.area.header_text_set(text)
            return {"PASS_THROUGH"}
        self._cleanup(context)
        if job.error is not None:
            return self._fail(job.error)
        assert job.result is not None
        try:
            return self._finish(context, job.result)
        except Exception as exc:
            return self._fail(exc)


class STRUCTCOLOR_OT_precompute(_TableBuild, bpy.types.Operator):
    """Build (or load from the cache) the diffraction tables of the current scan and settings, and update the previews"""

    bl_idname = "structcolor.precompute"
    bl_label = "Build Tables"
    bl_options = {"REGISTER", "UNDO"}

    def _done(self, context: bpy.types.Context, folder: Path) -> set[str]:
        settings_for(context).status = f"tables ready in {folder}"
        self.report({"INFO"}, f"structcolor: tables ready ({folder.name})")
        return {"FINISHED"}


class STRUCTCOLOR_OT_apply(_TableBuild, bpy.types.Operator):
    """Build the diffraction tables if needed and give the selected meshes the structcolor material"""

    bl_idname = "structcolor.apply"
    bl_label = "Apply to Selected"
    bl_options = {"REGISTER", "UNDO"}

    material_name: StringProperty(name="Material Name", default="structcolor",
                                  description="Name of the material; an existing material of this name not made by "
                                  "structcolor is kept and a new name is used")  # type: ignore[valid-type]
    setup_render: BoolProperty(name="Set Up Cycles + OSL", default=True,
                               description="Switch the scene to Cycles with Open Shading Language if it is not "
                               "(otherwise stop with an error)")  # type: ignore[valid-type]

    def _prepare(self, context: bpy.types.Context) -> bool:
        meshes = _selected_meshes(context)
        if not meshes:
            self.report({"ERROR"}, "no mesh selected: select the meshes to give the structcolor material")
            return False
        no_uv = [o.name for o in meshes if not o.data.uv_layers]
        if len(no_uv) == len(meshes) and settings_for(context).tangent == "UV":
            self.report({"ERROR"}, f"{', '.join(no_uv)}: no UV map (the diffraction direction follows the UVs); "
                        "add one with Edit Mode ▸ UV ▸ Unwrap or Object Data Properties ▸ UV Maps ▸ +, "
                        "or set Grating Direction around an object axis")
            return False
        return _ensure_render(context.scene, self.setup_render, self.report)

    def _done(self, context: bpy.types.Context, folder: Path) -> set[str]:
        try:
            from .material import apply_material
        except ImportError as exc:
            self.report({"ERROR"}, f"structcolor: the material module is missing ({exc}); reinstall the extension")
            return {"CANCELLED"}
        settings = settings_for(context)
        meshes = _selected_meshes(context)
        skipped = [o.name for o in meshes if not o.data.uv_layers and settings.tangent == "UV"]
        current = active_material(context)
        if is_structcolor(current):
            name = current.name  # edit the active structcolor material in place
        else:
            name, renamed = _unique_material_name(self.material_name or "structcolor")
            if renamed and self.material_name in bpy.data.materials and not is_structcolor(bpy.data.materials[self.material_name]):
                self.report({"WARNING"}, f"a material '{self.material_name}' not made by structcolor exists; "
                            f"kept it and used '{name}'")
        mat = None
        for obj in meshes:
            if obj.name in skipped:
                continue
            mat = apply_material(
                obj,
                str(folder),
                name=name,
                lobes=int(settings.lobes),
                lobes_diffuse=int(settings.lobes_diffuse),
                mode=settings.spectral_mode,
                direct_spectral_step=_direct_step(settings.direct_step_nm),
                setup_render=self.setup_render,
                report=lambda level, msg: self.report({level}, msg),
                tangent=settings.tangent.lower(),
            )
            mat[MATERIAL_MARKER] = str(folder)  # also set by apply_material; ours either way
            name = mat.name
        if mat is not None:
            copy_settings(settings, mat.structcolor)  # the material keeps what it was built from
            settings = mat.structcolor
        if skipped:
            self.report({"WARNING"}, f"skipped {', '.join(skipped)}: no UV map (add one with Edit Mode ▸ UV ▸ Unwrap)")
        settings.status = f"applied '{name}' to {len(meshes) - len(skipped)} mesh(es)"
        self.report({"INFO"}, f"structcolor: {settings.status}")
        return {"FINISHED"}


class STRUCTCOLOR_OT_clear_cache(bpy.types.Operator):
    """Delete the cached diffraction tables that no material of this file uses (they are rebuilt on demand)"""

    bl_idname = "structcolor.clear_cache"
    bl_label = "Clear Cache"
    bl_options = {"REGISTER"}

    def execute(self, context: bpy.types.Context) -> set[str]:
        try:
            freed, kept = jobs.clear_cache(_tables_in_use())
        except OSError as exc:
            self.report({"ERROR"}, f"structcolor: {os_error_line(exc)}")
            return {"CANCELLED"}
        self.report({"INFO"}, f"structcolor: freed {jobs.human_size(freed)}"
                    + (f"; kept {kept} table set(s) used by this file" if kept else ""))
        return {"FINISHED"}


def _tables_in_use() -> set[Path]:
    """Table folders the materials of this file point at."""
    out = set()
    for mat in bpy.data.materials:
        if is_structcolor(mat):
            try:
                out.add(Path(bpy.path.abspath(str(mat[MATERIAL_MARKER]))).resolve())
            except (OSError, TypeError):
                pass
    return out


def _preset_items(self, context) -> list[tuple[str, str, str]]:
    from .presets import list_presets

    _preset_cache[:] = [(n, n + ("" if b else " (user)"), d) for n, d, b in list_presets()]
    return _preset_cache


_preset_cache: list[tuple[str, str, str]] = []


class STRUCTCOLOR_OT_preset_load(bpy.types.Operator):
    """Set the structcolor parameters from a preset (built-in or saved by you)"""

    bl_idname = "structcolor.preset_load"
    bl_label = "Load Preset"
    bl_options = {"REGISTER", "UNDO"}
    bl_property = "name"

    name: EnumProperty(name="Preset", items=_preset_items,
                       description="Which preset to load")  # type: ignore[valid-type]

    def execute(self, context: bpy.types.Context) -> set[str]:
        from .presets import load_preset

        settings = settings_for(context)
        try:
            with state.suspended():
                ignored = load_preset(settings, self.name)
        except UserError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        if ignored:
            self.report({"WARNING"}, f"preset '{self.name}': ignored {', '.join(ignored)}")
        if settings.source != "FILE":
            load_scan_into(settings, report=self.report)
        else:
            state.refresh_from_cache(settings)
        self.report({"INFO"}, f"structcolor: loaded preset '{self.name}'")
        return {"FINISHED"}


class STRUCTCOLOR_OT_preset_save(bpy.types.Operator):
    """Save the current structcolor parameters as a preset of your own"""

    bl_idname = "structcolor.preset_save"
    bl_label = "Save Preset"
    bl_options = {"REGISTER"}

    name: StringProperty(name="Name", default="My Preset",
                         description="Preset name (letters, digits, spaces)")  # type: ignore[valid-type]
    description: StringProperty(name="Description", default="",
                                description="Shown as the preset's tooltip")  # type: ignore[valid-type]
    overwrite: BoolProperty(name="Overwrite", default=False,
                            description="Replace a user preset of the same name")  # type: ignore[valid-type]

    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context: bpy.types.Context) -> set[str]:
        from .presets import save_preset

        try:
            path = save_preset(settings_for(context), self.name, self.description, self.overwrite)
        except UserError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        except OSError as exc:
            self.report({"ERROR"}, f"structcolor: preset '{self.name}': {os_error_line(exc)}")
            return {"CANCELLED"}
        settings_for(context).preset = self.name
        self.report({"INFO"}, f"structcolor: saved preset '{self.name}' to {path}")
        return {"FINISHED"}


class STRUCTCOLOR_OT_use_sample(bpy.types.Operator):
    """Use a built-in synthetic scan (egg-sac-like folds or a grating) as the source"""

    bl_idname = "structcolor.use_sample"
    bl_label = "Use Built-In Sample"
    bl_options = {"REGISTER", "UNDO"}

    source: EnumProperty(name="Sample", items=(("EGG_SAC", "Egg Sac", "Egg-sac-like folds, μ 230 nm"),
                                               ("GRATING", "Grating", "Sinusoidal grating of the Grating Period")),
                         description="Which built-in sample")  # type: ignore[valid-type]

    def execute(self, context: bpy.types.Context) -> set[str]:
        settings = settings_for(context)
        with state.suspended():
            settings.source = self.source
            settings.channels_csv = ""
        return {"FINISHED"} if load_scan_into(settings, report=self.report) else {"CANCELLED"}


classes = (
    STRUCTCOLOR_OT_import_scan,
    STRUCTCOLOR_OT_precompute,
    STRUCTCOLOR_OT_apply,
    STRUCTCOLOR_OT_preset_load,
    STRUCTCOLOR_OT_preset_save,
    STRUCTCOLOR_OT_use_sample,
    STRUCTCOLOR_OT_clear_cache,
) + portable.classes  # pack / unpack / relocate tables (issue 7)
