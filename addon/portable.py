# SPDX-License-Identifier: GPL-3.0-or-later
"""Portable .blend files, the add-on side: the diffraction tables travel with the file.

* **folder** (default): on save the table folder is copied next to the .blend,
  ``//structcolor_tables/<cache_key[:16]>/``, and the script node holds ``//``
  paths into it (the material records the folder as ``structcolor_tables_rel``).
  Ship the .blend and the folder; a farm node needs no add-on and no Python.
* **packed** (``structcolor.pack_tables``): the EXRs are packed into the .blend
  as image datablocks (raw file bytes, ``structcolor_table:<key16>/<file>``),
  the manifest as a text datablock; at load they are written to a per-user
  temporary folder keyed by the cache key.  Ship the .blend alone; the node
  needs the add-on or scripts allowed (``blender -b -y``).  Without either the
  saved file's guard makes the render fail instead of rendering magenta
  (:func:`.resolver.apply_guard`).

This module copies, packs and unpacks the tables, writes the
:mod:`.resolver` source into the file as the registered text
``structcolor_resolve.py``, and holds the handlers and operators.  What must
run where the file is opened (finding the tables, the render check, the
guard) is :mod:`.resolver`, the code the .blend carries; its public names are
re-exported here.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import bpy

from ..precompute.atomic import replace_folder
from ..precompute.params import PARAMS, cli_options
from . import resolver
from .resolver import (  # noqa: F401  (re-exported: the add-on's and the tests' one entry point)
    ENV_UNPACK_DIR,
    FOLDER,
    GUARD_TEXT,
    IMG_PREFIX,
    MANIFEST_PREFIX,
    PROP_GUARD,
    PROP_KEY,
    PROP_PACK,
    PROP_REBUILD,
    PROP_REL,
    PROP_TABLES,
    TEXT_NAME,
    _blend_dir,
    _complete,
    _file_names,
    _guard_pre,
    _key16,
    _key_of,
    _log,
    _manifest_text,
    _materials,
    _packed_images,
    _point_nodes,
    _read_manifest,
    apply_guard,
    check_render,
    check_render_after,
    current_dir,
    extract_packed,
    lift_guard,
    missing_tables,
    rebuild_hint,
    resolve_all,
    resolve_material,
    unpack_root,
)

__all__ = [
    "resolve_all",
    "resolve_material",
    "missing_tables",
    "check_render",
    "check_render_after",
    "collect",
    "pack",
    "unpack",
    "ensure_resolver_text",
    "rebuild_hint",
    "apply_guard",
    "lift_guard",
    "on_apply",
    "register_handlers",
    "unregister_handlers",
    "classes",
    "FOLDER",
    "TEXT_NAME",
    "GUARD_TEXT",
]


# ----------------------------------------------------------------------------- writing (add-on side)


def on_apply(mat, table_dir, manifest: dict) -> None:
    """Called by ``apply_material``: record the cache key and the rebuild line on the material."""
    key = str(manifest.get("cache_key", ""))
    if mat.get(PROP_KEY) != key:
        mat[PROP_KEY] = key
        if PROP_REL in mat.keys():
            del mat[PROP_REL]  # other tables now; the folder is copied again on save
    options, extra = _rebuild_options(manifest)
    mat[PROP_REBUILD] = rebuild_hint(manifest, key, options=options, extra=extra)


def _rebuild_options(manifest: dict) -> tuple[list[str], list[str]]:
    """The build options (``params.cli_options``) and panel-only settings that rebuild ``manifest``'s tables.

    μ and σ come from the band when the scan's period was detected, so the line pins what was detected.
    """
    params = dict(manifest.get("params", {}))
    band = manifest.get("band", {})
    for field in ("period_mean_m", "period_std_m"):
        if params.get(field) is None and band.get(field) is not None:
            params[field] = band[field]
    extra = [f"{p.label} {params[f]:g}" if isinstance(params[f], float) else f"{p.label} {params[f]}"
             for f, p in PARAMS.items()
             if p.flag is None and f in params and params[f] is not None and params[f] != p.default]
    return cli_options(params, explicit=True), extra


def _source_dir(mat) -> tuple[Path, dict]:
    """The complete table folder of ``mat`` on this machine (resolving it first); raises OSError if none."""
    key = _key_of(mat)
    d = current_dir(mat)
    if d is None or not _complete(d, key):
        d = resolve_material(mat)
    if d is None:
        raise OSError(f"material '{mat.name}': its table folder is missing (see the warning above)")
    manifest = _read_manifest(d)
    if key and mat.get(PROP_KEY) != key:
        mat[PROP_KEY] = key
    return d, manifest


def _copy_folder(src: Path, dest: Path, manifest: dict) -> None:
    """Copy one table folder next to the .blend through the tables' own crash-safe swap."""

    def fill(tmp: Path) -> None:
        for name in _file_names(manifest) + ["manifest.json"]:
            shutil.copy2(src / name, tmp / name)

    replace_folder(dest, fill)


