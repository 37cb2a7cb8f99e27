# SPDX-License-Identifier: GPL-3.0-or-later
"""Table builds: the cache folder, the scan cache and a cancellable background job.

:class:`TableJob` runs :func:`~..precompute.tables.build_tables` in a Python
thread (NumPy releases the GIL in its FFTs, so Blender stays responsive);
the modal operator polls :attr:`TableJob.fraction` on a timer.  Cancelling
makes the progress callback raise :class:`Cancelled`, which unwinds the build
before anything is written.  Nothing here touches ``bpy.data``.
"""

from __future__ import annotations

import dataclasses
import getpass
import os
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

from ..precompute.heightfield import HeightField
from ..precompute.params import BuildParams

__all__ = [
    "Cancelled",
    "ScanSpec",
    "TableJob",
    "build_sync",
    "cache_root",
    "cache_size",
    "clear_cache",
    "human_size",
    "load_scan",
    "remember",
    "table_location",
    "user_folder",
]

#: Overrides the user folder (tables, presets); used by tests and render farms.
ENV_USER_DIR = "STRUCTCOLOR_USER_DIR"
#: Units the add-on builds tables in (the paper's relative convention).
UNITS = "relative"  # the default; the panel's Brightness Units may choose "physical"


class Cancelled(Exception):
    """Raised inside the build when the user pressed ESC."""


def _root_package() -> str:
    """``bl_ext.<repo>.structcolor`` when running as an extension, else ``structcolor``."""
    return (__package__ or "structcolor").rpartition(".")[0]


def user_folder(sub: str) -> Path:
    """The extension's user folder ``sub`` (created), or a per-user temp folder outside an extension."""
    env = os.environ.get(ENV_USER_DIR)
    if env:
        path = Path(env) / sub
    else:
        path = None
        pkg = _root_package()
        if pkg.startswith("bl_ext."):
            try:
                import bpy

                path = Path(bpy.utils.extension_path_user(pkg, path=sub, create=True))
            except (ValueError, KeyError, ImportError, OSError):
                path = None
        if path is None:
            path = Path(tempfile.gettempdir()) / f"structcolor-{getpass.getuser()}" / sub
    path.mkdir(parents=True, exist_ok=True)
    return path


def cache_root() -> Path:
    """Where table folders are cached, one per cache key."""
    return user_folder("tables")


def cache_size() -> tuple[int, int]:
    """Bytes and number of table sets in the cache."""
    total, count = 0, 0
    root = cache_root()
    for d in root.iterdir():
        if d.is_dir():
            count += 1
            total += sum(f.stat().st_size for f in d.rglob("*") if f.is_file())
    return total, count


def clear_cache(keep: set[Path] | None = None) -> tuple[int, int]:
    """Delete the cached table sets except those in ``keep``; returns (bytes freed, sets kept)."""
    import shutil

    keep = {Path(p).resolve() for p in (keep or set())}
    freed, kept = 0, 0
    for d in cache_root().iterdir():
        if not d.is_dir():
            continue
        if d.resolve() in keep:
            kept += 1
            continue
        size = sum(f.stat().st_size for f in d.rglob("*") if f.is_file())
        shutil.rmtree(d, ignore_errors=True)
        if not d.exists():
            freed += size
    return freed, kept


def human_size(n: int) -> str:
    """``1.9 MB``-style size."""
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000.0
    return f"{n:.1f} GB"


@dataclass(frozen=True)
class ScanSpec:
    """Where a height-field comes from (hashable: the in-memory scan cache key)."""

    source: str = "FILE"
    filepath: str = ""
    channel: str | None = None
    pixel_size_m: float | None = None
    grating_period_m: float = 1e-6
    mtime_ns: int = 0

    def replace(self, **changes: object) -> "ScanSpec":
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)


_SCANS: dict[ScanSpec, HeightField] = {}
_SCANS_MAX = 4


