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
from collections.abc import Callable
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
    from ..precompute.table_io import source_kind
    from ..precompute.tables import build_tables, cache_folder, cache_key, tables_up_to_date, verify_tables, write_tables

    kind = None if source is None else source_kind(source)
    if kind == "missing":
        raise UserError(f"{source}: no such file or folder")
    if kind == "folder":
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


#: What the shader prints when Cycles cannot open one of its tables (osl/structcolor.osl): the shade is magenta.
SHADER_TABLE_ERROR = "structcolor: cannot read the table"


class _Watched:
    """Lines of the render log that report a table the shader could not read."""

    def __init__(self) -> None:
        self.table_errors: list[str] = []


@contextlib.contextmanager
def _render_log_watched():
    """Blender's render log to stderr (stdout stays clean for --json), read on the way for table errors.

    fds 1 and 2 go into a pipe; a thread copies it to the real stderr and keeps the
    lines with :data:`SHADER_TABLE_ERROR`, which Cycles prints once per shade that got
    no table (it renders on).  Nothing is written to a file (a full disk or ``ulimit -f``
    would lose the log).
    """
    import threading

    watched = _Watched()
    sys.stdout.flush()
    sys.stderr.flush()
    saved_out, saved_err = os.dup(1), os.dup(2)
    r, w = os.pipe()

    def pump() -> None:
        tail = b""
        while True:
            try:
                chunk = os.read(r, 1 << 16)
            except OSError:
                break
            if not chunk:
                break
            try:
                os.write(saved_err, chunk)
            except OSError:
                pass  # the terminal went away: keep reading, or the render blocks on a full pipe
            lines = (tail + chunk).split(b"\n")
            tail = lines.pop()[-4096:]
            for line in lines:
                if SHADER_TABLE_ERROR.encode() in line and len(watched.table_errors) < 8:
                    watched.table_errors.append(line.decode("utf-8", "replace").strip())
        if SHADER_TABLE_ERROR.encode() in tail:
            watched.table_errors.append(tail.decode("utf-8", "replace").strip())

    thread = threading.Thread(target=pump, name="structcolor-render-log", daemon=True)
    thread.start()
    try:
        os.dup2(w, 1)
        os.dup2(w, 2)
        os.close(w)
        yield watched
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved_out, 1)
        os.dup2(saved_err, 2)  # the pipe's last writer closes: the thread sees its end
        thread.join(timeout=10)
        os.close(r)
        os.close(saved_out)
        os.close(saved_err)


def image_stats(rgb: np.ndarray) -> dict[str, object]:
    finite = np.isfinite(rgb)
    good = rgb[np.all(finite, axis=-1)]
    return {
        "mean_rgb": [float(x) for x in (good.mean(axis=0) if good.size else np.zeros(3))],
        "std_rgb": [float(x) for x in (good.std(axis=0) if good.size else np.zeros(3))],
        "nan_count": int(np.isnan(rgb).sum()),
        "inf_count": int(np.isinf(rgb).sum()),
    }