def collect(blend_path: str | None = None, mats=None, report=None) -> list[Path]:
    """Copy each material's tables to ``<blend dir>/structcolor_tables/<key16>/``; record ``//`` paths."""
    base = _blend_dir(blend_path)
    if base is None:
        raise OSError("the .blend is not saved yet: save it first (the tables go next to it)")
    done = []
    for mat in mats if mats is not None else _materials():
        src, manifest = _source_dir(mat)
        key = str(manifest["cache_key"])
        rel = f"//{FOLDER}/{_key16(key)}"
        dest = base / FOLDER / _key16(key)
        if src.resolve() != dest.resolve() and not _complete(dest, key):
            dest.parent.mkdir(parents=True, exist_ok=True)
            _copy_folder(src, dest, manifest)
        mat[PROP_REL] = rel
        _point_nodes(mat, dest, manifest, rel=rel)
        done.append(dest)
    return done


def pack(mats=None) -> list[str]:
    """Pack each material's tables into the .blend (EXRs as packed images, manifest as a text)."""
    keys = []
    for mat in mats if mats is not None else _materials():
        src, manifest = _source_dir(mat)
        key = str(manifest["cache_key"])
        have = _packed_images(key)
        for name in _file_names(manifest):
            img = have.get(name)
            if img is not None and img.packed_file is not None:
                continue
            if img is not None:
                bpy.data.images.remove(img)
            img = bpy.data.images.load(str(src / name), check_existing=False)
            img.name = f"{IMG_PREFIX}{_key16(key)}/{name}"
            img.pack()
            img.use_fake_user = True
            img["structcolor_key"] = key
        t = _manifest_text(key) or bpy.data.texts.new(f"{MANIFEST_PREFIX}{_key16(key)}.json")
        t.from_string(json.dumps(manifest, indent=2))
        t.use_fake_user = True
        mat[PROP_PACK] = 1
        keys.append(key)
    ensure_resolver_text()
    return keys


def unpack(mats=None, directory: str | None = None, remove: bool = True) -> list[Path]:
    """Write packed tables to a folder (default ``//structcolor_tables/<key16>``) and use it; drop the packed copies."""
    out = []
    for mat in mats if mats is not None else _materials():
        key = _key_of(mat)
        if not key or _manifest_text(key) is None:
            continue
        if directory:
            dest = Path(bpy.path.abspath(directory)) / _key16(key)
            rel = None
        else:
            base = _blend_dir()
            if base is None:
                raise OSError("the .blend is not saved yet: save it first or give a directory")
            dest, rel = base / FOLDER / _key16(key), f"//{FOLDER}/{_key16(key)}"
        d = extract_packed(key, dest)
        if d is None:
            raise OSError(f"material '{mat.name}': packed tables {_key16(key)} are incomplete")
        _point_nodes(mat, d, _read_manifest(d), rel=rel)
        if rel:
            mat[PROP_REL] = rel
        mat[PROP_PACK] = 0
        out.append(d)
    if remove:
        prune_packed(keep=set())
    return out


def prune_packed(keep: set[str] | None = None) -> None:
    """Remove packed tables no packed material uses (``keep``: key16s to keep, default those in use)."""
    if keep is None:
        keep = {_key16(k) for m in _materials() if m.get(PROP_PACK) for k in [_key_of(m)] if k}
    for img in list(bpy.data.images):
        if img.name.startswith(IMG_PREFIX) and img.name[len(IMG_PREFIX):].split("/")[0] not in keep:
            bpy.data.images.remove(img)
    for t in list(bpy.data.texts):
        if t.name.startswith(MANIFEST_PREFIX) and t.name[len(MANIFEST_PREFIX):].removesuffix(".json") not in keep:
            bpy.data.texts.remove(t)


def ensure_resolver_text() -> bpy.types.Text:
    """The ``structcolor_resolve.py`` text module (the source of :mod:`.resolver`) the .blend carries."""
    source = Path(resolver.__file__).read_text()
    t = bpy.data.texts.get(TEXT_NAME)
    if t is None:
        t = bpy.data.texts.new(TEXT_NAME)
    if t.as_string() != source:
        t.from_string(source)
    t.use_module = True
    t.use_fake_user = True
    return t


def prepare_for_save(filepath: str, report=None) -> None:
    """What ``save_pre`` does: tables next to the new file (or packed), the resolver text, no stale packs."""
    mats = _materials()
    if not mats:
        return
    for mat in mats:
        try:
            if mat.get(PROP_PACK):
                pack([mat])
            elif filepath:
                collect(filepath, [mat])
        except OSError as exc:
            (report or _log)(f"structcolor: WARNING: {exc}; the saved file will not carry these tables")
    prune_packed()
    ensure_resolver_text()


