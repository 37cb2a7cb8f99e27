"""Table folders on disk: EXR files, manifest schema, crash-safe write, verified load."""

from __future__ import annotations

import json
import os
import shlex
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .alias import alias_buckets, build_alias_table
from .atomic import fault_point, folder_lock, recover_folder, replace_folder
from .brdf import DEFAULT_MODEL
from .colour_tables import rgb_weights, wavelengths_nm
from .errors import UserError, native_output_captured
from .params import MODELS, BuildParams, cli_options
from .table_layout import TABLES_FORMAT, UNITS, Tables
from .validate import is_finite_number as _number

__all__ = [
    "TABLE_FILES",
    "read_exr",
    "check_table_target",
    "write_tables",
    "read_manifest",
    "verify_tables",
    "load_tables",
    "tables_up_to_date",
]


#: Table files by role: the EXR channel each holds.
TABLE_FILES: dict[str, str] = {"spectrum": "Y", "alias": "RGB", "rgb_weights": "RGB", "direct": "RGB"}


def _write_exr(path: Path, data: NDArray) -> None:
    import OpenEXR

    arr = np.ascontiguousarray(data, dtype=np.float32)
    if not np.all(np.isfinite(arr)):
        raise RuntimeError(f"refusing to write NaN/Inf into {path.name}")
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    channels = {"RGB": arr} if arr.ndim == 3 else {"Y": arr}
    OpenEXR.File(header, channels).write(str(path))


def _sha256(path: Path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_exr(path: str | os.PathLike, channel: str | None = None) -> NDArray[np.float32]:
    """Read a float EXR written by :func:`write_tables` (``(H, W)`` or ``(H, W, 3)``).

    ``channel`` (``"Y"`` or ``"RGB"``) is the one the file must hold.  What the
    OpenEXR library prints about a damaged file is captured into the one-line
    error instead of reaching the terminal.
    """
    import OpenEXR

    name = Path(path).name
    try:
        with native_output_captured() as captured, OpenEXR.File(str(path)) as f:
            ch = f.channels()
            want = [channel] if channel else ["RGB", "Y"]
            for c in want:
                if c in ch:
                    return np.asarray(ch[c].pixels, dtype=np.float32)
            keys = ", ".join(ch) or "none"
    except Exception as exc:  # OpenEXR raises its own types on damaged files
        detail = " ".join(captured.text.split())[:160] if captured.text else str(exc)
        raise UserError(f"{path}: not a readable OpenEXR table ({detail})") from exc
    raise UserError(f"{name}: channels {keys}, expected {' or '.join(want)}")


def check_table_target(out_dir: str | os.PathLike, name: str = "output folder") -> None:
    """Refuse an output that :func:`write_tables` must not replace: a file, or a folder of something else.

    A new path (its parent writable or creatable), an empty folder or a
    table folder (even a damaged one) are fine.
    """
    from .validate import check_folder_target

    out = Path(out_dir)
    if out.is_symlink() and not out.exists():
        raise UserError(f"{name}: '{out}' is a broken link")
    check_folder_target(out, name)
    if out.is_dir() and not (out / "manifest.json").exists() and any(out.iterdir()):
        raise UserError(f"{name}: '{out}' is a folder that does not hold structcolor tables; refusing to replace it (choose a new or empty folder)")


def write_tables(tables: Tables, out_dir: str | os.PathLike) -> Path:
    """Write a table folder crash-safely (:func:`.atomic.replace_folder`); returns it resolved.

    A kill at any point leaves the old folder or the new complete one (the
    next build or read restores the old one after a kill between the two
    renames) and stale temporaries are removed by the next build; two builds
    of one folder take turns.  The manifest records each file's size and
    SHA-256 (``integrity``), checked by :func:`verify_tables`.  An existing
    ``out_dir`` is replaced only when it holds tables (or nothing).
    """
    names = dict(tables.manifest.get("files") or {role: f"{role}.exr" for role in TABLE_FILES})
    arrays = {
        "spectrum": tables.spectrum,
        "alias": tables.alias if tables.alias is not None else alias_buckets(build_alias_table(tables.spectrum)),
        "rgb_weights": rgb_weights()[None, :, :],
        "direct": tables.direct,
    }
    manifest = dict(tables.manifest)

    def fill(tmp: Path) -> None:
        sha, size = {}, {}
        for role, data in arrays.items():
            if data is None:
                raise ValueError(f"write_tables: no '{role}' table to write")
            name = names[role]
            _write_exr(tmp / name, data)
            sha[name], size[name] = _sha256(tmp / name), (tmp / name).stat().st_size
            fault_point(f"file:{name}")
        manifest["files"] = names
        manifest["integrity"] = {"sha256": sha, "bytes": size}
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2, allow_nan=False), encoding="utf-8")
        fault_point("file:manifest.json")

    out = replace_folder(out_dir, fill, check_table_target)
    tables.manifest["files"], tables.manifest["integrity"] = manifest["files"], manifest["integrity"]
    return out


