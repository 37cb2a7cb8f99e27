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
from .errors import UserError, errno_from_text, native_output_captured, os_error_cause, os_error_line, os_errors_named
from .manifest_schema import MAX_BYTES, ManifestError, check_manifest, params_from_manifest, parse_manifest
from .params import cli_options
from .table_layout import TABLES_FORMAT, Tables

__all__ = [
    "TABLE_FILES",
    "source_kind",
    "snapshot_tables",
    "snapshot_intact",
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
    try:
        with native_output_captured() as captured:
            OpenEXR.File(header, channels).write(str(path))
    except OSError:
        raise
    except Exception as exc:  # OpenEXR reports the system's refusal as text ("File too large.")
        text = f"{exc} {captured.text}"
        raise OSError(errno_from_text(text), text.strip()[:200], str(path)) from exc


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
    from .validate import _check_names, _probe_writable, check_folder_target

    out = Path(out_dir)
    _check_names(out, name)
    if out.is_symlink() and not out.exists():
        raise UserError(f"{name}: '{out}' is a broken link")
    check_folder_target(out, name)
    if out.is_dir():  # a replacement is filled beside the folder, then renamed: its parent must take new entries
        _probe_writable(out.parent if str(out.parent) else Path("."), out, name)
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

        def refused(exc: OSError, name: str) -> UserError:  # the folder the user named, not the temporary one
            return UserError(f"{Path(out_dir) / name}: cannot write ({os_error_cause(exc)}); "
                             "nothing was replaced")

        for role, data in arrays.items():
            if data is None:
                raise ValueError(f"write_tables: no '{role}' table to write")
            name = names[role]
            try:
                _write_exr(tmp / name, data)
                sha[name], size[name] = _sha256(tmp / name), (tmp / name).stat().st_size
            except OSError as exc:
                raise refused(exc, name) from exc
            fault_point(f"file:{name}")
        manifest["files"] = names
        manifest["integrity"] = {"sha256": sha, "bytes": size}
        try:
            (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2, allow_nan=False), encoding="utf-8")
        except OSError as exc:
            raise refused(exc, "manifest.json") from exc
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
            params_from_manifest(manifest["params"])
            opts = " ".join(shlex.quote(o) for o in cli_options(manifest["params"])) or "(default options)"
        except (UserError, ManifestError, TypeError, ValueError, KeyError, AttributeError):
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
        manifest = parse_manifest(_read_bounded(mpath))
    except OSError as exc:
        raise UserError(f"{mpath}: cannot read the manifest ({os_error_cause(exc)}); {_rebuild_hint(d, None)}") from exc
    except ValueError as exc:
        raise UserError(f"{mpath}: damaged manifest ({exc}); {_rebuild_hint(d, None)}") from exc
    if not isinstance(manifest, dict):
        raise UserError(f"{mpath}: damaged manifest (not a JSON object); {_rebuild_hint(d, None)}")
    return manifest
def _read_bounded(path: Path) -> bytes:
    """A manifest's bytes, refused past :data:`.manifest_schema.MAX_BYTES` without reading it all."""
    with open(path, "rb") as f:
        blob = f.read(MAX_BYTES + 1)
    return blob


def _check_manifest(d: Path, manifest: dict) -> None:
    """The format number, then every field and relation of :mod:`.manifest_schema`: one line naming the field."""
    mpath = d / "manifest.json"
    fmt = manifest.get("structcolor_tables")
    if fmt != TABLES_FORMAT or type(fmt) is not int:
        raise UserError(f"{mpath}: tables of format {fmt!r:.40}, this version reads format {TABLES_FORMAT}; {_rebuild_hint(d, manifest)}")
    try:
        check_manifest(manifest)
    except ManifestError as exc:
        raise UserError(f"{mpath}: damaged manifest ({exc}); {_rebuild_hint(d, manifest)}") from None


def _expected_shape(role: str, manifest: dict) -> tuple[int, ...]:
    n = manifest["grid"]["resolution"]
    r = manifest["direct"]["resolution"]
    return {"spectrum": (n, n), "alias": (n, n, 3), "rgb_weights": (1, wavelengths_nm(1.0).size, 3), "direct": (r * len(manifest["direct"]["blur_levels"]), r, 3)}[role]


def _spectrum_content(arr: NDArray, manifest: dict, _arrays: dict) -> str | None:
    """The spectrum's texels sum to the manifest's ``spectrum_sum`` (float32 storage: 1e-5)."""
    want = float(manifest["normalisation"]["spectrum_sum"])
    got = float(arr.sum(dtype=np.float64))
    if not abs(got - want) <= 1e-5 * max(want, 1e-30):
        return f"its texels sum to {got:.6g}, the manifest's spectrum_sum is {want:.6g}"
    return None


