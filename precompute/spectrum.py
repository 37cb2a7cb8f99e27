"""The power-spectrum pipeline: height-field → band-limited power spectral density.

Steps (DESIGN.md §1, Dhillon 2021): level and fill, Blackman–Harris
pre-window, band-pass around μ±σ, coherence window, power spectrum, layer
blur σ_m, band-pass again (the band's power kept: :func:`_layer_blur`).  The
incoherent-scattering blur (the paper's ``G * D_m``) is a blur in direction,
not here: :mod:`.hemisphere_blur`.  The result is a power spectral density in m⁴ (so
that ``∫ PSD d²f`` is the height variance in m²) on the *table grid*: the
square ``|f_x|, |f_y| ≤ f_max`` that covers everything a visible wavelength can
reach in the medium, ``resolution`` texels per side, texel centres at
``−f_max + (j + ½) Δf``; row index along f_y, column along f_x.

Memory is kept to a few copies of the input: one ``rfft2`` half-plane at a
time, in place where NumPy allows.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import UserError
from .filters import band_limits, bandpass_kernel, blackman_harris, coherence_window_1d, gaussian_blur
from .heightfield import HeightField, filled, level_plane, remove_line_offsets
from .params import VISIBLE_NM, BuildParams

try:  # scipy's pocketfft transforms both axes in one pass: faster than numpy.fft on large scans.
    from scipy import fft as _fft
except ImportError:  # Blender ships no scipy: numpy's pocketfft gives the same numbers
    _fft = np.fft  # type: ignore[assignment]

__all__ = ["SpectrumResult", "compute_spectrum", "power_band_per_m", "reach_max_per_m", "table_axis"]

Progress = Callable[[float, str], None]


@dataclass(frozen=True)
class SpectrumResult:
    """The band-limited PSD on the table grid and how it was made.

    Attributes
    ----------
    psd_m4
        ``(N, N)`` power spectral density, m⁴, non-negative, finite.
    f_max_per_m
        Half-extent of the grid (cycles/m).
    band_per_m
        ``(f_lo, f_hi)`` of the radial pass band actually used (cycles/m).
    period_mean_m, period_std_m
        μ and σ used.
    band_variance_m2
        ``∫ PSD d²f`` of the band-passed spectrum (m²).
    native_df_per_m
        ``(dfy, dfx)``: frequency step of the scan's FFT.
    layer_blur_kept
        Fraction of the band's power the layer blur and the second band-pass
        left before :func:`_layer_blur` restored it (1 without a layer blur).
    """

    psd_m4: NDArray[np.float64]
    f_max_per_m: float
    band_per_m: tuple[float, float]
    period_mean_m: float
    period_std_m: float
    band_variance_m2: float
    native_df_per_m: tuple[float, float]
    layer_blur_kept: float = 1.0

    @property
    def resolution(self) -> int:
        return int(self.psd_m4.shape[0])

    @property
    def texel_per_m(self) -> float:
        """Δf of the table grid, cycles/m."""
        return 2.0 * self.f_max_per_m / self.resolution


def reach_max_per_m(medium_ior: float, period_scale_max: float = 1.0) -> float:
    """Highest |f| any visible λ reaches: ``|s| ≤ 2`` at λ_min, ``f = n1 s/λ``.

    A structure scaled up by c (the shader's Period Scale) probes ``c f``:
    tables serving scales up to ``period_scale_max`` keep frequencies up to
    ``period_scale_max`` times the reach.
    """
    return 2.0 * medium_ior * float(period_scale_max) / (VISIBLE_NM[0] * 1e-9)


def table_axis(resolution: int, f_max_per_m: float) -> NDArray[np.float64]:
    """Texel-centre frequencies of the table grid along one axis (cycles/m)."""
    df = 2.0 * f_max_per_m / resolution
    return -f_max_per_m + (np.arange(resolution) + 0.5) * df


def power_band_per_m(spectrum: NDArray, f_max_per_m: float) -> tuple[float, float]:
    """Radial extent ``(f_low, f_high)`` (cycles/m) of the table texels that hold power.

    The lowest and highest ``|f|`` of the texel centres with ``spectrum > 0``,
    widened by half a texel diagonal so that the whole of every such texel
    lies inside (the shader's BandLow/BandHigh: where its lobes may land).
    ``(0, 0)`` when no texel has power.  ``spectrum`` is judged as the table
    file stores it (float32), so the extent is that of the texels the shader
    reads.

    Examples
    --------
    >>> s = np.zeros((4, 4)); s[2, 3] = 1.0          # texel centre (f_x, f_y) = (0.75, 0.25)
    >>> lo, hi = power_band_per_m(s, 1.0)
    >>> round(lo, 3), round(hi, 3)                   # |f| = 0.791 ∓ half the texel diagonal 0.354
    (0.437, 1.144)
    """
    n = int(np.shape(spectrum)[0])
    c = table_axis(n, f_max_per_m)
    fr = np.hypot(c[None, :], c[:, None])[np.asarray(spectrum, dtype=np.float32) > 0]
    if fr.size == 0:
        return 0.0, 0.0
    pad = (2.0 * f_max_per_m / n) / math.sqrt(2.0)
    return max(float(fr.min()) - pad, 0.0), float(fr.max()) + pad


def _overlap_matrix(centres: NDArray[np.float64], width: float, resolution: int, f_max: float) -> NDArray[np.float64]:
    """``W[k, j]``: length of FFT bin j (``centres[j] ± width/2``) inside table texel k (cycles/m)."""
    edges = -f_max + np.arange(resolution + 1) * (2.0 * f_max / resolution)
    lo = np.maximum(edges[:-1, None], centres[None, :] - 0.5 * width)
    hi = np.minimum(edges[1:, None], centres[None, :] + 0.5 * width)
    return np.maximum(hi - lo, 0.0)


def _overlaps(centres: NDArray[np.float64], width: float, resolution: int, f_max: float) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """The non-zero entries of :func:`_overlap_matrix` as ``(texel k, bin j, length)``, sorted by k.

    A bin overlaps only the texels its extent spans (2 where texels are
    wider than bins), so the matrix is applied as a gather and a sum per
    texel instead of a dense product.  Lengths are computed by the same
    expression as the dense matrix.
    """
    dt = 2.0 * f_max / resolution
    edges = -f_max + np.arange(resolution + 1) * dt
    lo, hi = centres - 0.5 * width, centres + 0.5 * width
    # one texel of margin each side: floor() of a bin edge a rounding away from a texel edge
    first = np.clip(np.floor((lo + f_max) / dt).astype(np.int64) - 1, 0, resolution - 1)
    last = np.clip(np.floor((hi + f_max) / dt).astype(np.int64) + 1, 0, resolution - 1)
    count = np.maximum(last - first + 1, 0)
    j = np.repeat(np.arange(centres.size), count)
    k = np.repeat(first, count) + (np.arange(j.size) - np.repeat(np.cumsum(count) - count, count))
    length = np.maximum(np.minimum(edges[k + 1], hi[j]) - np.maximum(edges[k], lo[j]), 0.0)
    keep = length > 0
    k, j, length = k[keep], j[keep], length[keep]
    order = np.argsort(k, kind="stable")
    return k[order], j[order], length[order]


def _apply_overlaps(a: NDArray[np.float64], overlaps: tuple[NDArray, NDArray, NDArray], resolution: int) -> NDArray[np.float64]:
    """``W @ a`` (along the first axis) for the sparse ``W`` of :func:`_overlaps` (``resolution`` rows out).

    Entries are added rank by rank (the r-th bin of every texel at once: the
    target rows are distinct, so each pass is one gather and one add).
    """
    k, j, length = overlaps
    out = np.zeros((resolution,) + a.shape[1:])
    if k.size == 0:
        return out
    starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    rank = np.arange(k.size) - np.repeat(starts, np.diff(np.r_[starts, k.size]))
    for r in range(int(rank.max()) + 1):
        sel = np.flatnonzero(rank == r)
        rows = a[j[sel]]  # fancy indexing copies whole (strided) rows; np.take is slow on a view
        rows *= length[sel, None]
        out[k[sel]] += rows
    return out


def _table_bins(fy: NDArray[np.float64], fx: NDArray[np.float64], f_max: float) -> tuple[float, float, NDArray[np.int64], NDArray[np.int64]]:
    """Bin widths and the rows/columns of an rfft2 half-plane that overlap the table grid ``|f| ≤ f_max``.

    Columns (``f_x ≥ 0``, ascending) are always a prefix ``0 .. m−1``.
    """
    dfy = abs(fy[1] - fy[0]) if len(fy) > 1 else 2.0 * f_max
    dfx = abs(fx[1] - fx[0]) if len(fx) > 1 else 2.0 * f_max
    iy = np.flatnonzero(np.abs(fy) < f_max + 0.5 * dfy)
    ix = np.flatnonzero(fx < f_max + 0.5 * dfx)
    return dfy, dfx, iy, ix


def _resample_to_table(
    power: NDArray[np.float64],
    fy: NDArray[np.float64],
    fx: NDArray[np.float64],
    resolution: int,
    f_max: float,
    nx: int | None = None,
) -> NDArray[np.float64]:
    """Area-weighted resampling of a half-plane PSD (rfft2 layout) onto the full-plane table grid.

    The PSD is piecewise constant over its FFT bins; each table texel gets
    the bins' mean weighted by the area they share with it, whether texels
    are coarser or finer than the bins.  Power is so conserved exactly
    (``Σ table · Δt² = Σ bins · Δb²`` for bins inside the grid): copying the
    nearest bin instead lost 6.4 % of a grating's power (DESIGN.md §1).
    Separable: ``T = W_y P W_xᵀ / Δt²`` with 1-D overlap lengths, applied
    sparsely (:func:`_overlaps`: a bin touches one or two texels).  The
    half-plane is mirrored through the origin (PSD(−f) = PSD(f)); the f_x = 0
    column and, for even ``nx``, the Nyquist column are their own mirrors.
    ``power`` is the whole half-plane, or only its bins the grid uses
    (rows and columns :func:`_table_bins` selects).
    """
    dfy, dfx, iy, ix = _table_bins(fy, fx, f_max)
    dt = 2.0 * f_max / resolution
    table = np.zeros((resolution, resolution))
    if iy.size == 0 or ix.size == 0:
        return table
    cropped = power.shape == (iy.size, ix.size)  # the caller kept only the bins the grid uses
    # Rows first (the scan's bins → texels), gathered straight from the half-plane:
    # no copy of the sub-array.  ix is a prefix of the rfft columns (fx ≥ 0, ascending).
    cols = power if cropped else power[:, : ix.size]
    rows = np.arange(iy.size) if cropped else iy
    wy = _overlaps(fy[iy], dfy, resolution, f_max)
    wy = (wy[0], rows[wy[1]], wy[2])  # bin index → row of ``cols``
    half = _apply_overlaps(cols, wy, resolution)
    # columns as rows of the (small) transposed result
    table += _apply_overlaps(half.T.copy(), _overlaps(fx[ix], dfx, resolution, f_max), resolution).T
    mirror = fx[ix] > 0
    if nx is not None and nx % 2 == 0:
        mirror &= ix != len(fx) - 1
    if mirror.any():
        wy_m = _overlaps(-fy[iy], dfy, resolution, f_max)
        wy_m = (wy_m[0], rows[wy_m[1]], wy_m[2])
        half_m = _apply_overlaps(cols, wy_m, resolution).T[mirror]  # columns selected on the small result
        table += _apply_overlaps(half_m, _overlaps(-fx[ix][mirror], dfx, resolution, f_max), resolution).T
    table /= dt * dt
    return np.maximum(table, 0.0)


def _centre_and_window(h: NDArray[np.float64], mean: float, wy: NDArray[np.float64], wx: NDArray[np.float64], out: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(h − mean) · wy[:, None] · wx[None, :]`` into ``out`` (may be ``h``), a band of rows at a time.

    The same arithmetic as three whole-array passes, in one pass through memory.
    """
    step = max(1, (1 << 18) // max(h.shape[1], 1))
    for r0 in range(0, h.shape[0], step):
        band = np.subtract(h[r0:r0 + step], mean, out=out[r0:r0 + step])
        band *= wy[r0:r0 + step, None]
        band *= wx[None, :]
    return out


def _layer_blur(psd: NDArray[np.float64], band: NDArray[np.float64], sigma_px: float) -> tuple[NDArray[np.float64], float]:
    """The paper's multi-layer consolidation: Gaussian blur of σ ``sigma_px`` texels, band-pass ``band`` again, power kept.

    The blur spreads each line over ±σ_m (0.41 cycles/µm by default: wider
    than a ±10 % band about a 450 nm period), so the second band-pass cuts
    most of a sharp grating's power; the paper's relative units normalise
    that away, physical units would lose it (unnormalised, a shallow 450 nm
    sinusoid keeps 0.42 of its band power and 0.32–0.60× of its
    diffraction).  The blurred, band-passed spectrum is
    therefore rescaled to the power the band holds without the blur,
    ``Σ band · PSD``: the blur reshapes the spectrum inside the band, it does
    not change how much the surface scatters.  Returns the spectrum
    (finite, ≥ 0) and the fraction the blur had kept (1 when ``sigma_px`` is
    0, where the result is the band-passed spectrum unchanged).
    """
    unblurred = np.where(np.isfinite(psd) & (psd > 0), psd * band, 0.0)
    if not sigma_px > 0:
        return unblurred, 1.0
    blurred = gaussian_blur(psd, sigma_px)
    blurred *= band
    blurred = np.where(np.isfinite(blurred) & (blurred > 0), blurred, 0.0)
    target, got = float(unblurred.sum()), float(blurred.sum())
    if not target > 0.0:  # no power in the band: nothing to keep
        return unblurred, 1.0
    if not (got > 0.0 and math.isfinite(target / got)):  # the blur left nothing in the band: keep it unblurred
        return unblurred, 0.0
    blurred *= target / got
    return blurred, got / target


def compute_spectrum(
    hf: HeightField,
    params: BuildParams,
    period_mean_m: float,
    period_std_m: float,
    progress: Progress | None = None,
    exact_window_order: bool = False,
) -> SpectrumResult:
    """Run the spectrum pipeline on a scan.

    Parameters
    ----------
    hf
        The scan.
    params
        Filter type, windows, blur, medium, resolution.
    period_mean_m, period_std_m
        μ and σ of the pass band (the caller resolves detected defaults).
    progress
        Called with (fraction, message) between steps; may raise to cancel.
    exact_window_order
        Band-pass before the coherence window, as the paper orders the steps
        (two more full-size FFTs); the default applies the window first, which
        gives the same tables to within the test's tolerance.

    Raises
    ------
    UserError
        When the pass band lies beyond the scan's Nyquist frequency or below
        its fundamental (the scan cannot resolve that period).
    """
    report = progress or (lambda fraction, message: None)
    dy, dx = hf.pixel_size_m
    ny, nx = hf.shape
    f_lo, f_hi = band_limits(period_mean_m, period_std_m)
    nyquist = 0.5 / max(dy, dx)
    fundamental = 1.0 / min(hf.size_m)
    name = hf.source or hf.format
    if f_lo > nyquist:
        raise UserError(
            f"period-mean: {period_mean_m * 1e9:.0f} nm is finer than the scan resolves "
            f"({name}: pixel {max(dy, dx) * 1e9:.1f} nm, Nyquist period {1e9 / nyquist:.0f} nm)"
        )
    if f_hi < fundamental:
        raise UserError(
            f"period-mean: {period_mean_m * 1e6:.3g} µm is longer than the scan "
            f"({name}: {min(hf.size_m) * 1e6:.3g} µm)"
        )
    # σ = 0 (or a band narrower than a frequency bin) would pass nothing: widen it to
    # one FFT bin and two table texels about its centre.
    min_width = max(1.0 / (ny * dy), 1.0 / (nx * dx), 4.5 * 0.5 * (f_lo + f_hi) / params.resolution)
    if f_hi - f_lo < min_width:
        centre = 0.5 * (f_lo + f_hi)
        f_lo, f_hi = max(centre - 0.5 * min_width, 0.0), centre + 0.5 * min_width

    def grid_extent(reach: float) -> float:
        f_max = min(reach, 1.05 * f_hi if np.isfinite(f_hi) else np.inf, nyquist)
        return max(f_max, 1.05 * f_lo)

    # Period scales up to c_max probe c·f: keep frequencies up to c_max times the reach, at
    # the texel pitch the grid has for scale 1 (more texels only where the reach bounds it).
    f_max_1 = grid_extent(reach_max_per_m(params.medium_ior))
    f_max = grid_extent(reach_max_per_m(params.medium_ior, params.period_scale_max))
    resolution = int(params.resolution)
    if f_max > f_max_1 * (1 + 1e-12):
        resolution = min(2 * int(math.ceil(0.5 * params.resolution * f_max / f_max_1)), 4096)
    f_hi_eff = min(f_hi, f_max)

    report(0.05, "levelling")
    scan = hf.heights_m
    if params.remove_lines:
        hf = remove_line_offsets(hf)
    if params.level:
        hf = level_plane(hf)
    h = filled(hf)
    mean = h.mean()
    out = np.empty_like(h) if h is scan else h  # in place only on our own copy: the caller's scan is never modified

    report(0.15, "windows")
    # Windows are separable: apply them as row/column vectors (no N² window array).
    pre_y, pre_x = blackman_harris(ny), blackman_harris(nx)
    coh_y, coh_x = coherence_window_1d((ny, nx), hf.pixel_size_m, params.coherence_fwhm_m)
    window_power = float(np.mean((pre_y * coh_y) ** 2) * np.mean((pre_x * coh_x) ** 2))
    fy = np.fft.fftfreq(ny, dy)
    fx = np.fft.rfftfreq(nx, dx)
    if exact_window_order:
        # The paper's order: band-pass, back to space, coherence window, FFT again.
        h = _centre_and_window(h, mean, pre_y, pre_x, out)
        spec = _fft.rfft2(h)
        del h, out
        spec *= bandpass_kernel(np.hypot(fy[:, None], fx[None, :]), f_lo, f_hi_eff, params.filter)
        field = _fft.irfft2(spec, s=(ny, nx))
        del spec
        field *= coh_y[:, None]
        field *= coh_x[None, :]
        spec = _fft.rfft2(field)
        del field
    else:
        # Both windows first, one FFT, then the band-pass.  The coherence
        # window's transform is ~1/fwhm wide (0.015 cycles/µm for 65 µm), far
        # narrower than the pass band and than the layer blur that follows, so
        # the order changes only a sliver at the band edges, which the second
        # band-pass cuts again (tests/test_physics.py holds the two orders
        # equal); it saves an inverse and a forward FFT of the whole scan.
        h = _centre_and_window(h, mean, pre_y * coh_y, pre_x * coh_x, out)
        spec = _fft.rfft2(h)
        del h, out
    report(0.60, "power spectrum")
    # PSD with ∫ PSD d²f = variance of the (pre-window) heights, m⁴ -- only on the bins
    # the table grid covers (the resampling drops the rest; beyond the reach of visible
    # light that is most of a fine scan's half-plane).
    _, _, iy, ix = _table_bins(fy, fx, f_max)
    if iy.size < spec.shape[0] or ix.size < spec.shape[1]:
        spec = spec[iy, : ix.size]
    power = np.square(spec.real)
    power += np.square(spec.imag)
    del spec
    if not exact_window_order:
        fr = np.hypot(fy[iy][:, None], fx[None, : ix.size])
        power *= bandpass_kernel(fr, f_lo, f_hi_eff, params.filter) ** 2
        del fr
    power *= dx * dy / (nx * ny * max(window_power, 1e-300))

    report(0.75, "resampling")
    psd = _resample_to_table(power, fy, fx, resolution, f_max, nx)
    del power
    df_t = 2.0 * f_max / resolution

    report(0.85, "layer blur")
    c = table_axis(resolution, f_max)
    band = bandpass_kernel(np.hypot(c[:, None], c[None, :]), f_lo, f_hi_eff, params.filter)
    psd, layer_blur_kept = _layer_blur(psd, band, params.layers_sigma_per_um * 1e6 / df_t)
    band_variance = float(psd.sum() * df_t * df_t)
    report(0.95, "spectrum done")
    return SpectrumResult(
        psd_m4=psd,
        f_max_per_m=float(f_max),
        band_per_m=(float(f_lo), float(f_hi_eff)),
        period_mean_m=float(period_mean_m),
        period_std_m=float(period_std_m),
        band_variance_m2=band_variance,
        native_df_per_m=(1.0 / (ny * dy), 1.0 / (nx * dx)),
        layer_blur_kept=layer_blur_kept,
    )
