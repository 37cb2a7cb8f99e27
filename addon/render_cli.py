# SPDX-License-Identifier: GPL-3.0-or-later
"""``structcolor render``: the headless render front door.

    structcolor render [FILE|DIR] -o OUT.(png|exr) [--mesh plane|sphere|tube]
        [--camera θ,φ] [--sun θ,φ,STRENGTH] [--point-at-camera STRENGTH]
        [--hdri PATH] [--medium water] [--period-mean 190nm --period-std 19nm]
        [--samples N] [--resolution WxH]
        [--lobes K] [--seed S] [--material structcolor|principled-glossy]
        [--mode auto|lobes|direct|hybrid] [--json]

Without FILE|DIR it renders the embedded egg-sac-like scan with the
egg-sac-in-water set-up (``precompute.params.EGG_SAC_IN_WATER``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..cli import CYCLES_MAX_SAMPLES, CYCLES_MAX_SEED, MAX_STRENGTH  # noqa: F401  (the options' limits)
from ..precompute.errors import UserError
from ..precompute.limits import LIMITS

__all__ = ["main", "build_parser", "prepare_tables", "render_scene", "image_stats"]


def _default_params():
    """What the embedded scan is built with: :data:`~..precompute.params.EGG_SAC_IN_WATER`."""
    from ..precompute.params import EGG_SAC_IN_WATER

    return EGG_SAC_IN_WATER


def _floats(text: str, n: tuple[int, ...], what: str) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise UserError(f"{what}: '{text}' is not {' or '.join(str(k) for k in n)} comma-separated numbers") from None
    if len(vals) not in n or not all(np.isfinite(vals)):
        raise UserError(f"{what}: '{text}' needs {' or '.join(str(k) for k in n)} finite comma-separated numbers")
    return vals


def build_parser() -> argparse.ArgumentParser:
    """``structcolor render``'s parser on its own (the options are the CLI's, :func:`..cli.add_render_options`)."""
    from ..cli import RENDER_DESCRIPTION, Parser, add_render_options

    p = Parser(prog="structcolor render", description=RENDER_DESCRIPTION)
    add_render_options(p)
    return p


def _cache_root(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "structcolor" / "tables"


def prepare_tables(source: str | None, medium: str | None, cache: str | None = None, model: str | None = None,
                   period_mean_m: float | None = None, period_std_m: float | None = None) -> Path:
    """A table folder for FILE (built into the cache), DIR (as is) or the default scan.

    ``model``: the diffraction model FILE or the default scan is built for (its L(s) carries the
    model's λ-weight and its relative scale the model's rule); a DIR is shaded as built.
    ``period_mean_m``, ``period_std_m``: the band-pass μ, σ FILE or the default scan is built with
    (default: the scan's detected period, or the embedded scan's 230 nm, 72 nm); a DIR keeps its own.
    """
    from ..precompute.params import parse_medium
    from ..precompute.tables import build_tables, cache_folder, cache_key, tables_up_to_date, verify_tables, write_tables

    if source is not None and Path(source).is_dir():
        d = Path(source)
        if period_mean_m is not None or period_std_m is not None:
            raise UserError(f"--period-mean/--period-std: {d} holds built tables; give the scan file to band-pass it")
        manifest = verify_tables(d)
        if medium is not None:
            n1 = manifest["shading"]["n1"]
            if abs(parse_medium(medium) - n1) > 1e-9:
                raise UserError(f"medium: the tables in {d} were built for n1 = {n1:g}; rebuild them for {medium}")
        return d
    params = _default_params()
    if source is None:
        from ..precompute.synthetic import egg_sac_like

        hf = egg_sac_like()
    else:
        from ..precompute.params import BuildParams
        from ..precompute.readers import read_scan

        if not Path(source).exists():
            raise UserError(f"{source}: no such file or folder")
        hf = read_scan(source)
        params = BuildParams()
    if medium is not None:
        params = params.replace(medium_ior=parse_medium(medium))
    if model is not None:
        params = params.replace(model=model)
    if period_mean_m is not None:  # μ alone: σ as for any scan whose μ alone is known (PERIOD_STD_FRACTION)
        params = params.replace(period_mean_m=period_mean_m, period_std_m=period_std_m)
    elif period_std_m is not None:
        params = params.replace(period_std_m=period_std_m)
    key = cache_key(hf.content_hash(), params)
    folder = cache_folder(_cache_root(cache), key)
    if not tables_up_to_date(folder, key):  # missing, stale or damaged: rebuilt from the known source
        write_tables(build_tables(hf, params), folder)
    return folder


def _read_exr_rgb(path: str) -> np.ndarray:
    import OpenEXR

    with OpenEXR.File(path) as f:
        ch = f.channels()
        if "RGBA" in ch:
            return np.asarray(ch["RGBA"].pixels, dtype=np.float64)[..., :3]
        if "RGB" in ch:
            return np.asarray(ch["RGB"].pixels, dtype=np.float64)
        return np.stack([np.asarray(ch[c].pixels, dtype=np.float64) for c in ("R", "G", "B")], axis=-1)


@contextlib.contextmanager
def _stdout_to_stderr():
    """Blender's render log goes to fd 1; keep stdout clean for --json."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def image_stats(rgb: np.ndarray) -> dict[str, object]:
    finite = np.isfinite(rgb)
    good = rgb[np.all(finite, axis=-1)]
    return {
        "mean_rgb": [float(x) for x in (good.mean(axis=0) if good.size else np.zeros(3))],
        "std_rgb": [float(x) for x in (good.std(axis=0) if good.size else np.zeros(3))],
        "nan_count": int(np.isnan(rgb).sum()),
        "inf_count": int(np.isinf(rgb).sum()),
    }