def _alias_content(arr: NDArray, _manifest: dict, arrays: dict) -> str | None:
    """Buckets of (threshold in [0, 1], texel, alias texel): every texel once, probabilities the spectrum's.

    Sampling a bucket uniformly gives texel k with probability
    ``(Σ threshold over k's bucket + Σ (1 − threshold) over buckets aliasing to k) / N²``;
    that must be the spectrum's share of k, so a swapped or foreign file is caught
    even when its hash was rewritten to match.
    """
    spectrum = arrays["spectrum"].astype(np.float64).ravel()
    m = spectrum.size
    flat = arr.reshape(-1, 3).astype(np.float64)
    thr, texel, alias = flat[:, 0], flat[:, 1], flat[:, 2]
    total = float(spectrum.sum())
    if not total > 0:
        return None if not np.any(flat) else "buckets for a spectrum without power"
    if float(thr.max()) > 1.0:
        return f"keep thresholds up to {float(thr.max()):.3g}, above 1"
    for name, idx in (("texel", texel), ("alias texel", alias)):
        if np.any(idx != np.floor(idx)) or float(idx.max()) >= m:
            return f"{name} indices that are not whole numbers below {m}"
    texel_i, alias_i = texel.astype(np.int64), alias.astype(np.int64)
    if np.any(np.bincount(texel_i, minlength=m) != 1):
        return "buckets that do not hold every texel once"
    prob = (np.bincount(texel_i, weights=thr, minlength=m) + np.bincount(alias_i, weights=1.0 - thr, minlength=m)) / m
    err = float(np.abs(prob - spectrum / total).max())
    if err > 1e-4 * float(prob.max()) + 1e-6 / m:
        return f"its sampling probabilities differ from the spectrum's by {err:.3g}"
    return None


def _rgb_weights_content(arr: NDArray, _manifest: dict, _arrays: dict) -> str | None:
    """The spectral weights are this version's (CIE 1931 2° × D65, a fixed table)."""
    err = float(np.abs(arr[0].astype(np.float64) - rgb_weights()).max())
    return None if err <= 1e-6 else f"weights differ from CIE 1931 x D65's by {err:.3g}"


def _direct_content(arr: NDArray, manifest: dict, _arrays: dict) -> str | None:
    """L(s) is zero where the spectrum has no power (its integral over the spectrum)."""
    if float(manifest["normalisation"]["spectrum_sum"]) <= 0 and np.any(arr):
        return "light for a spectrum without power"
    return None


#: Checks of each file's content by its role (after channel, shape, finiteness and sign).
_CONTENT: dict[str, Callable[[NDArray, dict, dict], str | None]] = {
    "spectrum": _spectrum_content,
    "alias": _alias_content,
    "rgb_weights": _rgb_weights_content,
    "direct": _direct_content,
}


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
        why = _CONTENT[role](arr, manifest, arrays)
        if why:
            raise damaged(f"not a {role} table: {why}")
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


def source_kind(path: str | os.PathLike) -> str:
    """``"folder"``, ``"file"`` or ``"missing"``, decided under the folder's shared lock.

    A rebuild swaps a table folder by two renames under the exclusive lock; in
    between the path does not exist.  Asked under the lock (after finishing what a
    killed build left), a folder being rebuilt is a folder, never "missing" nor
    "a file".
    """
    p = Path(path)
    _recover(p)
    with folder_lock(p, shared=True):
        try:
            st = p.stat()
        except FileNotFoundError:
            return "missing"
        except OSError as exc:
            raise UserError(os_error_line(exc, p, "access")) from None
    import stat as _stat

    return "folder" if _stat.S_ISDIR(st.st_mode) else "file"


def snapshot_tables(folder: str | os.PathLike, dest: str | os.PathLike) -> dict:
    """Copy a verified table folder into the new private folder ``dest``; returns its manifest.

    Verification and copy happen under the folder's shared lock (no build swaps it
    meanwhile); the copy is then checked against the manifest's SHA-256 of each
    file, so whatever moved or rewrote the folder without the lock is caught too.
    A render gives Cycles the copy: it reads the files by path long after this.
    Errors name ``folder`` (and the rebuild), not the private copy.
    """
    import shutil

    d, out = Path(folder), Path(dest)
    _recover(d)
    with folder_lock(d, shared=True):
        manifest, _ = _verified_locked(d)
        with os_errors_named(out, "write a private copy of the tables"):
            os.mkdir(out, 0o700)
        names = ["manifest.json", *(manifest["files"][role] for role in TABLE_FILES)]
        for name in names:
            try:
                shutil.copyfile(d / name, out / name)
            except FileNotFoundError as exc:
                raise UserError(f"{d / name}: the table file went away while it was read (moved or deleted); "
                                f"{_rebuild_hint(d, manifest)}") from exc
            except OSError as exc:
                raise UserError(os_error_line(exc, out / name, "copy the tables")) from exc
    snapshot_intact(out, d, manifest)
    return manifest


def snapshot_intact(snapshot: str | os.PathLike, origin: str | os.PathLike, manifest: dict | None = None) -> None:
    """Raise a :class:`.UserError` unless every table file of ``snapshot`` still has its manifest's size and SHA-256.

    ``origin`` is the folder the snapshot was copied from (the one the message names).
    """
    s, d = Path(snapshot), Path(origin)
    if manifest is None:
        try:
            manifest = read_manifest(s, recover=False)
            _check_manifest(s, manifest)
        except UserError as exc:
            raise UserError(f"{d}: the private copy of the tables changed during the render ({exc})") from None
    integ = manifest["integrity"]
    for role in TABLE_FILES:
        name = manifest["files"][role]
        try:
            good = (s / name).stat().st_size == integ["bytes"][name] and _sha256(s / name) == integ["sha256"][name]
        except OSError:
            good = False
        if not good:
            raise UserError(f"{d / name}: the copy of this table changed or went away during the render; "
                            f"nothing written; {_rebuild_hint(d, manifest)}")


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