def load_scan(spec: ScanSpec) -> HeightField:
    """Read (or synthesise) a scan, cached in memory by :class:`ScanSpec`.

    Raises
    ------
    UserError
        The reader's message: unreadable file, missing channel, no pixel size.
    """
    if spec in _SCANS:
        return _SCANS[spec]
    if spec.source == "EGG_SAC":
        from ..precompute.synthetic import egg_sac_like

        hf = egg_sac_like(size_px=1024)
    elif spec.source == "GRATING":
        from ..precompute.synthetic import sinusoidal_grating

        hf = sinusoidal_grating(spec.grating_period_m, 100e-9, size_px=512)
    else:
        from ..precompute.errors import UserError
        from ..precompute.readers import read_scan

        if not spec.filepath:
            raise UserError("no scan file: import one (Import AFM Scan) or choose a built-in sample as Source")
        hf = read_scan(spec.filepath, channel=spec.channel, pixel_size_m=spec.pixel_size_m)
    remember(spec, hf)
    return hf


def remember(spec: ScanSpec, hf: HeightField) -> None:
    """Cache ``hf`` under ``spec`` too (the same scan reached by another spec)."""
    if len(_SCANS) >= _SCANS_MAX:
        _SCANS.pop(next(iter(_SCANS)))
    _SCANS[spec] = hf


def table_location(hf: HeightField, params: BuildParams, glossy_exponent: float) -> tuple[Path, str]:
    """Cache folder and manifest cache key of the tables for these inputs.

    The key (:func:`~..precompute.tables.cache_key`) covers the scan and
    every :class:`BuildParams` field, glossy exponent and units included.
    """
    from ..precompute.tables import cache_folder, cache_key

    key = cache_key(hf.content_hash(), params.replace(glossy_exponent=float(glossy_exponent)))
    return cache_folder(cache_root(), key), key


def build_sync(
    hf: HeightField,
    params: BuildParams,
    glossy_exponent: float,
    progress=None,
) -> Path:
    """Build and write the tables unless the cache already holds them; return the folder."""
    from ..precompute.tables import build_tables, tables_up_to_date, write_tables

    folder, key = table_location(hf, params, glossy_exponent)
    if tables_up_to_date(folder, key):
        return folder
    tables = build_tables(hf, params, progress=progress, units=params.units, glossy_exponent=glossy_exponent)
    return write_tables(tables, folder)


class TableJob:
    """A table build in a background thread.

    Attributes read by the UI thread: :attr:`fraction` (0–1), :attr:`message`,
    :attr:`done`, and after ``done`` either :attr:`result` (the folder) or
    :attr:`error` (the exception, :class:`Cancelled` when cancelled).
    """

    def __init__(self, hf: HeightField, params: BuildParams, glossy_exponent: float) -> None:
        self.hf = hf
        self.params = params
        self.glossy_exponent = glossy_exponent
        self.fraction = 0.0
        self.message = "starting"
        self.result: Path | None = None
        self.error: BaseException | None = None
        self._cancel = threading.Event()
        self._thread = threading.Thread(target=self._run, name="structcolor-tables", daemon=True)

    def start(self) -> "TableJob":
        """Start the thread; returns self."""
        self._thread.start()
        return self

    def _progress(self, fraction: float, message: str) -> None:
        if self._cancel.is_set():
            raise Cancelled("cancelled")
        self.fraction = float(fraction)
        self.message = str(message)

    def _run(self) -> None:
        try:
            self.result = build_sync(self.hf, self.params, self.glossy_exponent, progress=self._progress)
            self.fraction = 1.0
        except BaseException as exc:  # reported on the UI thread
            self.error = exc

    @property
    def done(self) -> bool:
        """True once the thread has finished (built, failed or cancelled)."""
        return not self._thread.is_alive() and (self.result is not None or self.error is not None)

    def cancel(self, wait_s: float = 5.0) -> None:
        """Ask the build to stop at its next progress report and wait for the thread."""
        self._cancel.set()
        if self._thread.is_alive():
            self._thread.join(wait_s)
