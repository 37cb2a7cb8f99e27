# SPDX-License-Identifier: GPL-3.0-or-later
"""What the panel's settings hold: the scan read, the tables they match, and when not to react.

The settings (:class:`~.properties.StructcolorSettings`) change in three
ways: the user edits one (an update callback), an operator fills in what it
read, or a preset sets many at once.  Only the first should re-read the scan
or look for cached tables; the others run inside :func:`suspended`.

* :func:`load_scan_into` reads the scan the settings point at and fills in
  what was read (size, pixel size, detected period, the height preview);
* :func:`refresh_from_cache` looks up the tables the settings describe and,
  when the cache holds them, shows them (:func:`show_tables`);
* :func:`scan_spec` and :func:`build_params` turn the settings into the
  scan-cache key and the :class:`~..precompute.params.BuildParams` of a build.

It reads the settings duck-typed (any object with the properties' names) and
imports nothing of the panel, properties or operators, so they all depend on
it and not on each other.  :mod:`.previews` only draws what it is given.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator
from pathlib import Path

from ..precompute.errors import UserError
from ..precompute.limits import check_band
from ..precompute.params import MEDIA, PARAMS, BuildParams, default_period_std_m
from . import jobs, previews

__all__ = [
    "suspended",
    "updates_suspended",
    "load_scan_into",
    "refresh_from_cache",
    "show_tables",
    "scan_spec",
    "build_params",
    "medium_ior",
    "settings_values",
    "in_blender_terms",
]

Report = Callable[[set[str], str], None]

_suspended = 0


@contextlib.contextmanager
def suspended() -> Iterator[None]:
    """Inside the block, settings' update callbacks do nothing (batch edits; nestable)."""
    global _suspended
    _suspended += 1
    try:
        yield
    finally:
        _suspended -= 1


def updates_suspended() -> bool:
    """True inside :func:`suspended`."""
    return _suspended > 0


def in_blender_terms(message: str) -> str:
    """A precompute message that names a command-line option, with the panel's field instead."""
    if "--pixel-size" in message:
        message = message.replace("give it with --pixel-size", "set Pixel Size (nm) in Import AFM Scan or the panel")
    if "give --period-mean" in message:
        message = message.replace("give --period-mean", "untick Use Detected Period and set Period Mean μ")
    return message


def _report(report: Report | None, level: str, message: str) -> None:
    if report is not None:
        report({level}, message)
    else:
        print(f"structcolor: {level.lower()}: {message}")


# ----------------------------------------------------------------------------------- settings → inputs
def scan_spec(settings) -> jobs.ScanSpec:
    """Where the settings say the scan comes from (the key of the in-memory scan cache)."""
    import os

    import bpy

    path = bpy.path.abspath(settings.filepath) if settings.source == "FILE" else ""
    try:
        mtime = os.stat(path).st_mtime_ns if path else 0
    except OSError:
        mtime = 0
    channel = settings.channel if settings.channels_csv else None
    return jobs.ScanSpec(
        source=settings.source,
        filepath=path,
        channel=channel or None,
        pixel_size_m=settings.pixel_size_nm * 1e-9 if settings.pixel_size_nm > 0 else None,
        grating_period_m=settings.grating_period_nm * 1e-9,
        mtime_ns=mtime,
    )


def _typed(value: float) -> float:
    """A float setting as the user typed it: Blender stores 0.41 as the float32 0.4099999964…, this gives 0.41.

    The shortest decimal that is the same float32, so the panel's tables have the
    cache key of the same values on the command line.
    """
    import numpy as np

    return float(np.format_float_positional(np.float32(value), unique=True, trim="-"))


def medium_ior(settings) -> float:
    """n₁ of the chosen medium."""
    if settings.medium == "AIR":
        return MEDIA["air"]
    if settings.medium == "WATER":
        return MEDIA["water"]
    return _typed(settings.medium_ior_custom)


def build_params(settings) -> BuildParams:
    """The validated :class:`BuildParams` of the settings (SI units).

    Raises
    ------
    UserError
        A value out of range (e.g. σ ≥ μ), named as in the panel.
    """
    def si(field: str) -> float:
        d = PARAMS[field]
        return d.to_si(_typed(getattr(settings, d.prop)))

    if settings.use_detected_period:
        mean_m = std_m = None
    else:
        mean_m, std_m = si("period_mean_m"), si("period_std_m")
        check_band(mean_m, std_m, ("Period Mean μ", "Period Spread σ"))  # the CLI's rule, named as in the panel
    coherence_m = si("coherence_fwhm_m")  # 0 in the panel: off (inf)
    return BuildParams(
        period_mean_m=mean_m,
        period_std_m=std_m,
        filter=settings.filter,
        layers_sigma_per_um=_typed(settings.layers_sigma_per_um),
        coherence_fwhm_m=coherence_m,
        medium_ior=medium_ior(settings),
        material_ior=_typed(settings.material_ior),
        resolution=int(settings.resolution),
        units=str(settings.units),
        model=str(settings.model),
    )


