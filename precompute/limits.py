"""Valid ranges of every numeric input, and the memory a build needs.

One table of ranges, checked in one place: the command line parses an option
and calls :func:`check`; :class:`~precompute.params.BuildParams` checks its
fields with the same :func:`check` (so the add-on's panel, which builds a
``BuildParams``, obeys the same rules); the readers check what a file header
declares (pixel size, grid size) with :func:`check` and :func:`check_grid`
before anything is allocated.

=====================  ==========================  ================================
quantity               valid range                 why
=====================  ==========================  ================================
pixel size             1 pm … 100 µm               no AFM resolves finer; 6000 px of
                                                   100 µm is already 0.6 m (options,
                                                   and every build)
pixel size read        1 fm … 10 m                 wider, so unit-less XYZ lists (1 m
from a file                                        steps) still read; beyond it the
                                                   header is damaged (1e-300, 1e300)
heights read           |h| ≤ 1 km                  a file's Z scale beyond it is
from a file                                        damaged (±1.6e299 m); builds
                                                   also need a range ≤ 1 mm
grid read              ≥ 2 × 2, pixel aspect       one row is a profile or a cut
from a file            ≤ 100                       file
period mean μ          1 nm … 1 mm                 the scan limits it further
                                                   (Nyquist, scan length)
period spread σ        0 ≤ σ < μ                   the band 1/(μ+σ)…1/(μ−σ) must be
                                                   bounded
layer blur σₘ          0 … 100 cycles/µm           0.41 in the paper; 100 is 20×
                                                   the whole visible band
coherence FWHM         100 nm … 1 m, or off (inf)  sunlight ≈ 65 µm
table resolution       16 … 4096 texels            a 4096² table is 128 MiB
direct resolution      16 … 2048 texels
refractive index       1 … 4                       n₁ (medium) and n₂ (material)
angles θ               0 … 90°                     directions above the surface
azimuths φ, turn ψ     −360 … 360°                 one turn either way
period scale c         0.001 … 1000                ``brdf --period-scale``; tables serve
                                                   c up to their period_scale_max
grid                   1 … 6000 × 6000 pixels      see ``heightfield.MAX_PIXELS``
=====================  ==========================  ================================
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from .errors import UserError

__all__ = [
    "Range",
    "LIMITS",
    "check",
    "check_band",
    "check_grid",
    "parse_length_option",
    "estimate_build_bytes",
    "available_memory_bytes",
    "check_build_memory",
    "estimate_render_bytes",
    "check_render_memory",
    "format_bytes",
]


@dataclass(frozen=True)
class Range:
    """A closed valid range ``lo ≤ x ≤ hi`` with the name and unit users see."""

    name: str
    lo: float
    hi: float
    unit: str = ""
    #: Value allowed outside the range (e.g. ``inf`` = off).
    special: tuple[float, ...] = ()

    def text(self) -> str:
        """``1 pm … 100 µm`` in the quantity's own unit."""
        if self.unit == "m":
            from .units import format_length

            return f"{format_length(self.lo) if self.lo else '0'} … {format_length(self.hi)}"
        unit = f" {self.unit}" if self.unit else ""
        return f"{self.lo:g} … {self.hi:g}{unit}"


#: Every numeric input, by its BuildParams / header name.
LIMITS: dict[str, Range] = {
    "pixel_size_m": Range("pixel-size", 1e-12, 1e-4, "m"),
    "file_pixel_size_m": Range("pixel size", 1e-15, 10.0, "m"),
    "file_height_m": Range("height", -1e3, 1e3, "m"),
    "period_mean_m": Range("period-mean", 1e-9, 1e-3, "m"),
    "period_std_m": Range("period-std", 0.0, 1e-3, "m"),
    "layers_sigma_per_um": Range("layers-sigma", 0.0, 100.0, "cycles/µm"),
    "coherence_fwhm_m": Range("coherence-fwhm", 100e-9, 1.0, "m", special=(math.inf,)),
    "resolution": Range("resolution", 16, 4096, "texels"),
    "direct_resolution": Range("direct-resolution", 16, 2048, "texels"),
    "medium_ior": Range("medium", 1.0, 4.0),
    "material_ior": Range("material-ior", 1.0, 4.0),
    "reference_rms_m": Range("reference-rms", 1e-12, 1e-3, "m"),
    "glossy_exponent": Range("glossy-exponent", 0.0, 1e6),
    "scatter_blur": Range("scatter-blur", 0.0, 1.0),
    "theta_deg": Range("θ", 0.0, 90.0, "°"),
    "phi_deg": Range("φ", -360.0, 360.0, "°"),
    "orientation_deg": Range("orientation", -360.0, 360.0, "°"),
    "period_scale": Range("period-scale", 1e-3, 1e3),
    # Directions the shader samples per shading point: K lobes + the glossy closure (counted twice)
    # stay within Cycles' 64 closures; the OSL's SC_MAX_LOBES (tests/test_params_described.py).
    "lobes": Range("lobes", 0, 48, "directions"),
}

#: Units a bare number was probably meant in, for "did you mean …?" (most likely first).
_GUESS_UNITS = (("nm", 1e-9), ("um", 1e-6))


