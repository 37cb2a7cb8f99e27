"""The ``structcolor`` command line: one front door for every part of the pipeline.

Commands (angles in degrees, θ from the normal, φ from the tangent X)::

    info FILE [--channel NAME] [--pixel-size 5nm] [--json]
    build FILE -o DIR [--period-mean 230nm --period-std 72nm --filter ideal ...] [--json]
    brdf DIR --wi θ,φ --wo θ,φ [--wavelengths 380:780:5] [--json]
    slice DIR --wi θ,φ -o slice.png [--size 256]
    render [FILE|DIR] -o OUT.png|exr [...]   (needs the bpy module; see README)
    demo [-o out] [FILE]                     (tables + slice, then the render)

Every verb, render and demo included, is an argparse sub-command (``-h``
on each); the table-shaping options' help is :data:`precompute.params.PARAMS`.

Bad input exits with status 2 and one line on stderr naming the file or
option; no traceback and no Python warning reach the user unless ``--debug``
(anywhere on the line) or ``STRUCTCOLOR_DEBUG=1`` asks for them.  Valid
ranges of every option: :mod:`precompute.limits`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time
import traceback
import warnings
from pathlib import Path

from .precompute.errors import UserError
from .precompute.limits import LIMITS

__all__ = ["main"]


#: A value that starts like a negative number (``-5``, ``-5,180``, ``-5nm``, ``-.5``) is a value, not an option.
_NEGATIVE_VALUE = re.compile(r"^-\.?\d")


class Parser(argparse.ArgumentParser):
    """The parser of every verb: a bad option is one line (exit 2), no usage dump; negative values parse.

    argparse alone takes ``--wi -5,180`` for two options ("expected one
    argument"); here anything starting ``-<digit>`` is a value, so the option's
    own check names what is wrong with it.
    """

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: {message}\n")
        raise SystemExit(2)

    def _parse_optional(self, arg_string: str):  # type: ignore[no-untyped-def]
        if _NEGATIVE_VALUE.match(arg_string):
            return None
        return super()._parse_optional(arg_string)


_Parser = Parser  # older name


def _angles(text: str, name: str) -> tuple[float, float]:
    try:
        parts = [float(p) for p in text.split(",")]
    except ValueError:
        raise UserError(f"{name}: '{text}' is not θ,φ in degrees (e.g. 60,180)") from None
    if len(parts) != 2 or not all(math.isfinite(p) for p in parts):
        raise UserError(f"{name}: '{text}' is not θ,φ in degrees (e.g. 60,180)")
    theta, phi = LIMITS["theta_deg"], LIMITS["phi_deg"]
    if not theta.lo <= parts[0] <= theta.hi:
        raise UserError(f"{name}: θ = {parts[0]:g}° is outside {theta.lo:g}..{theta.hi:g} (directions point away from the surface)")
    if not phi.lo <= parts[1] <= phi.hi:
        raise UserError(f"{name}: φ = {parts[1]:g}° is outside {phi.lo:g}..{phi.hi:g}")
    return parts[0], parts[1]


#: Finest step of ``brdf --wavelengths`` (nm): at most 4001 wavelengths over the visible range.
MIN_WAVELENGTH_STEP_NM = 0.1


def _wavelengths(text: str) -> list[float]:
    """START:STOP:STEP, a comma list or one wavelength, in nm within 380..780."""
    if ":" not in text:
        try:
            vals = [float(p) for p in text.split(",")]
        except ValueError:
            raise UserError(f"--wavelengths: '{text}' is not START:STOP:STEP or a comma list in nm") from None
        if not vals or not all(math.isfinite(v) and 380.0 <= v <= 780.0 for v in vals):
            raise UserError(f"--wavelengths: '{text}' must lie within 380..780 nm")
        return vals
    try:
        lo, hi, step = (float(p) for p in text.split(":"))
    except ValueError:
        raise UserError(f"--wavelengths: '{text}' is not START:STOP:STEP in nm") from None
    if not all(math.isfinite(v) for v in (lo, hi, step)):
        raise UserError(f"--wavelengths: '{text}' needs finite numbers (START:STOP:STEP in nm)")
    if not (380.0 <= lo <= hi <= 780.0) or step <= 0:
        raise UserError(f"--wavelengths: '{text}' must lie within 380:780 with a positive step")
    if step < MIN_WAVELENGTH_STEP_NM:
        raise UserError(f"--wavelengths: step {step:g} nm is below {MIN_WAVELENGTH_STEP_NM:g} nm")
    n = int(math.floor((hi - lo) / step + 1e-9)) + 1
    return [lo + i * step for i in range(n)]


def _pixel_size(text: str | None) -> tuple[float, float] | None:
    from .precompute.limits import parse_length_option

    if text is None:
        return None
    parts = text.split(",")
    if len(parts) == 1:
        v = parse_length_option(parts[0], "pixel_size_m", "--pixel-size")
        return (v, v)
    if len(parts) == 2:
        return tuple(parse_length_option(p, "pixel_size_m", "--pixel-size") for p in parts)  # type: ignore[return-value]
    raise UserError(f"--pixel-size: '{text}' is not one length or dy,dx")


def _note_ignored_pixel_size(hf, given: tuple[float, float] | None) -> str | None:
    """A note when ``--pixel-size`` was given but the file carries its own calibration."""
    from .precompute.units import format_length

    if given is None or all(math.isclose(a, b, rel_tol=1e-9) for a, b in zip(hf.pixel_size_m, given)):
        return None
    own = " x ".join(format_length(p) for p in hf.pixel_size_m)
    return f"--pixel-size ignored: {Path(hf.source).name or hf.format} gives its own pixel size ({own})"


def _emit(data: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(data, allow_nan=False))
    else:
        for k, v in data.items():
            print(f"{k}: {v}")


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


# --- info -------------------------------------------------------------------------------------------
def cmd_info(args: argparse.Namespace) -> int:
    """Read a scan and report what it holds."""
    from .precompute.detect import detect_period
    from .precompute.readers import list_channels, read_scan

    given = _pixel_size(args.pixel_size)
    hf = read_scan(args.file, channel=args.channel, pixel_size_m=given)
    note = _note_ignored_pixel_size(hf, given)
    if note:
        sys.stderr.write(f"structcolor: note: {note}\n")
    per = detect_period(hf)
    first_order = _scan_first_order(hf, per.period_m)
    v = hf.heights_m[hf.valid]
    try:
        channels = list_channels(args.file)
    except UserError:
        channels = [hf.channel]
    _emit(
        {
            "file": str(args.file),
            "format": hf.format,
            "channel": hf.channel,
            "channels": channels,
            "shape": list(hf.shape),
            "pixel_size_m": list(hf.pixel_size_m),
            "size_m": list(hf.size_m),
            "height_min_m": float(v.min()),
            "height_max_m": float(v.max()),
            "invalid_count": hf.invalid_count,
            "dominant_period_m": _finite(per.period_m),
            "dominant_orientation_deg": _finite(per.orientation_deg),
            "period_kind": per.kind,
            "period_confidence": round(per.confidence, 3),
            "period_reason": per.reason or None,
            "first_order": first_order,
            **({"note": note} if note else {}),
        },
        args.json,
    )
    return 0


def _scan_first_order(hf, period_m: float) -> dict | None:
    """``info``'s first-order check of the scan's default build (detected band, default medium), noted on stderr.

    ``None`` when the scan has no band to judge (no clear period, or one the scan cannot resolve).
    """
    from .precompute.first_order import scan_first_order
    from .precompute.params import BuildParams, default_period_std_m

    if not math.isfinite(period_m):
        return None
    try:
        check = scan_first_order(hf, BuildParams(period_mean_m=period_m, period_std_m=default_period_std_m(period_m)))
    except UserError:
        return None
    _note_first_order(check, "the default build (detected band, default medium)")
    return check


def _note_first_order(check: dict, what: str) -> None:
    """The one stderr note of :func:`precompute.first_order.first_order_note`, if any."""
    from .precompute.first_order import first_order_note

    text = first_order_note(check, check.get("band_rms_m"))
    if text:
        sys.stderr.write(f"structcolor: note: {what}: {text}\n")


# --- build ------------------------------------------------------------------------------------------
def build_params_from_args(args: argparse.Namespace):
    """BuildParams from the build options (shared by build, render and demo)."""
    from .precompute.limits import check, check_band, parse_length_option
    from .precompute.params import BuildParams, parse_medium

    kw: dict[str, object] = {}
    if getattr(args, "period_mean", None) is not None:
        kw["period_mean_m"] = parse_length_option(args.period_mean, "period_mean_m", "--period-mean")
    if getattr(args, "period_std", None) is not None:
        kw["period_std_m"] = parse_length_option(args.period_std, "period_std_m", "--period-std")
    if getattr(args, "filter", None) is not None:
        kw["filter"] = args.filter
    if getattr(args, "layers_sigma", None) is not None:
        kw["layers_sigma_per_um"] = check("layers_sigma_per_um", args.layers_sigma, "--layers-sigma")
    if getattr(args, "coherence_fwhm", None) is not None:
        kw["coherence_fwhm_m"] = (
            float("inf") if args.coherence_fwhm in ("inf", "off")
            else parse_length_option(args.coherence_fwhm, "coherence_fwhm_m", "--coherence-fwhm")
        )
    if getattr(args, "medium", None) is not None:
        kw["medium_ior"] = parse_medium(args.medium)
    if getattr(args, "material_ior", None) is not None:
        kw["material_ior"] = check("material_ior", args.material_ior, "--material-ior")
    if getattr(args, "resolution", None) is not None:
        kw["resolution"] = int(check("resolution", args.resolution, "--resolution"))
    if "period_mean_m" in kw and "period_std_m" in kw:
        check_band(kw["period_mean_m"], kw["period_std_m"], ("--period-mean", "--period-std"))  # type: ignore[arg-type]
    if getattr(args, "remove_lines", False):
        kw["remove_lines"] = True
    if getattr(args, "no_level", False):
        kw["level"] = False
    if getattr(args, "period_scale_max", None) is not None:
        from .precompute.validate import check_number

        kw["period_scale_max"] = float(check_number(args.period_scale_max, "--period-scale-max", 1.0, 4.0))
    if getattr(args, "model", None):
        kw["model"] = args.model
    if getattr(args, "units", None):
        kw["units"] = args.units
    return BuildParams(**kw)


def _add_build_options(p: argparse.ArgumentParser) -> None:
    """The table-shaping options; their help is :data:`precompute.params.PARAMS`' description of each."""
    from .precompute.params import PARAMS

    def add(field: str, **kw: object) -> None:
        d = PARAMS[field]
        p.add_argument(d.flag, help=d.help(), **({"choices": d.choices} if d.choices else {}), **kw)

    p.add_argument("--channel", help="channel name (default: the height channel)")
    p.add_argument("--pixel-size", help="pixel size for plain arrays: 5nm or dy,dx")
    add("period_mean_m")
    add("period_std_m")
    add("filter")
    add("layers_sigma_per_um", type=float)
    add("coherence_fwhm_m")
    add("medium_ior")
    add("material_ior", type=float)
    add("resolution", type=int)
    p.add_argument("--remove-lines", action="store_true", help="subtract each scan line's median")
    p.add_argument("--no-level", action="store_true", help="skip the plane levelling")
    add("period_scale_max", type=float)
    _add_model_units(p)


def _add_model_units(p: argparse.ArgumentParser, default: str = "") -> None:
    """``--model`` and ``--units`` (:data:`precompute.params.PARAMS`); ``default`` replaces their default's text."""
    from .precompute.params import PARAMS

    for field in ("model", "units"):
        d = PARAMS[field]
        text = d.help() if not default else f"{d.description} (default: {default})"
        p.add_argument(d.flag, choices=d.choices, help=text)


def load_scan_or_default(file: str | None, channel: str | None = None, pixel_size: str | None = None):
    """The user's scan, or the embedded egg-sac-like default when ``file`` is None."""
    from .precompute.readers import read_scan
    from .precompute.synthetic import egg_sac_like

    if file is None:
        return egg_sac_like()
    given = _pixel_size(pixel_size)
    hf = read_scan(file, channel=channel, pixel_size_m=given)
    note = _note_ignored_pixel_size(hf, given)
    if note:
        sys.stderr.write(f"structcolor: note: {note}\n")
    return hf


def cmd_build(args: argparse.Namespace) -> int:
    """Build a table folder from a scan (cached: unchanged inputs are not rebuilt)."""
    from .precompute.tables import build_tables, cache_key, check_table_target, tables_up_to_date, verify_tables, write_tables

    t0 = time.perf_counter()
    check_table_target(args.output, "-o")  # before the build, not after it
    params = build_params_from_args(args)
    hf = load_scan_or_default(args.file, args.channel, args.pixel_size)
    key = cache_key(hf.content_hash(), params)
    cached = tables_up_to_date(args.output, key)
    if cached:
        manifest = verify_tables(args.output)
    else:
        progress = None
        if not args.json and sys.stderr.isatty():
            progress = lambda f, m: sys.stderr.write(f"\r{int(100 * f):3d}% {m:<24}")  # noqa: E731
        tables = build_tables(hf, params, progress=progress)
        if progress:
            sys.stderr.write("\n")
        write_tables(tables, args.output)
        manifest = tables.manifest
    _note_first_order({**manifest["first_order"], "band_rms_m": manifest["band"]["band_rms_m"]}, str(args.output))
    _emit(
        {
            "output": str(Path(args.output).resolve()),
            "cached": cached,
            "diffraction_visible": manifest["diffraction_visible"],
            "reachable_nm": manifest["medium"]["reachable_nm"],
            "band_m": manifest["band"]["band_m"],
            "period_mean_m": manifest["band"]["period_mean_m"],
            "period_std_m": manifest["band"]["period_std_m"],
            "first_order": manifest["first_order"],
            "seconds": time.perf_counter() - t0,
        },
        args.json,
    )
    return 0


# --- brdf -------------------------------------------------------------------------------------------
def cmd_brdf(args: argparse.Namespace) -> int:
    """Evaluate the reference BRDF for one direction pair."""
    import numpy as np

    from .precompute import brdf
    from .precompute.colour_tables import integrate_rgb
    from .precompute.tables import load_tables

    wi = brdf.direction(*_angles(args.wi, "--wi"))
    wo = brdf.direction(*_angles(args.wo, "--wo"))
    lam = np.asarray(_wavelengths(args.wavelengths))
    from .precompute.limits import check

    c = check("period_scale", args.period_scale, "--period-scale")
    psi = check("orientation_deg", args.orientation, "--orientation")
    tables = load_tables(args.dir, units=args.units).with_model(args.model)
    diff = brdf.diffraction_per_sr(tables, wi, wo, lam, period_scale=c, orientation_deg=psi)
    spec = float(brdf.glossy_per_sr(tables, wi, wo))
    if tables.model == "rayleigh-rice":  # the glossy less what the diffraction scatters
        spec_lam = spec * brdf.specular_loss(brdf.scattered_variance_m2(tables, period_scale=c), wi, wo, lam, tables.n1)
    else:
        spec_lam = np.full(lam.shape, spec)
    rgb = integrate_rgb(diff, lam) + brdf.glossy_rgb_per_sr(tables, wi, wo, period_scale=c)
    rendered = brdf.rendered_rgb_per_sr(tables, wi, wo, period_scale=c, orientation_deg=psi)
    _emit(
        {
            "wavelength_nm": lam.tolist(),
            "diffraction_per_sr": diff.tolist(),
            "specular_per_sr": np.asarray(spec_lam).tolist(),
            "rgb_per_sr": rgb.tolist(),
            "rgb_rendered_per_sr": np.asarray(rendered).tolist(),
            "rgb_material_per_sr": np.asarray(
                brdf.material_rgb_per_sr(tables, wi, wo, period_scale=c, orientation_deg=psi)).tolist(),
            "units": tables.units,
            "model": tables.model,
            "period_scale": c,
            "orientation_deg": psi,
        },
        args.json,
    )
    return 0


# --- efficiency -------------------------------------------------------------------------------------
def cmd_efficiency(args: argparse.Namespace) -> int:
    """Diffracted fraction ∫ ρ_d cos θo dωo per wavelength (a grating's first-order efficiency)."""
    import numpy as np

    from .precompute import brdf
    from .precompute.tables import load_tables

    theta, phi = _angles(args.wi, "--wi")
    if not 0.0 <= theta < 90.0:
        raise UserError(f"--wi: θ = {theta:g}° must be in [0, 90)")
    wi = brdf.direction(theta, phi)
    lam = np.asarray(_wavelengths(args.wavelengths))
    tables = load_tables(args.dir, units=args.units).with_model(args.model)
    eff = brdf.diffraction_efficiency(tables, wi, lam)
    _emit(
        {
            "wavelength_nm": lam.tolist(),
            "diffracted_fraction": eff.tolist(),
            "wi_deg": [theta, phi],
            "units": tables.units,
            "model": tables.model,
        },
        args.json,
    )
    return 0


# --- slice ------------------------------------------------------------------------------------------
def cmd_slice(args: argparse.Namespace) -> int:
    """Write the BRDF-slice disk image for a fixed incident direction."""
    from .precompute.slices import slice_image, write_png
    from .precompute.tables import load_tables

    theta, phi = _angles(args.wi, "--wi")
    if args.size < 8 or args.size > 4096:
        raise UserError(f"--size: {args.size} is outside 8..4096")
    from .precompute.validate import check_output_file

    out = check_output_file(args.output, "-o", (".png",))
    tables = load_tables(args.dir)
    image = slice_image(tables, theta, phi, args.size)
    from .precompute.errors import os_errors_named

    with os_errors_named(out, "write"):
        out.parent.mkdir(parents=True, exist_ok=True)
        write_png(out, image)
    _emit({"output": str(out.resolve())}, args.json)
    return 0


# --- render / demo ----------------------------------------------------------------------------------
#: Cycles' own limits (its RNA hard_max; tests/test_cli_options.py holds them equal).
CYCLES_MAX_SAMPLES = 1 << 24
CYCLES_MAX_SEED = 2**31 - 1
#: Largest light strength a float32 light property holds.
MAX_STRENGTH = 3.4e38
RENDER_DESCRIPTION = "Render a structural-colour test scene with Cycles."


def add_render_options(p: argparse.ArgumentParser) -> None:
    """``structcolor render``'s options (parsed here, checked by ``addon.render_cli.check_options``)."""
    from .precompute.params import PARAMS

    p.add_argument("source", nargs="?", help="AFM file or table folder (default: the embedded egg-sac-like scan)")
    p.add_argument("-o", "--output", required=True, help="output image (.png or .exr)")
    p.add_argument("--mesh", default="plane", choices=["plane", "sphere", "tube"])
    p.add_argument("--camera", default="30,180", help="θ,φ of the viewer in degrees (default 30,180)")
    p.add_argument("--sun", help="θ,φ,STRENGTH of a sun light (direction it comes from)")
    p.add_argument("--point-at-camera", metavar="STRENGTH", help="point light of STRENGTH W at the camera")
    p.add_argument("--hdri", help="equirectangular environment image")
    medium = PARAMS["medium_ior"]
    p.add_argument(medium.flag, help=f"{medium.description}, for building tables (default: the tables' own, or air; "
                                      "water for the embedded egg-sac scan)")
    for field, default in (("period_mean_m", "the scan's detected period; 230nm for the embedded scan"),
                           ("period_std_m", "30%% of μ; 72nm for the embedded scan")):
        d = PARAMS[field]
        p.add_argument(d.flag, help=f"{d.description.replace('%', '%%')}, for building tables from FILE or the "
                                    f"embedded scan (default: {default})")
    p.add_argument("--samples", default="64", help=f"Cycles samples per pixel, 1..{CYCLES_MAX_SAMPLES} (64)")
    p.add_argument("--resolution", default="128x128", help="WxH pixels")
    most = int(LIMITS["lobes"].hi)
    p.add_argument("--lobes", default="8", help=f"diffraction lobes per shading point, 0..{most} (8)")
    p.add_argument("--lobes-diffuse", default="2", help=f"lobes after a diffuse bounce, 0..{most} (2)")
    p.add_argument("--seed", default="0", help=f"Cycles seed, 0..{CYCLES_MAX_SEED} (0)")
    p.add_argument("--material", default="structcolor", choices=["structcolor", "principled-glossy"])
    p.add_argument("--mode", default="auto", choices=["auto", "lobes", "direct", "hybrid"])
    p.add_argument("--denoise", action="store_true", help="OpenImageDenoise on the final image")
    p.add_argument("--direct-spectral-step", metavar="NM",
                   help="direct path reference mode: sum the spectrum every NM nanometres (0.5..100) instead of reading L(s) (0)")
    p.add_argument("--lobe-roughness", help="override the diffraction lobes' Beckmann α, in (0, 1] (default: the glossy α)")
    p.add_argument("--base-alpha", help="share of the diffuse base layer under the structure, 0..1 "
                                        "(default: a new material's, 0.1; 0 = structural colour and highlight only)")
    for field in ("model", "units"):
        d = PARAMS[field]
        p.add_argument(d.flag, choices=d.choices, help=f"{d.description} (default: the tables' own)")
    p.add_argument("--cache", help="table cache folder (default $XDG_CACHE_HOME/structcolor/tables)")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")


def add_demo_options(p: argparse.ArgumentParser) -> None:
    """``structcolor demo``'s options."""
    p.add_argument("file", nargs="?", help="your AFM file (default: the embedded egg-sac-like scan)")
    p.add_argument("-o", "--output", default="out", help="output folder (out)")
    p.add_argument("--samples", type=int, default=32, help="Cycles samples per pixel (32)")
    p.add_argument("--resolution", default="480x360", help="WxH pixels of the render (480x360)")


def cmd_render(args: argparse.Namespace) -> int:
    """Hand over to the headless Cycles renderer (imports bpy)."""
    try:
        from .addon import render_cli
    except ImportError as exc:
        raise UserError(f"render: the Blender renderer is not available ({exc})") from exc
    return int(render_cli.run(args) or 0)


def check_render_size(resolution: str, samples: int | str, denoise: bool = False) -> tuple[int, int]:
    """``WxH`` within 1..16384 a side and samples within Cycles' range; the render's memory refused up front."""
    from .precompute.limits import check_render_memory
    from .precompute.validate import check_number

    try:
        w, h = (int(x) for x in str(resolution).lower().split("x"))
    except ValueError:
        raise UserError(f"--resolution: '{resolution}' is not WxH (e.g. 128x128)") from None
    if not (1 <= w <= 16384 and 1 <= h <= 16384):
        raise UserError(f"--resolution: {w}x{h} is outside 1x1..16384x16384")
    check_number(samples, "--samples", 1, CYCLES_MAX_SAMPLES, integer=True)
    check_render_memory("--resolution", (w, h), denoise)  # before bpy is imported
    return w, h


def cmd_demo(args: argparse.Namespace) -> int:
    """Tables and a BRDF slice of the default scan (or FILE), then a render."""
    from .demo import run
    from .precompute.validate import check_folder_target

    check_folder_target(args.output, "-o")  # before the scan is read or made
    check_render_size(args.resolution, args.samples)  # before the tables are built, not at the render after them
    return int(run(args.output, load_scan_or_default(args.file), user_file=args.file is not None,
                   samples=args.samples, resolution=args.resolution) or 0)


def make_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="structcolor", description="Structural colour from AFM scans.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)

    p = sub.add_parser("info", help="read a scan and report it")
    p.add_argument("file")
    p.add_argument("--channel")
    p.add_argument("--pixel-size")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("build", help="build the diffraction tables of a scan")
    p.add_argument("file", nargs="?", help="AFM file (default: the embedded egg-sac-like scan)")
    p.add_argument("-o", "--output", required=True, help="table folder to write")
    _add_build_options(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_build)

    p = sub.add_parser("brdf", help="evaluate the reference BRDF")
    p.add_argument("dir")
    p.add_argument("--wi", required=True, help="θ,φ of the light (degrees)")
    p.add_argument("--wo", required=True, help="θ,φ of the viewer (degrees)")
    p.add_argument("--wavelengths", default="380:780:5", help="START:STOP:STEP in nm")
    _add_model_units(p, default="the tables' own")
    p.add_argument("--period-scale", type=float, default=1.0, help="lateral scale c of the structure (period T -> cT; 1)")
    p.add_argument("--orientation", type=float, default=0.0, help="turn ψ of the structure about the normal, degrees (0)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_brdf)

    p = sub.add_parser("efficiency", help="diffracted fraction per wavelength (hemispherical integral of the BRDF x cos θo)")
    p.add_argument("dir")
    p.add_argument("--wi", required=True, help="θ,φ of the light (degrees)")
    p.add_argument("--wavelengths", default="380:780:10", help="START:STOP:STEP in nm, or a comma list")
    _add_model_units(p, default="the tables' own")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_efficiency)

    p = sub.add_parser("slice", help="write a BRDF-slice disk image")
    p.add_argument("dir")
    p.add_argument("--wi", required=True)
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_slice)

    p = sub.add_parser("render", help="render a test scene with Cycles (needs the bpy module)",
                       description=RENDER_DESCRIPTION)
    add_render_options(p)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("demo", help="tables, a BRDF slice and a render of the default scan",
                       description="Tables and a BRDF slice of the default scan (or FILE), then a Cycles render.")
    add_demo_options(p)
    p.set_defaults(func=cmd_demo)
    return parser