def settings_values(params: BuildParams, fields: tuple[str, ...] | None = None) -> dict[str, object]:
    """The settings that give ``params`` (the inverse of :func:`build_params`), by property name.

    ``fields`` picks :class:`BuildParams` fields (default: every one the panel
    has); a medium of a named index is its enum item, another is ``CUSTOM``.
    """
    out: dict[str, object] = {}
    for field in fields or tuple(PARAMS):
        d = PARAMS[field]
        value = getattr(params, field)
        if field == "medium_ior":
            named = {v: k.upper() for k, v in MEDIA.items()}
            out["medium"] = named.get(value, "CUSTOM")
            if out["medium"] == "CUSTOM":
                out["medium_ior_custom"] = float(value)
        elif d.prop is None:
            continue
        elif field == "resolution":
            out[d.prop] = str(int(value))  # an enum of sizes
        elif d.choices:
            out[d.prop] = str(value)
        elif value is None:
            continue  # μ, σ: detected
        else:
            out[d.prop] = d.to_panel(value)
    return out


# ----------------------------------------------------------------------------------- the scan
def load_scan_into(settings, report: Report | None = None) -> bool:
    """Read the scan the settings point at and fill in what was read.

    Sets size, pixel size, the detected period and orientation, the height
    preview, and (when the detected period is used) μ and σ from it; then
    shows cached tables that match (:func:`refresh_from_cache`).  Returns
    False after reporting the failure.
    """
    from ..precompute.detect import detect_period

    try:
        with suspended():
            ok = _read_scan(settings, detect_period, report)
    finally:
        refresh_from_cache(settings)
    return ok


def _read_scan(settings, detect_period, report: Report | None) -> bool:
    try:
        hf = jobs.load_scan(scan_spec(settings))
        if settings.source == "FILE":
            from ..precompute.readers import check_heights

            check_heights(hf, [c for c in settings.channels_csv.split("\t") if c])
        period = detect_period(hf)
    except UserError as exc:
        settings.scan_loaded = False
        settings.status = in_blender_terms(str(exc))
        _report(report, "ERROR", settings.status)
        return False
    settings.scan_rows, settings.scan_cols = hf.shape
    settings.scan_pixel_y_nm = hf.pixel_size_m[0] * 1e9
    settings.scan_pixel_x_nm = hf.pixel_size_m[1] * 1e9
    settings.scan_format = hf.format
    settings.scan_hash = hf.content_hash()
    settings.detected_prominence = float(period.prominence)
    settings.detected_confidence = float(period.confidence)
    settings.detected_reason = period.reason
    if math.isfinite(period.period_m):
        settings.detected_period_nm = period.period_m * 1e9
        settings.detected_orientation_deg = float(period.orientation_deg)
        if settings.use_detected_period:
            settings.period_mean_nm = period.period_m * 1e9
            settings.period_std_nm = default_period_std_m(period.period_m) * 1e9
    else:
        settings.detected_period_nm = 0.0
        settings.detected_orientation_deg = 0.0
        if settings.use_detected_period:
            settings.use_detected_period = False
            _report(report, "WARNING", f"{Path(hf.source).name or hf.format}: {period.reason}; "
                    "keeping the preset's Period Mean μ and Spread σ")
    settings.scan_loaded = True
    settings.tables_ready = False
    settings.status = f"read {hf.format} scan {hf.shape[1]}×{hf.shape[0]} px"
    previews.draw_scan(hf)
    return True


# ----------------------------------------------------------------------------------- the tables
def show_tables(settings, folder: str | Path) -> None:
    """Record a table folder's facts in the settings (band, reach) and draw its previews."""
    from ..precompute.first_order import first_order_note
    from ..precompute.tables import load_tables, reach_summary

    tables = load_tables(folder)
    m = tables.manifest
    settings.diffraction_visible = bool(m.get("diffraction_visible", True))
    medium = m.get("medium")
    settings.reach_text = (reach_summary(medium, float(m["shading"]["n1"])) or "") if medium else ""
    band = m.get("band", {})
    settings.first_order_text = first_order_note(m["first_order"], band.get("band_rms_m")) or ""
    if band:
        settings.band_text = (
            f"μ {band['period_mean_m'] * 1e9:.0f} nm, σ {band['period_std_m'] * 1e9:.0f} nm, "
            f"band {band['band_m'][0] * 1e9:.0f}–{band['band_m'][1] * 1e9:.0f} nm"
        )
    previews.draw_tables(tables, float(settings.slice_theta_deg))


def refresh_from_cache(settings) -> None:
    """After a parameter change: show cached tables that match, else mark the tables stale.

    Called from property update callbacks, so it never raises; does nothing
    inside :func:`suspended`.
    """
    if updates_suspended():
        return
    from ..precompute.tables import tables_up_to_date

    try:
        if settings.source == "FILE" and not settings.scan_loaded:
            return
        hf = jobs.load_scan(scan_spec(settings))
        folder, key = jobs.table_location(hf, build_params(settings), float(settings.glossy_exponent))
        if tables_up_to_date(folder, key):
            with suspended():
                show_tables(settings, folder)
                settings.tables_ready = True
                settings.table_dir = str(folder)
                settings.table_key = key
        else:
            settings.tables_ready = False
    except Exception as exc:  # an update callback must not raise into Blender
        settings.tables_ready = False
        settings.status = str(exc)