def _fmt(value: float, unit: str) -> str:
    if unit == "m" and 1e-15 <= abs(value) < 1e3:
        from .units import format_length

        return format_length(value)
    return f"{value:g} {unit or ''}".rstrip()


def check(key: str, value: float, name: str | None = None, hint: str = "") -> float:
    """Return ``value`` if it lies in ``LIMITS[key]``, else raise one clear line.

    Parameters
    ----------
    key
        Key of :data:`LIMITS` (a BuildParams field name, or ``pixel_size_m``...).
    value
        The value in the range's unit (metres for lengths).
    name
        Name for the message (default: the option name, e.g. ``period-mean``).
    hint
        Appended to the message (e.g. "did you mean 230nm?").

    Raises
    ------
    UserError
        ``name: VALUE is outside LO … HI`` (NaN and Inf included).
    """
    r = LIMITS[key]
    label = name or r.name
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise UserError(f"{label}: '{value}' is not a number") from None
    if v in r.special:
        return v
    if not math.isfinite(v) or not r.lo <= v <= r.hi:
        shown = _fmt(v, r.unit) if math.isfinite(v) else f"{v}"
        raise UserError(f"{label}: {shown} is outside the valid range {r.text()}{'; ' + hint if hint else ''}")
    return v


def check_band(period_mean_m: float, period_std_m: float, names: tuple[str, str] = ("period-mean", "period-std")) -> None:
    """The one band rule of the CLI and the panel: ``0 ≤ σ < μ``.

    With σ ≥ μ the band ``1/(μ+σ) … 1/(μ−σ)`` has no upper edge and would pass
    every frequency above ``1/(μ+σ)``.
    """
    if period_std_m >= period_mean_m:
        from .params import PERIOD_STD_FRACTION, default_period_std_m  # params imports this module
        from .units import format_length

        raise UserError(
            f"{names[1]}: σ = {format_length(period_std_m)} must be below the period mean "
            f"μ = {format_length(period_mean_m)} ({names[0]}); lower σ (e.g. {PERIOD_STD_FRACTION * 100:g} % of μ = "
            f"{format_length(default_period_std_m(period_mean_m))})"
        )


def parse_length_option(text: str, key: str, name: str) -> float:
    """Parse a length option (``230nm``) and check its range, suggesting a unit.

    A bare number is metres; when that is out of range but the same number in
    nm or µm is not, the message says "did you mean 230nm?".
    """
    from .units import _NUMBER_UNIT, parse_length_m

    r = LIMITS[key]
    value = parse_length_m(text, name, positive=r.lo > 0)
    hint = ""
    match = _NUMBER_UNIT.match(str(text))
    if match is not None and match.group(2) == "" and not (r.lo <= value <= r.hi):
        for unit, k in _GUESS_UNITS:
            if r.lo <= value * k <= r.hi:
                hint = f"a bare number is metres: did you mean {str(text).strip()}{unit}?"
                break
    return check(key, value, name, hint)


def check_grid(where: str, nx: object, ny: object, max_pixels: int | None = None) -> tuple[int, int]:
    """A header's grid size as two ints in ``1 … max_pixels`` (before any allocation).

    ``where`` starts the message (``"scan.nid: nid"``).
    """
    from .heightfield import MAX_PIXELS

    limit = MAX_PIXELS if max_pixels is None else max_pixels
    try:
        x, y = int(nx), int(ny)  # type: ignore[call-overload]
    except (TypeError, ValueError, OverflowError):
        raise UserError(f"{where}: grid size {nx}x{ny} in the header is not a pair of whole numbers") from None
    if x < 1 or y < 1:
        raise UserError(f"{where}: grid size {x}x{y} in the header is empty (the file is damaged)")
    if x * y > limit:
        side = int(limit**0.5)
        raise UserError(
            f"{where}: grid size {x}x{y} in the header is larger than the {side}x{side} "
            "this tool processes (the file is damaged, or crop/downsample it first)"
        )
    return x, y


