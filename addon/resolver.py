# SPDX-License-Identifier: GPL-3.0-or-later
"""What a .blend carries to resolve its diffraction tables where it is opened.

This file is copied into every saved .blend as the registered text
``structcolor_resolve.py`` (:func:`.portable.ensure_resolver_text`); Blender
runs it as the file loads when scripts are allowed (``blender -b -y``).  The
add-on imports the same code (:mod:`.portable`), so the add-on and the farm
resolve with one implementation.  Only ``bpy`` and the standard library, and
only what must run on load or render there: find the tables (next to the
.blend as ``//structcolor_tables/<key16>``, packed into it, or the recorded
path), point the script nodes at them, warn with the rebuild command when
none is found, stop a background render whose tables are missing
(:func:`check_render`, exit status 2), and lift the packed-file guard
(:func:`lift_guard`; :func:`apply_guard` on save).

The OSL shader reads its tables (``alias.exr``, ``rgb_weights.exr``,
``direct.exr``) by file name.  Cycles makes the script node's string inputs
absolute relative to the .blend before OSL sees them (measured on bpy 5.3,
``bench/farm_paths.py``), but OSL reads files only, never packed data.  So a
packed file needs this module, or the add-on, as it loads.  Without either
the saved file's guard stops the render: the scenes that use packed tables
are saved without a camera, Blender's background render of them fails with
``Cannot render, no camera`` and writes no frame instead of rendering
magenta, and Blender's "skipping" line names the registered text
:data:`GUARD_TEXT`, whose name is the fix.

A table that cannot be found is reported with a warning naming the material,
the places looked in, and how to rebuild it (scan hash and the
``structcolor build`` command from the recorded manifest).  Loading never
raises.
"""

from __future__ import annotations

import json
import os
import shlex
import sys
import tempfile
from pathlib import Path

import bpy

__all__ = [
    "resolve_all",
    "resolve_material",
    "missing_tables",
    "check_render",
    "check_render_after",
    "extract_packed",
    "unpack_root",
    "rebuild_hint",
    "apply_guard",
    "lift_guard",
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


def rebuild_hint(manifest: dict | None, key: str | None = None, options: list[str] | None = None,
                 extra: list[str] | None = None) -> str:
    """How to rebuild the tables of ``manifest``: scan hash, cache key and a ``structcolor build`` line.

    ``options`` and ``extra`` are the build options and the panel-only settings as the add-on
    spells them from ``precompute.params.PARAMS`` (``portable.on_apply`` records that line on the
    material); this module is bpy + stdlib only, so without them it spells the common options itself
    (a .blend saved before the add-on recorded a line)."""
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
    if options is not None:
        return _hint_text(manifest, key, scan, src, cmd + [shlex.quote(o) for o in options], list(extra or []))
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
    return _hint_text(manifest, key, scan, src, cmd, extra)


def _hint_text(manifest: dict, key: str | None, scan: dict, src: object, cmd: list[str], extra: list[str]) -> str:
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


def check_render_after(*args) -> None:
    """``render_post``: in a background render, exit with status 2 if a table went away while Cycles read it.

    A move or rebuild of the folder during the render leaves shades magenta
    (the shader's error line) and Blender would still exit 0: the tables are
    looked for again once the frame is rendered.
    """
    scene = args[0] if args and isinstance(args[0], bpy.types.Scene) else None
    lines = missing_tables(scene)
    if not lines:
        return
    for line in lines:
        _log(line.replace("is not on this machine", "went away during the render; the frame is wrong:", 1))
    if bpy.app.background:
        raise SystemExit(2)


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


def apply_guard() -> list[str]:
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


def _lift_scene(sc, raw: str, report=None) -> None:
    try:
        rec = json.loads(raw)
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
    del sc[PROP_GUARD]


def lift_guard(remove_text: bool = True, report=None) -> list[str]:
    """Give each guarded scene its camera and camera markers back; drop the guard text (``remove_text``).

    A camera the user set meanwhile is kept.  Returns the scenes given back.
    """
    done = []
    for sc in bpy.data.scenes:
        raw = sc.get(PROP_GUARD)
        if raw is None or sc.library is not None:  # linked scenes are read-only (and never guarded here)
            continue
        try:
            _lift_scene(sc, str(raw), report)
        except Exception as exc:  # never break loading a file
            (report or _log)(f"structcolor: WARNING: scene '{sc.name}': could not give its camera back ({exc}); "
                             "set the scene camera before rendering")
            continue
        done.append(sc.name)
    t = bpy.data.texts.get(GUARD_TEXT)
    if remove_text and t is not None:
        bpy.data.texts.remove(t)
    return done


def _guard_pre(*_args) -> None:
    """``save_pre``: the saved file carries the guard of its packed scenes."""
    try:
        apply_guard()
    except Exception as exc:  # never block a save
        _log(f"structcolor: WARNING: could not guard the packed tables for saving ({exc})")


# Run as the text module of a .blend (no package): resolve the tables of the file being loaded.
# The handlers are not persistent: this text runs again on the next load.
if not __package__ and bpy.data.filepath:
    lift_guard(remove_text=False)  # texts cannot be removed while Blender is loading them
    resolve_all()

    def _lift(*_args) -> None:
        lift_guard()

    bpy.app.handlers.load_post.append(_lift)  # after loading: now the guard text can go too
    bpy.app.handlers.render_init.append(check_render)
    bpy.app.handlers.render_post.append(check_render_after)
    bpy.app.handlers.save_pre.append(_guard_pre)
    bpy.app.handlers.save_post.append(_lift)
    bpy.app.handlers.save_post_fail.append(_lift)