def render_scene(scene, output: str, report=None, after_render: Callable[[], None] | None = None) -> dict[str, object]:
    """Render the scene; write ``output`` (.exr linear float / .png Standard view). Returns stats.

    The lights are synced once, here (:func:`.lights.rendering`): ``mode`` in
    the result is the light-path mode the render used.  Nothing is written when
    the shader reported a table it could not read (the render log says so:
    magenta shades), or when ``after_render()`` raises (e.g. the tables changed
    while Cycles read them): a :class:`UserError` says which.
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
        with _render_log_watched() as log:
            t0 = time.perf_counter()
            bpy.ops.render.render(write_still=True)
            seconds = time.perf_counter() - t0
        if log.table_errors:
            import re

            quoted = re.search(r"'([^']+)'", log.table_errors[0])
            name = Path(quoted.group(1)).name if quoted else "a table"
            raise UserError(f"{output}: not written: Cycles could not read the table {name} while rendering "
                            "(its shades would be magenta)")
        if after_render is not None:
            after_render()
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
    from ..precompute.errors import os_error_line

    try:
        return _run(args)
    except UserError as exc:
        print(f"structcolor render: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the system refused a file (disk full, permissions): the path and why, one line
        if isinstance(exc, BrokenPipeError):
            raise
        print(f"structcolor render: {os_error_line(exc)}", file=sys.stderr)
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
    from ..cli import check_render_size

    args.size = check_render_size(args.resolution, args.samples, bool(args.denoise))
    args.camera = _floats(args.camera, (2,), "--camera")
    if args.sun is not None:
        if len(args.sun.split(",")) != 3:  # no hidden default strength
            raise UserError(f"--sun: '{args.sun}' needs θ,φ,STRENGTH in degrees and W/m² (e.g. 45,180,3)")
        args.sun = _floats(args.sun, (3,), "--sun")
        _strength(args.sun[2], "--sun strength")
    for what, theta in (("--camera", args.camera[0]), ("--sun", args.sun[0] if args.sun else 0.0)):
        if not 0.0 <= theta < 90.0:
            raise UserError(f"{what}: θ = {theta:g}° is outside [0, 90) (measured from the normal)")
    phi = LIMITS["phi_deg"]
    for what, angles in (("--camera", args.camera), ("--sun", args.sun)):
        if angles is not None and not phi.lo <= angles[1] <= phi.hi:
            raise UserError(f"{what}: φ = {angles[1]:g}° is outside {phi.lo:g}..{phi.hi:g}")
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
    if args.source is not None:
        from ..precompute.table_io import source_kind

        if args.source == "":
            raise UserError("render: the scan file or table folder is empty text; give a path or leave it out")
        if source_kind(args.source) == "missing":  # under the folder's lock: never mid-way through a rebuild
            raise UserError(f"{args.source}: no such file or folder")
    from ..precompute.limits import check_band, parse_length_option

    args.period_mean_m = (None if args.period_mean is None
                          else parse_length_option(args.period_mean, "period_mean_m", "--period-mean"))
    args.period_std_m = (None if args.period_std is None
                         else parse_length_option(args.period_std, "period_std_m", "--period-std"))
    if args.period_mean_m is not None and args.period_std_m is not None:
        check_band(args.period_mean_m, args.period_std_m, ("--period-mean", "--period-std"))
    check_file_size_limit(args.size)
    return args


#: Besides the image, Cycles writes the shader it compiles (its source and bytecode, a few
#: hundred kB) to temporary files; the private copy of the tables is checked as it is written.
RENDER_SIDE_FILE_BYTES = 4 * 1024**2


def check_file_size_limit(size: tuple[int, int]) -> None:
    """Refuse up front when ``ulimit -f`` cannot hold the files a render writes.

    Cycles writes the shader it compiles to a temporary file from its own Python
    code: under a small file-size limit that failed inside Blender with two
    tracebacks.  The bound is the float EXR of ``size`` (16 B a pixel, before
    compression) or :data:`RENDER_SIDE_FILE_BYTES`, whichever is larger.
    """
    import resource

    soft = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    need = max(16 * size[0] * size[1] + (1 << 16), RENDER_SIDE_FILE_BYTES)
    if soft != resource.RLIM_INFINITY and soft < need:
        from ..precompute.limits import format_bytes

        raise UserError(f"the file-size limit (ulimit -f) is {format_bytes(soft)}; a {size[0]}x{size[1]} render "
                        f"writes files of up to {format_bytes(need)} (its image and compiled shader); raise it")


def _run(args: argparse.Namespace) -> int:
    check_options(args)
    table_dir = prepare_tables(args.source, args.medium, args.cache, args.model, args.period_mean_m, args.period_std_m)
    from ..precompute.table_io import snapshot_tables

    # Cycles opens the table files by path while it renders, long after they were verified: it
    # reads a private copy, verified, so a rebuild or a move of the folder meanwhile changes nothing.
    with tempfile.TemporaryDirectory(prefix="structcolor-tables-") as private:
        snapshot = Path(private) / "tables"
        manifest = snapshot_tables(table_dir, snapshot)
        return _render(args, table_dir, snapshot, manifest)


def _render(args: argparse.Namespace, table_dir: Path, snapshot: Path, manifest: dict) -> int:
    """Set up the scene on the private copy ``snapshot`` of ``table_dir`` and render it."""
    from ..precompute.table_io import snapshot_intact

    cam, sun, (w, h) = args.camera, args.sun, args.size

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
        mat = apply_material(obj, str(snapshot), lobes=args.lobes, lobes_diffuse=args.lobes_diffuse, mode=args.mode,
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
    result = render_scene(scene, args.output, report, after_render=lambda: snapshot_intact(snapshot, table_dir))
    result.update({"tables": str(table_dir), "material": args.material, "messages": messages,
                   "model": args.model or manifest["shading"].get("model", "rayleigh-rice"),
                   "units": args.units or manifest["normalisation"].get("units_used", "relative")})
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{result['output']}: {result['seconds']:.2f} s, mean {result['mean_rgb']}")
    return 0 if result["nan_count"] == 0 and result["inf_count"] == 0 else 1