def _rebuild_hint(d: Path, manifest: dict | None) -> str:
    """The ``structcolor build`` line that rebuilds ``d``: its scan and the options its manifest records."""
    src = None
    opts = "(with the options it was built with)"
    if isinstance(manifest, dict) and isinstance(manifest.get("scan"), dict):
        src = manifest["scan"].get("source")
    if isinstance(manifest, dict) and isinstance(manifest.get("params"), dict):
        try:  # only options that validate (a damaged manifest's may not): else the generic text
            BuildParams(**manifest["params"])
            opts = " ".join(shlex.quote(o) for o in cli_options(manifest["params"])) or "(default options)"
        except (UserError, TypeError, ValueError, KeyError, AttributeError):
            pass
    scan = shlex.quote(src) if isinstance(src, str) and src and not src.startswith(("synthetic", "<")) else "[SCAN]"
    return f"rebuild it: structcolor build {scan} -o {shlex.quote(str(d))} {opts}"


def _recover(d: Path) -> None:
    try:
        recover_folder(d)  # a replacement a killed build left half-done
    except OSError:
        pass  # read-only location: read what is there


def read_manifest(folder: str | os.PathLike, recover: bool = True) -> dict:
    """The manifest of a table folder, with one-line errors for a missing or damaged one (no schema check)."""
    d = Path(folder)
    if recover:
        _recover(d)
    mpath = d / "manifest.json"
    if not mpath.is_file():
        what = "no such folder" if not d.exists() else "not a folder" if not d.is_dir() else "no manifest.json"
        raise UserError(f"{d}: not a structcolor table folder ({what}); build one with 'structcolor build SCAN -o {d}'")
    try:
        manifest = json.loads(mpath.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UserError(f"{mpath}: damaged manifest ({reason}); {_rebuild_hint(d, None)}") from exc
    if not isinstance(manifest, dict):
        raise UserError(f"{mpath}: damaged manifest (not a JSON object); {_rebuild_hint(d, None)}")
    return manifest
#: Manifest entries the readers rely on: dotted path -> check.
_SCHEMA: dict[str, Callable[[object], bool]] = {
    "cache_key": lambda v: isinstance(v, str) and len(v) == 64,
    "grid.resolution": lambda v: type(v) is int and 1 <= v <= 8192,
    "grid.f_max_per_m": lambda v: _number(v) and v > 0,
    "normalisation.psd_scale_m4": lambda v: isinstance(v, dict) and set(UNITS) <= set(v) and all(_number(x) and x >= 0 for x in v.values()),
    "normalisation.units_used": lambda v: v in UNITS,
    "normalisation.spectrum_sum": lambda v: _number(v) and v >= 0,
    "shading.n1": lambda v: _number(v) and 1.0 <= v <= 4.0,
    "shading.n2": lambda v: _number(v) and 1.0 <= v <= 4.0,
    "shading.glossy_exponent": lambda v: _number(v) and v >= 0,
    "shading.glossy_alpha": lambda v: _number(v) and v > 0,
    "shading.lobe_alpha": lambda v: _number(v) and 0 < v <= 1,
    "shading.model": lambda v: v in MODELS,
    "direct.resolution": lambda v: type(v) is int and 1 <= v <= 8192,
    "direct.s_max": lambda v: _number(v) and v >= 2.0,  # 2 × the largest period scale served (issue 17)
    "direct.blur_levels": lambda v: isinstance(v, list) and 1 <= len(v) <= 16 and all(_number(x) and x > 0 for x in v),
    "shading.scatter_blur_s": lambda v: _number(v) and 0 <= v <= 1,
    "band.period_mean_m": lambda v: _number(v) and v > 0,
    "band.period_std_m": lambda v: _number(v) and v >= 0,
    "band.band_m": lambda v: isinstance(v, list) and len(v) == 2 and all(_number(x) and x > 0 for x in v),
    "medium.reachable_nm": lambda v: v is None or (isinstance(v, list) and len(v) == 2 and all(_number(x) for x in v)),
    "diffraction_visible": lambda v: isinstance(v, bool),
    "first_order.rayleigh_parameter": lambda v: _number(v) and v >= 0,
    "first_order.within": lambda v: isinstance(v, bool),
    "first_order.albedo_bound_holds": lambda v: isinstance(v, bool),
    "first_order.albedo_over_fresnel": lambda v: v is None or (_number(v) and v >= 0),
    "first_order.limit": lambda v: _number(v) and v > 0,
    "first_order.model": lambda v: v in MODELS,
    **{f"files.{role}": (lambda v: isinstance(v, str) and v.endswith(".exr") and Path(v).name == v) for role in TABLE_FILES},
}


def _lookup(manifest: dict, dotted: str) -> object:
    v: object = manifest
    for part in dotted.split("."):
        if not isinstance(v, dict) or part not in v:
            raise KeyError(dotted)
        v = v[part]
    return v


def _check_manifest(d: Path, manifest: dict) -> None:
    mpath = d / "manifest.json"
    fmt = manifest.get("structcolor_tables")
    if fmt != TABLES_FORMAT or type(fmt) is not int:
        raise UserError(f"{mpath}: tables of format {fmt!r}, this version reads format {TABLES_FORMAT}; {_rebuild_hint(d, manifest)}")
    for dotted, ok in _SCHEMA.items():
        try:
            v = _lookup(manifest, dotted)
        except KeyError:
            raise UserError(f"{mpath}: damaged manifest ('{dotted}' is missing); {_rebuild_hint(d, manifest)}") from None
        if not ok(v):
            raise UserError(f"{mpath}: damaged manifest ('{dotted}' = {v!r:.40} is invalid); {_rebuild_hint(d, manifest)}")
    integ = manifest.get("integrity")
    names = [manifest["files"][role] for role in TABLE_FILES]
    good = (
        isinstance(integ, dict) and isinstance(integ.get("sha256"), dict) and isinstance(integ.get("bytes"), dict)
        and all(isinstance(integ["sha256"].get(n), str) and type(integ["bytes"].get(n)) is int for n in names)
    )
    if not good:
        raise UserError(f"{mpath}: damaged manifest (no content hash for every table file); {_rebuild_hint(d, manifest)}")


def _expected_shape(role: str, manifest: dict) -> tuple[int, ...]:
    n = manifest["grid"]["resolution"]
    r = manifest["direct"]["resolution"]
    return {"spectrum": (n, n), "alias": (n, n, 3), "rgb_weights": (1, wavelengths_nm(1.0).size, 3), "direct": (r * len(manifest["direct"]["blur_levels"]), r, 3)}[role]


def _verified(folder: str | os.PathLike) -> tuple[dict, dict[str, NDArray[np.float32]]]:
    """Manifest and arrays of a table folder that passed every check of :func:`verify_tables`."""
    d = Path(folder)
    _recover(d)
    with folder_lock(d, shared=True):  # a build waits: the manifest and its files are read from one folder
        return _verified_locked(d)


def _verified_locked(d: Path) -> tuple[dict, dict[str, NDArray[np.float32]]]:
    manifest = read_manifest(d, recover=False)  # recovering takes the exclusive lock: not while we share it
    _check_manifest(d, manifest)
    integ = manifest["integrity"]
    arrays: dict[str, NDArray[np.float32]] = {}
    for role, channel in TABLE_FILES.items():
        name = manifest["files"][role]
        path = d / name

        def damaged(why: str) -> UserError:
            return UserError(f"{path}: damaged table file ({why}); {_rebuild_hint(d, manifest)}")

        if not path.is_file():
            raise damaged("missing")
        size = path.stat().st_size
        if size != integ["bytes"][name]:
            raise damaged(f"{size} bytes, the manifest says {integ['bytes'][name]}")
        if _sha256(path) != integ["sha256"][name]:
            raise damaged("content differs from the SHA-256 in the manifest")
        try:
            arr = read_exr(path, channel)
        except UserError as exc:
            raise damaged(str(exc).split(": ", 1)[-1]) from exc
        want = _expected_shape(role, manifest)
        if arr.shape != want:
            raise damaged(f"shape {arr.shape}, expected {want}")
        if not np.all(np.isfinite(arr)):
            raise damaged("NaN or Inf texels")
        if arr.size and float(arr.min()) < 0.0:
            raise damaged(f"negative texels (min {float(arr.min()):.3g})")
        arrays[role] = arr
    return manifest, arrays


def verify_tables(folder: str | os.PathLike) -> dict:
    """Check a table folder before use; returns its manifest.

    Checks the manifest's format version and the entries readers rely on,
    then each EXR's size and SHA-256 against the manifest, its channel,
    shape, finiteness and sign.  A failure raises :class:`.UserError` with
    one line naming the file and how to rebuild.  A replacement left
    half-done by a killed build is recovered first.
    """
    return _verified(folder)[0]


def load_tables(folder: str | os.PathLike, units: str | None = None) -> Tables:
    """Load a table folder written by :func:`write_tables` (verified first, :func:`verify_tables`)."""
    manifest, arrays = _verified(folder)
    sh = manifest["shading"]
    return Tables(
        spectrum=arrays["spectrum"].astype(np.float64),
        f_max_per_m=float(manifest["grid"]["f_max_per_m"]),
        psd_scale_m4={k: float(v) for k, v in manifest["normalisation"]["psd_scale_m4"].items()},
        n1=float(sh["n1"]),
        n2=float(sh["n2"]),
        units=units or manifest["normalisation"]["units_used"],
        glossy_exponent=float(sh["glossy_exponent"]),
        manifest=manifest,
        alias=arrays["alias"],
        direct=arrays["direct"],
        model=sh.get("model", DEFAULT_MODEL),
    )


def tables_up_to_date(folder: str | os.PathLike, key: str) -> bool:
    """True when ``folder`` holds verified tables (:func:`verify_tables`) built with cache key ``key``."""
    try:
        manifest = read_manifest(folder)
        if manifest.get("cache_key") != key:
            return False
        verify_tables(folder)
    except UserError:
        return False
    return True