def render_scene(scene, output: str, report=None) -> dict[str, object]:
    """Render the scene; write ``output`` (.exr linear float / .png Standard view). Returns stats.

    The lights are synced once, here (:func:`.lights.rendering`): ``mode`` in
    the result is the light-path mode the render used.
    """
    import bpy

    from . import lights
    from .material import sync_surface

    out = Path(output).resolve()
    if out.suffix.lower() not in (".png", ".exr"):
        raise UserError(f"output: '{output}' must end in .png or .exr")
    out.parent.mkdir(parents=True, exist_ok=True)
    sync_surface(scene)  # without OSL the node fallback renders (also done at render_init by the add-on)
    with tempfile.TemporaryDirectory(prefix="structcolor-render-") as tmp, lights.rendering(scene, report) as info:
        exr = str(Path(tmp) / "render.exr")
        scene.render.image_settings.file_format = "OPEN_EXR"
        scene.render.image_settings.color_depth = "32"
        scene.render.image_settings.exr_codec = "ZIP"
        scene.render.filepath = exr
        with _stdout_to_stderr():
            t0 = time.perf_counter()
            bpy.ops.render.render(write_still=True)
            seconds = time.perf_counter() - t0
        rgb = _read_exr_rgb(exr)
        from ..precompute.atomic import atomic_file

        with atomic_file(out, suffix=out.suffix) as part:  # a killed render leaves no half image
            if out.suffix.lower() == ".exr":
                import shutil

                shutil.copyfile(exr, part)
            else:
                img = bpy.data.images.load(exr)
                img.colorspace_settings.name = "Linear Rec.709"
                scene.render.image_settings.file_format = "PNG"
                scene.render.image_settings.color_depth = "8"
                scene.render.image_settings.color_mode = "RGB"
                img.save_render(str(part), scene=scene)
                bpy.data.images.remove(img)
    stats = image_stats(rgb)
    return {"seconds": seconds, **stats, "output": str(out), "mode": info.get("mode")}