# ----------------------------------------------------------------------------- handlers


def _addon_cache_dirs() -> list[Path]:
    """Table folders of the add-on's cache that could hold a material's key (when running as the add-on)."""
    try:
        from . import jobs
    except ImportError:
        return []
    out = []
    try:
        root = jobs.cache_root()
    except OSError:
        return out
    for mat in _materials():
        key = _key_of(mat)
        if key:
            out += [root / key[:24], root / _key16(key)]
    return out


@bpy.app.handlers.persistent
def _load_post(*_args) -> None:
    lift_guard()
    resolve_all(extra_dirs=_addon_cache_dirs())


@bpy.app.handlers.persistent
def _save_pre(filepath: str = "", *_args) -> None:
    try:
        prepare_for_save(filepath if isinstance(filepath, str) else bpy.data.filepath)
    except Exception as exc:  # never block a save
        _log(f"structcolor: WARNING: could not prepare the tables for saving ({exc})")
    _guard_pre()


@bpy.app.handlers.persistent
def _save_post(*_args) -> None:
    """``save_post`` / ``save_post_fail``: the live session gets its cameras back at once."""
    lift_guard()


@bpy.app.handlers.persistent
def _render_init(*args) -> None:
    check_render(*args)


@bpy.app.handlers.persistent
def _render_post(*args) -> None:
    check_render_after(*args)


_HANDLERS = (("load_post", _load_post), ("save_pre", _save_pre), ("save_post", _save_post),
             ("save_post_fail", _save_post), ("render_init", _render_init), ("render_post", _render_post))


def register_handlers() -> None:
    for name, fn in _HANDLERS:
        lst = getattr(bpy.app.handlers, name)
        if fn not in lst:
            lst.append(fn)


def unregister_handlers() -> None:
    for name, fn in _HANDLERS:
        lst = getattr(bpy.app.handlers, name)
        while fn in lst:
            lst.remove(fn)


# ----------------------------------------------------------------------------- operators


class _TablesOp:
    bl_options = {"REGISTER", "UNDO"}

    def _run(self, fn):
        try:
            result = fn()
        except OSError as exc:  # ours name the material; the system's get the path and the cause
            from ..precompute.errors import os_error_line

            self.report({"ERROR"}, os_error_line(exc) if exc.errno else str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"structcolor: {len(result)} table set(s): {', '.join(str(r) for r in result) or 'none'}")
        return {"FINISHED"}


class STRUCTCOLOR_OT_pack_tables(_TablesOp, bpy.types.Operator):
    """Pack the diffraction tables of every structcolor material into the .blend (it then renders anywhere alone)"""

    bl_idname = "structcolor.pack_tables"
    bl_label = "Pack Tables into .blend"

    def execute(self, context):
        return self._run(pack)


class STRUCTCOLOR_OT_unpack_tables(_TablesOp, bpy.types.Operator):
    """Write the packed diffraction tables to //structcolor_tables (or a folder) and stop packing them"""

    bl_idname = "structcolor.unpack_tables"
    bl_label = "Unpack Tables"

    directory: bpy.props.StringProperty(name="Directory", default="", subtype="DIR_PATH",
                                        description="Where to write them; empty = //structcolor_tables next to the .blend")  # type: ignore[valid-type]

    def execute(self, context):
        return self._run(lambda: unpack(directory=self.directory or None))


class STRUCTCOLOR_OT_relocate_tables(_TablesOp, bpy.types.Operator):
    """Copy the diffraction tables next to the .blend (//structcolor_tables), or point the materials at a folder of rebuilt tables"""

    bl_idname = "structcolor.relocate_tables"
    bl_label = "Collect Tables next to .blend"

    directory: bpy.props.StringProperty(name="Directory", default="", subtype="DIR_PATH",
                                        description="A table folder (or a folder of them) to use; empty = copy the "
                                        "current tables next to the .blend")  # type: ignore[valid-type]

    def execute(self, context):
        if not self.directory:
            return self._run(collect)

        def relink():
            base = Path(bpy.path.abspath(self.directory))
            done = []
            for mat in _materials():
                key = _key_of(mat)
                for d in (base, base / _key16(key or ""), base / (key or "")[:24]):
                    if _complete(d, key):
                        _point_nodes(mat, d, _read_manifest(d))
                        done.append(d)
                        break
                else:
                    raise OSError(f"{base}: no tables of cache key {_key16(key or '?')} for material '{mat.name}'")
            return done

        return self._run(relink)


classes = (STRUCTCOLOR_OT_pack_tables, STRUCTCOLOR_OT_unpack_tables, STRUCTCOLOR_OT_relocate_tables)
