# SPDX-License-Identifier: GPL-3.0-or-later
"""Portable .blend files: the diffraction tables travel with the file.

The OSL shader reads its tables (``alias.exr``, ``rgb_weights.exr``,
``direct.exr``) by file name.  Cycles makes the script node's string inputs
absolute relative to the .blend before OSL sees them (measured on bpy 5.3,
``bench/farm_paths.py``), but OSL reads files only, never packed data.  So:

* **folder** (default): on save the table folder is copied next to the .blend,
  ``//structcolor_tables/<cache_key[:16]>/``, and the script node holds ``//``
  paths into it (the material records the folder as ``structcolor_tables_rel``).
  Ship the .blend and the folder; a farm node needs no add-on and no Python.
* **packed** (``structcolor.pack_tables``): the EXRs are packed into the .blend
  as image datablocks (raw file bytes, ``structcolor_table:<key16>/<file>``),
  the manifest as a text datablock; at load they are written to a per-user
  temporary folder keyed by the cache key.  Ship the .blend alone; the node
  needs the add-on or scripts allowed (``blender -b -y``).  Without either,
  OSL cannot read the packed bytes, so the saved file carries a guard
  (:func:`apply_guard`): the scenes that use packed tables are saved without
  a camera, and Blender's background render of them stops with
  ``Cannot render, no camera`` and writes no frame instead of rendering
  magenta.  Python undoes the guard as the file loads (:func:`lift_guard`).

Resolution (packed tables, a folder that moved without its ``//`` paths, the
add-on's cache) runs from the add-on's ``load_post`` handler and, for machines
without the add-on, from a text datablock ``structcolor_resolve.py``
registered as a module, which Blender runs when scripts are allowed.  That
text is this very file (only ``bpy`` and the standard library at module
level), so the add-on and the farm resolve with the same code.

A table that cannot be found is reported with a warning naming the material,
the places looked in, and how to rebuild it (scan hash and the
``structcolor build`` command from the recorded manifest).  Loading never
raises; a background render of a scene whose tables are missing stops with
exit status 2 and one line naming the fix (:func:`check_render`).
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import sys
import tempfile
from pathlib import Path

import bpy

__all__ = [
    "resolve_all",
    "resolve_material",
    "missing_tables",
    "check_render",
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

#: Folder next to the .blend holding the shipped table folders.
FOLDER = "structcolor_tables"
#: Text datablock that resolves the tables on machines without the add-on.
TEXT_NAME = "structcolor_resolve.py"
#: Overrides the folder packed tables are unpacked into (default: per-user temp folder).
ENV_UNPACK_DIR = "STRUCTCOLOR_UNPACK_DIR"

PROP_TABLES = "structcolor_tables"  # absolute table folder on the machine that last set it
PROP_REL = "structcolor_tables_rel"  # //structcolor_tables/<key16>, relative to the .blend
PROP_KEY = "structcolor_key"  # manifest cache_key
PROP_REBUILD = "structcolor_rebuild"  # how to rebuild the tables (from the manifest)
PROP_PACK = "structcolor_pack"  # 1: keep the tables packed into the .blend
PROP_GUARD = "structcolor_guard"  # on a scene: the cameras the packed-file guard took away (JSON)
#: Registered text a packed file carries while guarded.  Blender prints its name when scripts are
#: off ("scripts disabled for ..., skipping '<name>'"), so the name is the fix.  ID names: 255 bytes.
GUARD_TEXT = ("STRUCTCOLOR: this file's diffraction tables are packed; render it with the structcolor add-on "
              "installed or with scripts allowed (blender -b -y file.blend ...); without them it has no camera "
              "and does not render.py")
IMG_PREFIX = "structcolor_table:"
MANIFEST_PREFIX = "structcolor_manifest:"
SCRIPT_NODE = "structcolor_osl"
#: Script node string input → manifest "files" entry.
INPUTS = {"AliasTable": "alias", "RgbWeights": "rgb_weights", "DirectTable": "direct", "SpectrumTable": "spectrum"}


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- helpers


def _materials() -> list:
    return [m for m in bpy.data.materials if PROP_TABLES in m.keys()]


def _script_nodes(mat) -> list:
    """The structcolor OSL script nodes of ``mat`` (inside its node groups)."""
    out = []
    if mat is None or mat.node_tree is None:
        return out
    for node in mat.node_tree.nodes:
        if node.type == "GROUP" and node.node_tree is not None:
            sn = node.node_tree.nodes.get(SCRIPT_NODE)
            if sn is not None and sn not in out:
                out.append(sn)
    return out


def _read_manifest(d: Path) -> dict | None:
    try:
        return json.loads((Path(d) / "manifest.json").read_text())
    except (OSError, ValueError):
        return None


def _file_names(manifest: dict) -> list[str]:
    return sorted(set(manifest.get("files", {}).values()))


def _complete(d: Path, key: str | None) -> bool:
    """``d`` holds a manifest (of cache key ``key`` when given) and every file it lists, intact.

    Intact: each file's size and SHA-256 equal the manifest's ``integrity``
    record (stdlib only, as this file runs on farms without the add-on; the
    add-on's full check is :func:`~..precompute.tables.verify_tables`).
    """
    import hashlib

    m = _read_manifest(d)
    if not isinstance(m, dict) or not isinstance(m.get("files"), dict) or (key and m.get("cache_key") != key):
        return False
    integ = m.get("integrity") if isinstance(m.get("integrity"), dict) else {}
    sha, size = integ.get("sha256") or {}, integ.get("bytes") or {}
    for name in _file_names(m):
        p = Path(d) / str(name)
        if not p.is_file() or (name in size and p.stat().st_size != size[name]):
            return False
        if name in sha and hashlib.sha256(p.read_bytes()).hexdigest() != sha[name]:
            return False
    return True


def _key16(key: str) -> str:
    return str(key)[:16]


def _blend_dir(blend_path: str | None = None) -> Path | None:
    p = blend_path if blend_path is not None else bpy.data.filepath
    return Path(p).resolve().parent if p else None


def _abspath(rel: str, blend_path: str | None = None) -> Path | None:
    if rel.startswith("//"):
        base = _blend_dir(blend_path)
        return None if base is None else base / rel[2:]
    return Path(rel)


def _manifest_text(key: str):
    return bpy.data.texts.get(f"{MANIFEST_PREFIX}{_key16(key)}.json")


def _packed_images(key: str) -> dict:
    prefix = f"{IMG_PREFIX}{_key16(key)}/"
    return {img.name[len(prefix):]: img for img in bpy.data.images if img.name.startswith(prefix)}


def _packed_manifest(key: str) -> dict | None:
    t = _manifest_text(key)
    if t is None:
        return None
    try:
        return json.loads(t.as_string())
    except ValueError:
        return None


def current_dir(mat) -> Path | None:
    """The table folder the script node points at now (None when it has no path)."""
    for sn in _script_nodes(mat):
        sock = sn.inputs.get("AliasTable")
        if sock is not None and sock.default_value:
            return Path(bpy.path.abspath(sock.default_value)).parent
    return None


def _key_of(mat) -> str | None:
    key = mat.get(PROP_KEY)
    if key:
        return str(key)
    rec = str(mat.get(PROP_TABLES, ""))
    for d in (current_dir(mat), Path(rec) if rec else None):
        m = _read_manifest(d) if d is not None else None
        if m and m.get("cache_key"):
            return str(m["cache_key"])
    return None


def rebuild_hint(manifest: dict | None, key: str | None = None) -> str:
    """How to rebuild the tables of ``manifest``: scan hash, cache key and a ``structcolor build`` line."""
    if not manifest:
        return f"cache key {key or '?'} (no manifest recorded): rebuild the tables from the original scan and re-apply"
    scan = manifest.get("scan", {})
    p = manifest.get("params", {})
    band = manifest.get("band", {})
    src = scan.get("source") or "<scan>"
    cmd = ["structcolor", "build"]
    cmd.append("<scan>" if str(src).startswith(("synthetic", "<")) else shlex.quote(str(src)))
    cmd += ["-o", "<dir>"]
    if scan.get("channel"):
        cmd += ["--channel", shlex.quote(str(scan["channel"]))]
    mu = p.get("period_mean_m") or band.get("period_mean_m")
    sd = p.get("period_std_m") or band.get("period_std_m")
    if mu:
        cmd += ["--period-mean", f"{mu * 1e9:.6g}nm"]
    if sd is not None:
        cmd += ["--period-std", f"{sd * 1e9:.6g}nm"]
    if p.get("filter"):
        cmd += ["--filter", str(p["filter"])]
    if p.get("layers_sigma_per_um") is not None:
        cmd += ["--layers-sigma", f"{p['layers_sigma_per_um']:g}"]
    coh = p.get("coherence_fwhm_m", 0.0)
    cmd += ["--coherence-fwhm", "off" if coh is None else f"{coh * 1e6:.6g}um"]
    if p.get("medium_ior") is not None:
        cmd += ["--medium", f"{p['medium_ior']:g}"]
    if p.get("material_ior") is not None:
        cmd += ["--material-ior", f"{p['material_ior']:g}"]
    if p.get("resolution"):
        cmd += ["--resolution", str(int(p["resolution"]))]
    if p.get("remove_lines"):
        cmd.append("--remove-lines")
    if p.get("level") is False:
        cmd.append("--no-level")
    extra = []
    if p.get("glossy_exponent") not in (None, 500.0):
        extra.append(f"glossy exponent {p['glossy_exponent']:g}")
    if p.get("units") not in (None, "relative"):
        extra.append(f"units {p['units']}")
    if p.get("direct_resolution") not in (None, 256):
        extra.append(f"direct resolution {p['direct_resolution']}")
    scan_hash = str(scan.get("content_sha256", "?"))
    text = (f"scan {src} (sha256 {scan_hash[:16]}, {scan.get('format', '?')}, "
            f"{'x'.join(str(n) for n in scan.get('shape', []))} px), cache key "
            f"{_key16(manifest.get('cache_key', key or '?'))}: {' '.join(cmd)}")
    if extra:
        text += f" (and {', '.join(extra)}: set these in the add-on panel and use Build Tables)"
    return text


# ----------------------------------------------------------------------------- resolving


def unpack_root() -> Path:
    """Where packed tables are written on this machine (per user, shared by processes)."""
    env = os.environ.get(ENV_UNPACK_DIR)
    if env:
        return Path(env)
    try:
        user = str(os.getuid())
    except AttributeError:  # Windows
        user = os.environ.get("USERNAME", "user")
    return Path(tempfile.gettempdir()) / f"structcolor-tables-{user}"


def _write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary sibling and a rename (farm processes may race)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{os.urandom(4).hex()}")
    fd = os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY | getattr(os, "O_BINARY", 0), 0o666)  # the user's umask
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def extract_packed(key: str, dest: Path | None = None) -> Path | None:
    """Write the packed tables of ``key`` to ``dest`` (default: :func:`unpack_root`/key16); None if not packed."""
    manifest = _packed_manifest(key)
    images = _packed_images(key)
    if manifest is None or not images:
        return None
    dest = Path(dest) if dest is not None else unpack_root() / _key16(key)
    if _complete(dest, key):
        return dest
    for name in _file_names(manifest):
        img = images.get(name)
        if img is None:
            return None
        if img.packed_file is not None:
            data = bytes(img.packed_file.data)
        else:  # unpacked by Blender (File > External Data): the file it wrote
            src = Path(bpy.path.abspath(img.filepath, library=img.library))
            if not src.is_file():
                return None
            data = src.read_bytes()
        target = dest / name
        if not (target.is_file() and target.stat().st_size == len(data) and target.read_bytes() == data):
            _write_atomic(target, data)
    _write_atomic(dest / "manifest.json", json.dumps(manifest, indent=2).encode())
    return dest


def _candidates(mat, key: str | None, extra_dirs=()) -> list[tuple[str, object]]:
    """(label, folder or callable) in the order they are tried."""
    out: list[tuple[str, object]] = []
    rel = mat.get(PROP_REL)
    if rel:
        p = _abspath(str(rel))
        if p is not None:
            out.append((f"{rel} (next to the .blend)", (p, str(rel))))
    if key and _manifest_text(key) is not None:
        out.append(("the tables packed into the .blend", lambda: extract_packed(key)))
    cur = current_dir(mat)
    if cur is not None:
        out.append((str(cur), cur))
    rec = mat.get(PROP_TABLES)
    if rec and (cur is None or Path(str(rec)) != cur):
        out.append((str(rec), Path(str(rec))))
    for d in extra_dirs:
        out.append((str(d), Path(d)))
    return out


def _point_nodes(mat, d: Path, manifest: dict, rel: str | None = None) -> None:
    """Set the script node's table paths to ``d``; to ``rel`` (``//...``) when given.

    Cycles makes the script node's string inputs absolute relative to the .blend
    (or to the library a linked node tree comes from) before OSL sees them
    (measured on bpy 5.3: ``//tables/t.exr`` reads the file after the .blend and
    its folder moved, with no Python running), so a ``//`` path needs no
    resolver at render time.
    """
    files = manifest.get("files", {})
    for sn in _script_nodes(mat):
        for sock_name, entry in INPUTS.items():
            sock = sn.inputs.get(sock_name)
            name = files.get(entry)
            if sock is None or not name:
                continue
            value = f"{rel.rstrip('/')}/{name}" if rel else str(Path(d) / name)
            if sock.default_value != value:
                sock.default_value = value
    if mat.get(PROP_TABLES) != str(d):
        mat[PROP_TABLES] = str(d)


def resolve_material(mat, extra_dirs=(), report=None) -> Path | None:
    """Point ``mat``'s script node at a complete table folder on this machine; warn and return None if none."""
    key = _key_of(mat)
    looked = []
    for label, cand in _candidates(mat, key, extra_dirs):
        looked.append(label)
        rel = None
        if isinstance(cand, tuple):  # (folder, its // path)
            cand, rel = cand
        try:
            d = cand() if callable(cand) else cand
        except OSError as exc:
            looked[-1] += f" (could not unpack: {exc})"
            continue
        if d is not None and _complete(Path(d), key):
            _point_nodes(mat, Path(d), _read_manifest(Path(d)), rel=rel)
            return Path(d)
    manifest = _packed_manifest(key) if key else None
    hint = str(mat.get(PROP_REBUILD, "")) or rebuild_hint(manifest, key)
    msg = (f"structcolor: WARNING: material '{mat.name}': diffraction tables {_key16(key or '?')} not found "
           f"(looked in: {'; '.join(looked) or 'nowhere: no table path recorded'}); a background render of it "
           f"stops (exit status 2). Ship the .blend with its {FOLDER} folder or pack the tables "
           f"(bpy.ops.structcolor.pack_tables()), or rebuild them: {hint}; then re-apply the material or run "
           f"bpy.ops.structcolor.relocate_tables(directory='<dir>')")
    (report or _log)(msg)
    return None


def resolve_all(extra_dirs=(), report=None) -> dict[str, str | None]:
    """Resolve every structcolor material of the open file; {material name: folder or None}."""
    out = {}
    for mat in _materials():
        try:
            d = resolve_material(mat, extra_dirs=extra_dirs, report=report)
        except Exception as exc:  # never break loading a file
            (report or _log)(f"structcolor: WARNING: material '{mat.name}': could not resolve its tables ({exc})")
            d = None
        out[mat.name] = None if d is None else str(d)
    return out


def missing_tables(scene=None) -> list[str]:
    """One line per used structcolor material whose tables Cycles cannot open on this machine.

    The check Cycles would make: each table string made absolute relative to
    the .blend (or the library of a linked node tree), then the file must exist.
    ``scene``: only materials in the material slots of its objects.
    """
    mats = _materials()
    if scene is not None:
        used = {s.material for ob in scene.objects for s in getattr(ob, "material_slots", ()) if s.material}
        mats = [m for m in mats if m in used]
    out = []
    for mat in mats:
        if mat.users - int(mat.use_fake_user) <= 0:
            continue
        for sn in _script_nodes(mat):
            lib = getattr(sn.id_data, "library", None)
            for sock_name in ("AliasTable", "RgbWeights", "DirectTable"):
                sock = sn.inputs.get(sock_name)
                value = sock.default_value if sock is not None else ""
                path = bpy.path.abspath(value, library=lib) if value else ""
                if not path or not Path(path).is_file():
                    key = _key_of(mat)
                    manifest = _packed_manifest(key) if key else None
                    hint = str(mat.get(PROP_REBUILD, "")) or rebuild_hint(manifest, key)
                    packed = bool(key and _manifest_text(key) is not None)
                    fix = ("its tables are packed: render with the structcolor add-on installed or with scripts "
                           "allowed (blender -b -y file.blend), or unpack them first (bpy.ops.structcolor.unpack_tables())"
                           if packed else
                           f"ship the .blend with its {FOLDER} folder beside it, or rebuild the tables: {hint}")
                    out.append(f"structcolor: ERROR: material '{mat.name}': table {value or '(no path)'} is not on "
                               f"this machine ({path or 'no path'}); {fix}")
                    break
    return out


def check_render(*args) -> None:
    """``render_init``: in a background render, stop (exit status 2) rather than render without the tables."""
    scene = args[0] if args and isinstance(args[0], bpy.types.Scene) else None
    lines = missing_tables(scene)
    if not lines:
        return
    for line in lines:
        _log(line)
    if bpy.app.background:
        raise SystemExit(2)  # Blender prints the handler error and quits with this status


# ----------------------------------------------------------------------------- packed-file guard
#
# A packed file on a node without the add-on and with auto-run off cannot work (OSL reads files,
# never packed bytes) and nothing of ours runs there.  What Blender does by itself with a scene
# that has no camera: the render pipeline reports "Cannot render, no camera" and sets G.is_break
# (pipeline.cc, do_render_engine), so a background render writes no frame and exits with status
# 1 (creator.cc, main: G.is_break ? EXIT_FAILURE : EXIT_SUCCESS); bpy.ops.render.render raises
# RuntimeError.  So the saved file holds the scenes that use packed tables without their camera
# (and without camera markers, which would set it again), plus a registered text whose name,
# printed by Blender when it skips it, says what to do.  Every place Python runs on load (the
# add-on's load_post, this file as the text module with -y) gives the cameras back; the add-on's
# save_post gives them back in the live session, so the user never sees the guard.


def _guard_payload(textname: str) -> str:
    return (f'"""{textname}\n\nWritten by the structcolor add-on (issue 15): the scenes of this file that use '
            "packed\ndiffraction tables were saved without their camera, because without Python the packed\n"
            "tables cannot be read and the render would be flat magenta.  The add-on, or the\n"
            f"{TEXT_NAME} text module when scripts are allowed, gives the cameras back on load.\n"
            '"""\n')


def _packed_scenes() -> list:
    """Local scenes whose objects (or the collections they instance) use a packed structcolor material."""
    packed = {m for m in _materials() if m.get(PROP_PACK)}
    if not packed:
        return []
    out = []
    for sc in bpy.data.scenes:
        if sc.library is not None:
            continue
        obs = list(sc.objects)
        for ob in list(obs):
            coll = getattr(ob, "instance_collection", None)
            if coll is not None and ob.instance_type == "COLLECTION":
                obs += list(coll.all_objects)
        if any(s.material in packed for ob in obs for s in getattr(ob, "material_slots", ())):
            out.append(sc)
    return out


def _ref(ob) -> list | None:
    return None if ob is None else [ob.name, ob.library.filepath if ob.library is not None else None]


def _deref(ref) -> object | None:
    if not ref:
        return None
    name, lib = ref[0], ref[1] if len(ref) > 1 else None
    for ob in bpy.data.objects:
        if ob.name == name and (ob.library.filepath if ob.library is not None else None) == lib:
            return ob
    return None


def apply_guard(report=None) -> list[str]:
    """Take the camera (and camera markers) of each scene that uses packed tables; record them on the scene.

    Idempotent: a scene that already holds a record is left alone.  Returns the scenes guarded.
    """
    done = []
    for sc in _packed_scenes():
        if PROP_GUARD in sc.keys():
            done.append(sc.name)
            continue
        rec = {"camera": _ref(sc.camera),
               "markers": [[i, _ref(m.camera)] for i, m in enumerate(sc.timeline_markers) if m.camera is not None]}
        sc[PROP_GUARD] = json.dumps(rec)
        sc.camera = None
        for m in sc.timeline_markers:
            m.camera = None
        done.append(sc.name)
    if done:
        t = bpy.data.texts.get(GUARD_TEXT) or bpy.data.texts.new(GUARD_TEXT)
        if t.as_string() != _guard_payload(GUARD_TEXT):
            t.from_string(_guard_payload(GUARD_TEXT))
        t.use_module = True  # only registered texts are named in Blender's "skipping" line
        t.use_fake_user = True
    return done


def lift_guard(remove_text: bool = True, report=None) -> list[str]:
    """Give each guarded scene its camera and camera markers back; drop the guard text (``remove_text``).

    A camera the user set meanwhile is kept.  Returns the scenes given back.
    """
    done = []
    for sc in bpy.data.scenes:
        raw = sc.get(PROP_GUARD)
        if raw is None:
            continue
        try:
            rec = json.loads(str(raw))
        except ValueError:
            rec = {}
        cam = _deref(rec.get("camera"))
        if rec.get("camera") and cam is None:
            (report or _log)(f"structcolor: WARNING: scene '{sc.name}': its camera {rec['camera'][0]!r} is gone; "
                             "set the scene camera before rendering")
        unset = sc.camera is None
        markers = sc.timeline_markers
        for i, ref in rec.get("markers", []):
            if 0 <= int(i) < len(markers) and markers[int(i)].camera is None:
                markers[int(i)].camera = _deref(ref)  # (Blender may switch the scene camera here)
        if unset and cam is not None:
            sc.camera = cam
        if sc.library is None:
            del sc[PROP_GUARD]
        done.append(sc.name)
    t = bpy.data.texts.get(GUARD_TEXT)
    if remove_text and t is not None:
        bpy.data.texts.remove(t)
    return done


# ----------------------------------------------------------------------------- writing (add-on side)


def on_apply(mat, table_dir, manifest: dict) -> None:
    """Called by ``apply_material``: record the cache key and the rebuild line on the material."""
    key = str(manifest.get("cache_key", ""))
    if mat.get(PROP_KEY) != key:
        mat[PROP_KEY] = key
        if PROP_REL in mat.keys():
            del mat[PROP_REL]  # other tables now; the folder is copied again on save
    mat[PROP_REBUILD] = rebuild_hint(manifest, key)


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
    tmp = dest.with_name(f".{dest.name}.tmp-{os.getpid()}-{os.urandom(4).hex()}")
    os.mkdir(tmp, 0o777)  # the user's umask (mkdtemp would force 0700)
    try:
        for name in _file_names(manifest) + ["manifest.json"]:
            shutil.copy2(src / name, tmp / name)
        if dest.exists():
            shutil.rmtree(dest)
        os.replace(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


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
    """The ``structcolor_resolve.py`` text module (this file's source) that resolves tables without the add-on."""
    source = Path(__file__).read_text() if "__file__" in globals() and Path(__file__).is_file() else None
    t = bpy.data.texts.get(TEXT_NAME)
    if t is None:
        t = bpy.data.texts.new(TEXT_NAME)
    if source is not None and t.as_string() != source:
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


def _guard_pre(*_args) -> None:
    """``save_pre``: the saved file carries the guard of its packed scenes."""
    try:
        apply_guard()
    except Exception as exc:  # never block a save
        _log(f"structcolor: WARNING: could not guard the packed tables for saving ({exc})")


@bpy.app.handlers.persistent
def _save_post(*_args) -> None:
    """``save_post`` / ``save_post_fail``: the live session gets its cameras back at once."""
    lift_guard()


@bpy.app.handlers.persistent
def _render_init(*args) -> None:
    check_render(*args)


_HANDLERS = (("load_post", _load_post), ("save_pre", _save_pre), ("save_post", _save_post),
             ("save_post_fail", _save_post), ("render_init", _render_init))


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
        except OSError as exc:
            self.report({"ERROR"}, str(exc))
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


# Run as the text module of a .blend (no package): resolve the tables of the file being loaded.
# The handlers are not persistent: this text runs again on the next load.
if not __package__ and bpy.data.filepath:
    lift_guard(remove_text=False)  # texts cannot be removed while Blender is loading them
    resolve_all()
    def _lift(*_args) -> None:
        lift_guard()

    bpy.app.handlers.load_post.append(_lift)  # after loading: now the guard text can go too
    bpy.app.handlers.render_init.append(check_render)
    bpy.app.handlers.save_pre.append(_guard_pre)
    bpy.app.handlers.save_post.append(_lift)
    bpy.app.handlers.save_post_fail.append(_lift)