def main(argv: list[str] | None = None) -> int:
    """``structcolor render ARGS``: parse, then :func:`run`."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(args_list)
    except SystemExit as exc:
        return int(exc.code or 0) if exc.code in (0, None) else 2
    return run(args)


def run(args: argparse.Namespace) -> int:
    """Render what parsed options ask for; a user error is one line naming the option (exit 2)."""
    try:
        return _run(args)
    except UserError as exc:
        print(f"structcolor render: {exc}", file=sys.stderr)
        return 2


def _strength(value: str | float, name: str) -> float:
    from ..precompute.validate import check_number

    x = check_number(value, name, 0.0)
    if x > MAX_STRENGTH:
        raise UserError(f"{name}: {value} is larger than a light can hold ({MAX_STRENGTH:g})")
    return x


def check_options(args: argparse.Namespace) -> argparse.Namespace:
    """Validate every option before anything is built or rendered (one line each, UserError).

    Numbers are replaced by their parsed values; ``args.size`` is set to (W, H).
    """
    from ..precompute.validate import check_folder_target, check_number, check_output_file

    args.samples = check_number(args.samples, "--samples", 1, CYCLES_MAX_SAMPLES, integer=True)
    args.seed = check_number(args.seed, "--seed", 0, CYCLES_MAX_SEED, integer=True)
    most = int(LIMITS["lobes"].hi)
    args.lobes = check_number(args.lobes, "--lobes", 0, most, integer=True)
    args.lobes_diffuse = check_number(args.lobes_diffuse, "--lobes-diffuse", 0, most, integer=True)
    try:
        w, h = (int(x) for x in args.resolution.lower().split("x"))
    except ValueError:
        raise UserError(f"--resolution: '{args.resolution}' is not WxH") from None
    if not (1 <= w <= 16384 and 1 <= h <= 16384):
        raise UserError(f"--resolution: {w}x{h} is outside 1x1..16384x16384")
    args.size = (w, h)
    args.camera = _floats(args.camera, (2,), "--camera")
    if args.sun is not None:
        if len(args.sun.split(",")) != 3:  # no hidden default strength
            raise UserError(f"--sun: '{args.sun}' needs θ,φ,STRENGTH in degrees and W/m² (e.g. 45,180,3)")
        args.sun = _floats(args.sun, (3,), "--sun")
        _strength(args.sun[2], "--sun strength")
    for what, theta in (("--camera", args.camera[0]), ("--sun", args.sun[0] if args.sun else 0.0)):
        if not 0.0 <= theta < 90.0:
            raise UserError(f"{what}: θ = {theta:g}° is outside [0, 90) (measured from the normal)")
    if args.point_at_camera is not None:
        args.point_at_camera = _strength(args.point_at_camera, "--point-at-camera")
    if args.lobe_roughness is not None:
        args.lobe_roughness = check_number(args.lobe_roughness, "--lobe-roughness", 0.0, 1.0, lo_open=True)
    if args.direct_spectral_step is not None:
        args.direct_spectral_step = check_number(args.direct_spectral_step, "--direct-spectral-step")
    if getattr(args, "base_alpha", None) is not None:
        args.base_alpha = check_number(args.base_alpha, "--base-alpha", 0.0, 1.0)
    check_output_file(args.output, "-o", (".png", ".exr"))
    if args.cache is not None:
        check_folder_target(args.cache, "--cache")
    if args.hdri is not None:
        from .scene_setup import load_image

        load_image(args.hdri, "--hdri")
    if args.medium is not None:
        from ..precompute.params import parse_medium

        parse_medium(args.medium)
    if args.source is not None and not Path(args.source).exists():
        raise UserError(f"{args.source}: no such file or folder")
    from ..precompute.limits import check_band, parse_length_option

    args.period_mean_m = (None if args.period_mean is None
                          else parse_length_option(args.period_mean, "period_mean_m", "--period-mean"))
    args.period_std_m = (None if args.period_std is None
                         else parse_length_option(args.period_std, "period_std_m", "--period-std"))
    if args.period_mean_m is not None and args.period_std_m is not None:
        check_band(args.period_mean_m, args.period_std_m, ("--period-mean", "--period-std"))
    return args


def _run(args: argparse.Namespace) -> int:
    check_options(args)
    cam, sun, (w, h) = args.camera, args.sun, args.size
    table_dir = prepare_tables(args.source, args.medium, args.cache, args.model, args.period_mean_m, args.period_std_m)
    from ..precompute.tables import verify_tables

    manifest = verify_tables(table_dir)

    from . import scene_setup as ss
    from .material import apply_material

    scene = ss.new_scene()
    ss.configure_render(scene, args.samples, (w, h), args.seed)
    if args.denoise:
        scene.cycles.use_denoising = True
        scene.cycles.denoiser = "OPENIMAGEDENOISE"
    obj = ss.add_mesh(scene, args.mesh)
    cam_ob = ss.add_camera(scene, cam[0], cam[1], args.mesh)
    if sun:
        ss.add_sun(scene, sun[0], sun[1], sun[2])
    if args.point_at_camera is not None:
        ss.add_point(scene, cam_ob.location.copy(), args.point_at_camera)
    ss.set_world(scene, args.hdri)
    messages: list[str] = []

    def report(level: str, msg: str) -> None:
        if level in ("WARNING", "ERROR"):
            messages.append(f"{level}: {msg}")
            print(f"structcolor render: {level.lower()}: {msg}", file=sys.stderr)

    if args.material == "structcolor":
        from .material import check_direct_spectral_step

        step = check_direct_spectral_step(args.direct_spectral_step or 0.0, "--direct-spectral-step")
        mat = apply_material(obj, str(table_dir), lobes=args.lobes, lobes_diffuse=args.lobes_diffuse, mode=args.mode,
                             direct_spectral_step=step, report=report, model=args.model, units=args.units,
                             base_alpha=getattr(args, "base_alpha", None), sync=False)  # render_scene syncs, once
        for node in mat.node_tree.nodes:
            if node.type == "GROUP":
                node.inputs["Seed"].default_value = float(args.seed)
        if args.lobe_roughness is not None:
            from .material import script_node

            script_node(mat).inputs["LobeRoughness"].default_value = float(args.lobe_roughness)
    else:
        sh = manifest["shading"]
        ss.principled_glossy(obj, sh["glossy_alpha"], sh["n1"], sh["n2"])
    result = render_scene(scene, args.output, report)
    result.update({"tables": str(table_dir), "material": args.material, "messages": messages,
                   "model": args.model or manifest["shading"].get("model", "rayleigh-rice"),
                   "units": args.units or manifest["normalisation"].get("units_used", "relative")})
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{result['output']}: {result['seconds']:.2f} s, mean {result['mean_rgb']}")
    return 0 if result["nan_count"] == 0 and result["inf_count"] == 0 else 1