def _debug_requested(argv: list[str]) -> bool:
    """``--debug`` anywhere on the line (removed from it), or STRUCTCOLOR_DEBUG=1."""
    found = "--debug" in argv
    while "--debug" in argv:
        argv.remove("--debug")
    return found or os.environ.get("STRUCTCOLOR_DEBUG", "") not in ("", "0")


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    A user error is one line on stderr and exit 2; so is an error of the system
    (a full disk, a missing folder, no permission: the path and the cause).  Anything else (a bug, or a
    failure no check foresaw) is one line too, exit 1, naming ``--debug``: with
    ``--debug`` (or ``STRUCTCOLOR_DEBUG=1``) the traceback and every Python
    warning are printed as well; without it warnings are not shown.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = _debug_requested(argv)
    with warnings.catch_warnings():
        if not debug:
            warnings.simplefilter("ignore")
        try:
            return _dispatch(argv)
        except UserError as exc:
            if debug:
                traceback.print_exc()
            sys.stderr.write(f"structcolor: {exc}\n")
            return 2
        except SystemExit as exc:  # argparse: --help (0) or a usage error already printed (2)
            return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
        except KeyboardInterrupt:
            sys.stderr.write("structcolor: interrupted\n")
            return 130
        except OSError as exc:  # the system refused (disk full, read-only, permissions): one line, not a traceback
            if debug:
                traceback.print_exc()
            if isinstance(exc, BrokenPipeError):
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # `... | head`: the reader left
                return 141
            from .precompute.errors import os_error_line

            sys.stderr.write(f"structcolor: {os_error_line(exc)}\n")
            return 2
        except MemoryError:
            if debug:
                traceback.print_exc()
            sys.stderr.write("structcolor: out of memory (the input asks for more than this machine has); "
                             "rerun with --debug for the traceback\n")
            return 2
        except Exception as exc:  # noqa: BLE001 - a traceback is for --debug, the user gets one line
            if debug:
                traceback.print_exc()
            text = " ".join(str(exc).split())[:160]
            sys.stderr.write(f"structcolor: internal error ({type(exc).__name__}: {text}); "
                             "rerun with --debug for the traceback\n")
            return 1


def _dispatch(argv: list[str]) -> int:
    parser = make_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # named by the verb's own parser ("structcolor render: unrecognized arguments: ...")
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        sub.choices[args.command].error(f"unrecognized arguments: {' '.join(extra)}")
    _refuse_empty_values(parser, args)
    return int(args.func(args) or 0)


def _refuse_empty_values(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """An option or argument given as empty text (``--medium ""``, ``brdf ""``) is an error, not its default."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for action in sub.choices[args.command]._actions:
        value = getattr(args, action.dest, None)
        if isinstance(value, str) and not value.strip():
            name = "/".join(action.option_strings) or action.metavar or action.dest
            raise UserError(f"{name}: empty value; give one or leave the option out")
