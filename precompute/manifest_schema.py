"""The manifest of a table folder: one schema, strictly checked before anything is read from it.

:data:`FIELDS` declares every field a build writes (dotted path -> type and
range); :data:`RULES` the relations between fields that a damaged manifest
breaks although each field on its own looks valid (the direct table's extent
against the period scale it serves, visibility against the reach, the cache
key against the scan and parameters).  Adding a manifest field is one line in
:data:`FIELDS`; ``tests/test_manifest_schema.py`` fails while a field that
``build_tables`` writes is not declared here.

:func:`check_manifest` raises :class:`ManifestError` naming the field and what
is wrong with it; :func:`parse_manifest` refuses what ``json`` would read but
no build writes (NaN, Infinity, nesting deeper than :data:`MAX_DEPTH`, more
than :data:`MAX_BYTES`) before parsing it.  Pure Python (no NumPy).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Callable
from pathlib import PurePosixPath

from .limits import LIMITS
from .validate import is_finite_number

__all__ = ["FIELDS", "RULES", "MAX_DEPTH", "MAX_BYTES", "ManifestError", "parse_manifest", "check_manifest",
           "params_from_manifest"]

#: Deepest nesting a manifest may have (a build writes 3: ``integrity.sha256.<file>``).
MAX_DEPTH = 6
#: Largest manifest read (a build writes about 5 kB).
MAX_BYTES = 1 << 20
#: Longest text field (the descriptions are a few hundred characters; a scan source is a path).
MAX_TEXT = 8192


class ManifestError(ValueError):
    """A manifest that breaks :data:`FIELDS` or :data:`RULES`: ``field`` and what is wrong (``why``)."""

    def __init__(self, field: str, why: str) -> None:
        super().__init__(f"'{field}' {why}")
        self.field = field
        self.why = why


Check = Callable[[object], "str | None"]  # what is wrong with a value, or None


def _shown(v: object) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def number(lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False, integer: bool = False,
           nullable: bool = False) -> Check:
    """A finite JSON number (not a bool) in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``); whole with ``integer``."""

    def check(v: object) -> str | None:
        if v is None and nullable:
            return None
        kind = "a whole number" if integer else "a finite number"
        if not is_finite_number(v) or (integer and type(v) is not int):
            return f"= {_shown(v)} is not {kind}{' or null' if nullable else ''}"
        x = float(v)  # type: ignore[arg-type]
        if (x <= lo if lo_open else x < lo) or x > hi:
            return f"= {v!r} is outside {'(' if lo_open else '['}{lo:g}, {hi:g}]"
        return None

    return check


def limit(key: str, **kw: object) -> Check:
    """A number within :data:`.limits.LIMITS` ``[key]`` (the range the build parameters obey)."""
    r = LIMITS[key]
    return number(r.lo, r.hi, **kw)  # type: ignore[arg-type]


def text(max_len: int = MAX_TEXT, choices: tuple[str, ...] | None = None, pattern: str | None = None) -> Check:
    """A string (of ``choices``, or matching ``pattern``), at most ``max_len`` characters."""

    def check(v: object) -> str | None:
        if not isinstance(v, str):
            return f"= {_shown(v)} is not text"
        if choices is not None and v not in choices:
            return f"= {_shown(v)} is not one of {', '.join(choices)}"
        if pattern is not None and not re.fullmatch(pattern, v):
            return f"= {_shown(v)} is not of the form {pattern}"
        if len(v) > max_len:
            return f"is {len(v)} characters long (at most {max_len})"
        return None

    return check


def flag() -> Check:
    """``true`` or ``false``."""
    return lambda v: None if isinstance(v, bool) else f"= {_shown(v)} is not true or false"


def pair(item: Check, n: int = 2, nullable: bool = False) -> Check:
    """A list of ``n`` values each passing ``item`` (``null`` with ``nullable``)."""

    def check(v: object) -> str | None:
        if v is None and nullable:
            return None
        if not isinstance(v, list) or len(v) != n:
            return f"= {_shown(v)} is not a list of {n}"
        for x in v:
            why = item(x)
            if why:
                return f"= {_shown(v)}: an item {why}"
        return None

    return check


def numbers(item: Check, min_len: int, max_len: int) -> Check:
    """A list of ``min_len`` … ``max_len`` values each passing ``item``."""

    def check(v: object) -> str | None:
        if not isinstance(v, list) or not min_len <= len(v) <= max_len:
            return f"= {_shown(v)} is not a list of {min_len} to {max_len} values"
        for x in v:
            why = item(x)
            if why:
                return f"= {_shown(v)}: an item {why}"
        return None

    return check


class optional:  # noqa: N801 - reads as a check maker in FIELDS
    """A field older folders of the same format may lack (a reader derives it then); if present, ``check``."""

    def __init__(self, check: Check) -> None:
        self.check = check

    def __call__(self, v: object) -> str | None:
        return self.check(v)


def table_file() -> Check:
    """A bare ``*.exr`` file name inside the folder (no path)."""

    def check(v: object) -> str | None:
        if not isinstance(v, str) or not v.endswith(".exr") or PurePosixPath(v).name != v or "\\" in v or v in (".exr",):
            return f"= {_shown(v)} is not a file name ending .exr"
        return None

    return check


def plain(depth: int = 2, nullable: bool = False) -> Check:
    """Free-form notes (a dict of text, finite numbers, flags and nulls, nested at most ``depth``; or null)."""

    def leaf_ok(v: object, d: int) -> bool:
        if v is None or isinstance(v, bool) or is_finite_number(v):
            return True
        if isinstance(v, str):
            return len(v) <= MAX_TEXT
        if isinstance(v, dict) and d > 0:
            return all(isinstance(k, str) and leaf_ok(x, d - 1) for k, x in v.items())
        if isinstance(v, list) and d > 0:
            return len(v) <= 64 and all(leaf_ok(x, d - 1) for x in v)
        return False

    return lambda v: (None if (v is None and nullable) or (isinstance(v, dict) and leaf_ok(v, depth))
                      else "is not a table of notes (text, numbers)")


def params_from_manifest(v: object) -> "object":
    """The :class:`~.params.BuildParams` a manifest's ``params`` records, type-checked field by field.

    Raises
    ------
    ManifestError
        ``params.<field>`` missing, unknown, of the wrong type, or refused by
        :class:`~.params.BuildParams` (its ranges).
    """
    from .errors import UserError
    from .params import BuildParams

    if not isinstance(v, dict):
        raise ManifestError("params", f"= {_shown(v)} is not a table of build parameters")
    fields = {f.name: f for f in dataclasses.fields(BuildParams)}
    for name in v:
        if name not in fields:
            raise ManifestError(f"params.{name}", "is not a build parameter")
    kw: dict[str, object] = {}
    for name, f in fields.items():
        if name not in v:
            raise ManifestError(f"params.{name}", "is missing")
        x, default = v[name], f.default
        # JSON has no inf: to_json writes an infinite float (coherence off) as null
        if isinstance(default, bool):
            ok = isinstance(x, bool)
        elif isinstance(default, int):
            ok = type(x) is int
        elif isinstance(default, str):
            ok = isinstance(x, str) and len(x) <= 64
        else:  # float, or a float that may be None
            ok = x is None or is_finite_number(x)
            if x is None and isinstance(default, float):
                x = math.inf
        if not ok:
            raise ManifestError(f"params.{name}", f"= {_shown(v[name])} is not of the parameter's type")
        kw[name] = x
    try:
        return BuildParams(**kw)
    except UserError as exc:
        raise ManifestError("params", f"is refused ({exc})") from None


#: Every field a build writes: dotted path -> its check.  Maps keyed by file name (``integrity.*``) are
#: checked by :func:`_integrity`; ``params`` by :func:`params_from_manifest`.
FIELDS: dict[str, Check] = {
    "generator": text(200),
    "cache_key": text(pattern="[0-9a-f]{64}"),
    "scan.source": text(),
    "scan.format": text(64),
    "scan.channel": text(1024),
    "scan.content_sha256": text(pattern="[0-9a-f]{64}"),
    "scan.shape": pair(number(1, 6000 * 6000, integer=True)),
    "scan.pixel_size_m": pair(limit("pixel_size_m")),
    "scan.invalid_count": number(0, 6000 * 6000, integer=True),
    "detected.period_m": number(0, math.inf, lo_open=True, nullable=True),
    "detected.orientation_deg": number(-360, 360, nullable=True),
    "detected.prominence": number(0, 1e300, nullable=True),
    "band.period_mean_m": limit("period_mean_m"),
    "band.period_std_m": limit("period_std_m"),
    "band.band_per_m": pair(number(0, 1e15, lo_open=True)),
    "band.band_m": pair(number(0, 1.0, lo_open=True)),
    "band.band_variance_m2": number(0, 1e-6),
    "band.band_rms_m": number(0, 1e-3),
    "band.layer_blur_kept": number(0, 1.001),  # share of the band's power the layer blur kept (1 up to rounding)
    "band.power": text(),
    "grid.resolution": limit("resolution", integer=True),
    "grid.f_max_per_m": number(0, 1e15, lo_open=True),
    "grid.texel_per_m": number(0, 1e15, lo_open=True),
    "grid.power_band_per_m": optional(pair(number(0, 1e16))),  # the add-on derives it from the spectrum if absent
    "grid.layout": text(),
    "normalisation.spectrum_units": text(),
    "normalisation.psd_scale_m4.physical": number(0, 1.0),
    "normalisation.psd_scale_m4.relative": number(0, 1.0),
    "normalisation.units_used": text(choices=("relative", "physical")),
    "normalisation.reference_rms_m": limit("reference_rms_m"),
    "normalisation.relative_peak": plain(),
    "normalisation.spectrum_sum": number(0, 1e30),
    "normalisation.description.physical": text(),
    "normalisation.description.relative": text(),
    "shading.n1": limit("medium_ior"),
    "shading.n2": limit("material_ior"),
    "shading.r0": number(0, 1),
    "shading.glossy_exponent": limit("glossy_exponent"),
    "shading.glossy_alpha": number(0, 1, lo_open=True),
    "shading.lobe_alpha": number(0, 1, lo_open=True),
    "shading.model": text(choices=("rayleigh-rice", "paper")),
    "shading.glossy_fresnel": text(64),
    "shading.scatter_blur_s": number(0, 1),
    "shading.scatter_blur": text(),
    "direct.resolution": number(LIMITS["direct_resolution"].lo, LIMITS["direct_resolution"].hi * 4, integer=True),
    "direct.s_max": number(2.0, 8.0),  # 2 × the largest period scale served (1 … 4)
    "direct.period_scale_max": number(1.0, 4.0),
    "direct.blur_levels": numbers(number(0, 8.0, lo_open=True), 1, 16),  # period scales the L(s) levels serve
    "direct.blur_sigma_s": numbers(number(0, 8.0), 1, 16),  # per blur level
    "direct.lam_step_nm": number(0, 100, lo_open=True),
    "direct.units": text(choices=("relative", "physical")),
    "medium.diffraction_visible": flag(),
    "medium.reachable_nm": pair(number(300, 1000), nullable=True),
    "medium.f_min_power_per_m": number(0, 1e16, nullable=True),
    "diffraction_visible": flag(),
    "wavelengths_nm": pair(number(0, 1000, lo_open=True), 3),  # start, stop, step
    "files.spectrum": table_file(),
    "files.alias": table_file(),
    "files.rgb_weights": table_file(),
    "files.direct": table_file(),
    "first_order.rayleigh_parameter": number(0, 1e12),
    "first_order.limit": number(0, 1e3, lo_open=True),
    "first_order.within": flag(),
    "first_order.albedo_over_fresnel": number(0, 1e12, nullable=True),
    "first_order.albedo_at": plain(nullable=True),  # where the white furnace was read (null when it was not)
    "first_order.albedo_bound_holds": flag(),
    "first_order.model": text(choices=("rayleigh-rice", "paper")),
    "first_order.rule": text(),
    "seconds": number(0, 1e9),
}

#: Top-level entries checked as a whole rather than field by field.
_WHOLE = ("structcolor_tables", "params", "integrity")


def _lookup(manifest: dict, dotted: str) -> object:
    v: object = manifest
    for part in dotted.split("."):
        if not isinstance(v, dict) or part not in v:
            raise KeyError(dotted)
        v = v[part]
    return v


def _missing(manifest: dict, dotted: str) -> ManifestError:
    """The error for a field not found: a parent that is there but not a table (``"shading": null``), else the field."""
    parts = dotted.split(".")
    node: object = manifest
    for i, part in enumerate(parts[:-1]):
        if not isinstance(node, dict) or part not in node:
            break
        node = node[part]
        if not isinstance(node, dict):
            return ManifestError(".".join(parts[: i + 1]), f"= {_shown(node)} is not a table of fields")
    return ManifestError(dotted, "is missing")


def _same(a: object, b: object, rel: float = 1e-9) -> bool:
    return is_finite_number(a) and is_finite_number(b) and math.isclose(float(a), float(b), rel_tol=rel, abs_tol=0.0)  # type: ignore[arg-type]


def _rule_params(m: dict) -> None:
    """Fields that repeat a build parameter (or follow from one) hold what ``params`` says."""
    from .brdf import blinn_phong_to_beckmann, r0_from_ior
    from .direct_table import direct_table_resolution
    from .table_cache import cache_key

    p = params_from_manifest(m["params"])
    same = {
        "shading.n1": p.medium_ior,  # type: ignore[attr-defined]
        "shading.n2": p.material_ior,  # type: ignore[attr-defined]
        "shading.glossy_exponent": p.glossy_exponent,  # type: ignore[attr-defined]
        "shading.glossy_alpha": blinn_phong_to_beckmann(p.glossy_exponent),  # type: ignore[attr-defined]
        "shading.r0": r0_from_ior(p.medium_ior, p.material_ior),  # type: ignore[attr-defined]
        "shading.scatter_blur_s": p.scatter_blur_s,  # type: ignore[attr-defined]
        "direct.period_scale_max": p.period_scale_max,  # type: ignore[attr-defined]
        "direct.s_max": 2.0 * p.period_scale_max,  # type: ignore[attr-defined]
        "direct.resolution": direct_table_resolution(p),  # type: ignore[arg-type]
    }
    for dotted, want in same.items():
        got = _lookup(m, dotted)
        if not _same(got, want):
            raise ManifestError(dotted, f"= {got!r} disagrees with the build parameters (they give {want:.6g})")
    from .hemisphere_blur import level_scales

    levels = level_scales(p.period_scale_max)  # type: ignore[attr-defined]
    for dotted, want_list in (("direct.blur_levels", levels),
                              ("direct.blur_sigma_s", [c * p.scatter_blur_s for c in levels])):  # type: ignore[attr-defined]
        got = _lookup(m, dotted)
        if len(got) != len(want_list) or not all(_same(a, b) for a, b in zip(got, want_list)):  # type: ignore[arg-type]
            raise ManifestError(dotted, f"= {_shown(got)} disagrees with the build parameters")
    for dotted, want in (("shading.model", p.model), ("normalisation.units_used", p.units),  # type: ignore[attr-defined]
                         ("direct.units", p.units), ("first_order.model", p.model)):  # type: ignore[attr-defined]
        if _lookup(m, dotted) != want:
            raise ManifestError(dotted, f"= {_lookup(m, dotted)!r} disagrees with the build parameters ({want!r})")
    if m["cache_key"] != cache_key(m["scan"]["content_sha256"], p):  # type: ignore[arg-type]
        raise ManifestError("cache_key", "does not match the scan hash and build parameters it was made from")


def _rule_power(m: dict) -> None:
    """No power in the spectrum, no scale and no visible diffraction; power, both scales positive."""
    total = m["normalisation"]["spectrum_sum"]
    scales = m["normalisation"]["psd_scale_m4"]
    for unit in ("physical", "relative"):
        if (total > 0) != (scales[unit] > 0):
            raise ManifestError(f"normalisation.psd_scale_m4.{unit}",
                                f"= {scales[unit]!r} disagrees with the spectrum's power (spectrum_sum {total:g})")
    if m["diffraction_visible"] and not total > 0:
        raise ManifestError("diffraction_visible", "is true for a spectrum without power")


def _rule_reach(m: dict) -> None:
    """Visibility is what the grating equation gives for the lowest powered frequency and the medium."""
    from .reach import _reach_from_f_min

    med = m["medium"]
    if m["diffraction_visible"] != med["diffraction_visible"]:
        raise ManifestError("diffraction_visible", f"= {m['diffraction_visible']!r} disagrees with "
                            f"medium.diffraction_visible = {med['diffraction_visible']!r}")
    f_min = med["f_min_power_per_m"]
    want = ({"diffraction_visible": False, "reachable_nm": None} if f_min is None
            else _reach_from_f_min(float(f_min), float(m["shading"]["n1"])))
    if med["diffraction_visible"] != want["diffraction_visible"]:
        raise ManifestError("medium.diffraction_visible", f"= {med['diffraction_visible']!r} disagrees with the "
                            "reach of its lowest powered frequency (medium.f_min_power_per_m) in n1")
    got, exp = med["reachable_nm"], want["reachable_nm"]
    if (got is None) != (exp is None) or (got is not None and not all(_same(a, b, 1e-6) for a, b in zip(got, exp))):
        raise ManifestError("medium.reachable_nm", f"= {_shown(got)} disagrees with the reach of "
                            "medium.f_min_power_per_m in n1")


def _rule_first_order(m: dict) -> None:
    """``within`` is the Rayleigh parameter against its limit (what ``info``/``build`` report from it)."""
    fo = m["first_order"]
    if fo["within"] != (fo["rayleigh_parameter"] <= fo["limit"]):
        raise ManifestError("first_order.within", f"= {fo['within']!r} disagrees with rayleigh_parameter "
                            f"{fo['rayleigh_parameter']:g} against limit {fo['limit']:g}")


def _rule_band(m: dict) -> None:
    """The band in metres is the band in cycles/m inverted; the files are four different ones."""
    lo, hi = m["band"]["band_per_m"]
    if not lo <= hi or not all(_same(a, 1.0 / b) for a, b in zip(m["band"]["band_m"], (hi, lo))):
        raise ManifestError("band.band_m", "disagrees with band.band_per_m (its inverse)")
    names = list(m["files"].values())
    if len(set(names)) != len(names) or "manifest.json" in names:
        raise ManifestError("files", "names one file for two tables")


#: Relations between fields (each raises :class:`ManifestError`), checked after :data:`FIELDS`.
RULES: tuple[Callable[[dict], None], ...] = (_rule_params, _rule_power, _rule_reach, _rule_first_order, _rule_band)


def _integrity(m: dict) -> None:
    integ = m.get("integrity")
    names = list(m["files"].values())
    if not isinstance(integ, dict) or not isinstance(integ.get("sha256"), dict) or not isinstance(integ.get("bytes"), dict):
        raise ManifestError("integrity", "has no content hash for every table file")
    for n in names:
        sha, size = integ["sha256"].get(n), integ["bytes"].get(n)
        if not isinstance(sha, str) or not re.fullmatch("[0-9a-f]{64}", sha):
            raise ManifestError(f"integrity.sha256.{n}", f"= {_shown(sha)} is not a SHA-256")
        if type(size) is not int or not 0 < size <= 1 << 34:
            raise ManifestError(f"integrity.bytes.{n}", f"= {_shown(size)} is not a file size")


def check_manifest(m: dict) -> None:
    """Check a parsed manifest against :data:`FIELDS`, the build parameters and :data:`RULES`.

    The format number is the caller's (its message names the rebuild).

    Raises
    ------
    ManifestError
        The first field that is missing, of the wrong type, out of range or
        inconsistent with the others.
    """
    for dotted, check in FIELDS.items():
        try:
            v = _lookup(m, dotted)
        except KeyError:
            error = _missing(m, dotted)
            if isinstance(check, optional) and error.field == dotted:
                continue
            raise error from None
        why = check(v)
        if why:
            raise ManifestError(dotted, why)
    params_from_manifest(m.get("params"))
    _integrity(m)
    for rule in RULES:
        rule(m)


def _depth(blob: bytes) -> int:
    """Deepest ``[``/``{`` nesting of a JSON text, strings skipped (no parse, so no recursion)."""
    depth = deepest = 0
    in_string = escaped = False
    for c in blob:
        if in_string:
            if escaped:
                escaped = False
            elif c == 0x5C:  # backslash
                escaped = True
            elif c == 0x22:
                in_string = False
        elif c == 0x22:
            in_string = True
        elif c in (0x5B, 0x7B):
            depth += 1
            deepest = max(deepest, depth)
        elif c in (0x5D, 0x7D):
            depth -= 1
    return deepest


def _no_constant(name: str) -> object:
    raise ValueError(f"{name} is not a JSON number")


def parse_manifest(blob: bytes) -> object:
    """Parse manifest bytes: strict JSON, UTF-8, at most :data:`MAX_BYTES` and :data:`MAX_DEPTH` deep.

    Raises
    ------
    ValueError
        What is wrong, in words (for the one-line error).
    """
    if len(blob) > MAX_BYTES:
        raise ValueError(f"{len(blob)} bytes, more than a manifest holds ({MAX_BYTES})")
    d = _depth(blob)
    if d > MAX_DEPTH:
        raise ValueError(f"nested {d} deep, more than a manifest's {MAX_DEPTH}")
    try:
        return json.loads(blob.decode("utf-8"), parse_constant=_no_constant)
    except UnicodeDecodeError as exc:
        raise ValueError(f"not UTF-8 ({exc.reason} at byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise ValueError(str(exc).splitlines()[0]) from None