# ----------------------------------------------------------------------------------- memory
def format_bytes(n: float) -> str:
    """``1.5 GiB``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024 or unit == "TiB":
            return f"{n:.3g} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    return f"{n:.3g} TiB"  # pragma: no cover


def estimate_build_bytes(shape: tuple[int, int], resolution: int = 512, direct_resolution: int = 256) -> int:
    """Peak bytes a table build allocates for a scan of ``shape``.

    Counted from :func:`precompute.spectrum.compute_spectrum`: the scan and its
    levelled copy (float64), the half-spectrum (complex128) and the power and
    band-pass arrays over it (float64, a few at once), then the resampling and
    blur buffers per table texel and the direct table, plus a fixed overhead.
    Measured by ``bench/build_memory.py`` (resident growth ``VmHWM`` /
    address-space growth ``VmPeak``, against this estimate): 1024² scan +116 /
    +245 MiB vs 260 MiB; 3000² +210 / +310 vs 632 MiB; 256² at resolution 2048
    +474 / +670 vs 934 MiB.  tests/test_fuzz.py holds the estimate above the
    resident peak of a 1024² build.
    """
    ny, nx = (int(s) for s in shape)
    n = ny * nx
    half = ny * (nx // 2 + 1)
    scan = 3 * 8 * n + n  # heights, levelled copy, a temporary; the mask
    fourier = 16 * half + 4 * 8 * half  # spectrum, power, |f|, kernel
    # Resampling sums/counts, blur (padded), spectrum, alias table and its work arrays:
    # ≈ 113 B per texel resident at 2048² and ≈ 160 B of address space; 192 B keeps
    # the estimate above both (an RLIMIT_AS counts address space).
    table = 24 * 8 * resolution * resolution
    direct = 6 * 8 * direct_resolution * direct_resolution
    fixed = 160 * 1024**2  # colour tables, EXR encoding, allocator and library address space (≈ 130 MiB seen)
    return int(scan + fourier + table + direct + fixed)


def _cgroup_limit() -> float:
    for p in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(p) as f:
                text = f.read().strip()
        except OSError:
            continue
        if text.isdigit():
            return float(text)
    return math.inf


def _ram_available_bytes() -> float:
    """Free RAM (``MemAvailable``) within the cgroup's limit."""
    avail = math.inf
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = float(line.split()[1]) * 1024
                    break
    except OSError:
        pass
    return min(avail, _cgroup_limit())


def _address_space_left_bytes() -> float:
    """What ``RLIMIT_AS`` (``ulimit -v``) still allows this process to map."""
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft != resource.RLIM_INFINITY:
            with open("/proc/self/statm") as f:
                used = int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
            return float(soft - used)
    except (ImportError, OSError, ValueError):
        pass
    return math.inf


def available_memory_bytes() -> float:
    """Memory this process may still allocate: free RAM, the cgroup and ``RLIMIT_AS``."""
    return min(_ram_available_bytes(), _address_space_left_bytes())


#: A Cycles render's bytes per pixel: Cycles' render buffer (combined pass and sample count),
#: Blender's render result, the EXR written and read back (float32 RGBA, then float64 RGB here),
#: the PNG's conversion; measured 100 B/px resident growth from 16² to 2048² (bpy 5.3, 1 spp).
RENDER_BYTES_PER_PIXEL = 160
#: Denoising adds its guiding passes (albedo, normal) and OpenImageDenoise's buffers.
DENOISE_BYTES_PER_PIXEL = 96
#: What bpy and Cycles add from the check (bpy already imported) to a 16² render's peak, with margin:
#: measured +200 MiB resident and +0.9 GiB of address space (thread stacks, allocator arenas).
RENDER_FIXED_RESIDENT_BYTES = 320 * 1024**2
RENDER_FIXED_ADDRESS_BYTES = int(1.1 * 1024**3)


def estimate_render_bytes(size: tuple[int, int], denoise: bool = False) -> tuple[int, int]:
    """``(resident, address space)`` bytes a Cycles render of ``size = (W, H)`` pixels needs at its peak.

    Pixels × (:data:`RENDER_BYTES_PER_PIXEL` + :data:`DENOISE_BYTES_PER_PIXEL` when
    denoising), plus what starting the render adds (:data:`RENDER_FIXED_RESIDENT_BYTES`,
    :data:`RENDER_FIXED_ADDRESS_BYTES`), beyond what the process holds when it checks
    (bpy imported).  The samples per pixel add no memory: Cycles accumulates them in
    the same buffer.
    """
    px = int(size[0]) * int(size[1])
    per = px * (RENDER_BYTES_PER_PIXEL + (DENOISE_BYTES_PER_PIXEL if denoise else 0))
    return RENDER_FIXED_RESIDENT_BYTES + per, RENDER_FIXED_ADDRESS_BYTES + per


def check_render_memory(name: str, size: tuple[int, int], denoise: bool = False) -> int:
    """Refuse a render whose estimated peak exceeds free RAM, the cgroup or ``ulimit -v``; return the estimate.

    Checked before bpy is imported: a 16384² render used to die of ``std::bad_alloc``
    minutes in.  ``name`` starts the message (the option, ``--resolution``).
    """
    resident, address = estimate_render_bytes(size, denoise)
    ram, space = _ram_available_bytes(), _address_space_left_bytes()
    for need, have, what in ((address, space, "of address space (ulimit -v)"), (resident, ram, "of memory")):
        if need > have:
            raise UserError(
                f"{name}: rendering {size[0]}x{size[1]} pixels needs about {format_bytes(need)} {what}, "
                f"and {format_bytes(have)} is available; lower --resolution"
            )
    return resident


def check_build_memory(where: str, shape: tuple[int, int], resolution: int = 512, direct_resolution: int = 256) -> int:
    """Refuse a build whose estimated peak exceeds the memory available; return the estimate."""
    need = estimate_build_bytes(shape, resolution, direct_resolution)
    have = available_memory_bytes()
    if need > have:
        raise UserError(
            f"{where}: building tables for a {shape[0]}x{shape[1]} scan needs about {format_bytes(need)} "
            f"of memory, and {format_bytes(have)} is available; crop or downsample the scan, "
            "or lower --resolution"
        )
    return need
