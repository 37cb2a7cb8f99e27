"""Fourier-space kernels and spatial windows of the spectrum pipeline.

Band-pass kernels are radial in spatial frequency (cycles per metre), built on
whatever frequency grid the caller passes (the ``rfft2`` half-plane or the
table grid), in the style of scikit-image's ``_fft_based`` filters: a private
kernel builder behind small public functions.

References
----------
Dhillon, D. S. (2021). Procedural rendering of structural colour from AFM
scans (ISVC), Steps 2-5.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .errors import UserError

__all__ = [
    "FILTER_TYPES",
    "band_limits",
    "bandpass_kernel",
    "blackman_harris",
    "coherence_window",
    "coherence_window_1d",
    "gaussian_blur",
]

FILTER_TYPES = ("ideal", "gaussian", "butterworth")
#: Butterworth order: steep enough to look like the ideal band, smooth enough not to ring.
BUTTERWORTH_ORDER = 4
#: FWHM of a Gaussian = this many standard deviations.
FWHM_PER_SIGMA = 2.0 * np.sqrt(2.0 * np.log(2.0))


def band_limits(period_mean_m: float, period_std_m: float, k: float = 1.0) -> tuple[float, float]:
    """Radial pass band ``[1/(μ+kσ), 1/(μ−kσ)]`` in cycles per metre.

    When ``kσ >= μ`` the upper edge is unbounded (``inf``): the caller caps it
    at the highest frequency any visible wavelength can reach.

    Raises
    ------
    UserError
        ``period_mean_m`` not positive or ``period_std_m`` negative.
    """
    if not np.isfinite(period_mean_m) or period_mean_m <= 0:
        raise UserError(f"period-mean: must be a positive length, got {period_mean_m:g} m")
    if not np.isfinite(period_std_m) or period_std_m < 0:
        raise UserError(f"period-std: must be a length >= 0, got {period_std_m:g} m")
    lo = 1.0 / (period_mean_m + k * period_std_m)
    hi = 1.0 / (period_mean_m - k * period_std_m) if period_mean_m > k * period_std_m else np.inf
    return lo, hi


def bandpass_kernel(
    f_radial: NDArray[np.float64], f_lo: float, f_hi: float, kind: str = "ideal"
) -> NDArray[np.float64]:
    """Radial band-pass transfer function on a grid of ``|f|`` values.

    Parameters
    ----------
    f_radial
        ``|f|`` in cycles per metre, any shape.
    f_lo, f_hi
        Band edges (cycles per metre); ``f_lo == f_hi`` (σ = 0) keeps the
        nearest texels only through the non-ideal kernels, and for the ideal
        kernel a band one grid step wide is the caller's job.
    kind
        ``"ideal"`` (the paper's choice: 1 inside, 0 outside), ``"gaussian"``
        (centre and σ from the band), or ``"butterworth"`` (order 4).

    Returns
    -------
    ndarray
        Gain in [0, 1], same shape as ``f_radial``.
    """
    if kind not in FILTER_TYPES:
        raise UserError(f"filter: '{kind}' is not one of {', '.join(FILTER_TYPES)}")
    if kind == "ideal":
        return ((f_radial >= f_lo) & (f_radial <= f_hi)).astype(np.float64)
    centre = 0.5 * (f_lo + f_hi) if np.isfinite(f_hi) else f_lo * 1.5
    half = 0.5 * (f_hi - f_lo) if np.isfinite(f_hi) else f_lo * 0.5
    half = max(half, 1e-12 * max(centre, 1.0))
    x = (f_radial - centre) / half
    if kind == "gaussian":
        return np.exp(-0.5 * x * x)
    return 1.0 / (1.0 + x ** (2 * BUTTERWORTH_ORDER))


def blackman_harris(n: int) -> NDArray[np.float64]:
    """4-term Blackman–Harris window of length ``n`` (sidelobes −92 dB)."""
    if n <= 1:
        return np.ones(max(n, 0))
    a = (0.35875, 0.48829, 0.14128, 0.01168)
    t = 2 * np.pi * np.arange(n) / (n - 1)
    return a[0] - a[1] * np.cos(t) + a[2] * np.cos(2 * t) - a[3] * np.cos(3 * t)


def coherence_window_1d(
    shape: tuple[int, int], pixel_size_m: tuple[float, float], fwhm_m: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gaussian coherence window as its separable factors ``(w_y, w_x)``.

    The window (``w_y[:, None] * w_x[None, :]``) multiplies the field, which
    convolves the spectrum with its transform: light of coherence length
    ``fwhm_m`` (sunlight ≈ 65 µm) cannot resolve spectral detail finer than
    ~1/fwhm.  ``fwhm_m = inf`` gives ones.
    """
    if not np.isfinite(fwhm_m):
        return np.ones(shape[0]), np.ones(shape[1])
    sigma = fwhm_m / FWHM_PER_SIGMA
    wy = np.exp(-0.5 * (((np.arange(shape[0]) - (shape[0] - 1) / 2) * pixel_size_m[0]) / sigma) ** 2)
    wx = np.exp(-0.5 * (((np.arange(shape[1]) - (shape[1] - 1) / 2) * pixel_size_m[1]) / sigma) ** 2)
    return wy, wx


def coherence_window(shape: tuple[int, int], pixel_size_m: tuple[float, float], fwhm_m: float) -> NDArray[np.float64]:
    """The coherence window as a full 2-D array (see :func:`coherence_window_1d`)."""
    wy, wx = coherence_window_1d(shape, pixel_size_m, fwhm_m)
    return np.outer(wy, wx)


def _gaussian_blur_axis(a: NDArray[np.float64], sigma_px: float, axis: int) -> NDArray[np.float64]:
    n = a.shape[axis]
    full_radius = 4.0 * sigma_px
    if full_radius < 1:
        return a
    # Within the grid an output texel only sees kernel taps |x| < n: a wider
    # kernel is cut there (bounded memory for any σ) and normalised by the sum
    # of the whole ±4σ kernel (σ√(2π)·erf(4/√2) once σ > n ≥ 1: the Riemann
    # sum of a Gaussian that wide equals its integral to rounding).
    radius = int(min(np.ceil(full_radius), n))
    x = np.arange(-radius, radius + 1)
    k = np.exp(-0.5 * (x / sigma_px) ** 2)
    if radius < np.ceil(full_radius):
        r_full = math.ceil(full_radius) + 0.5
        k /= sigma_px * math.sqrt(2.0 * math.pi) * math.erf(r_full / (sigma_px * math.sqrt(2.0)))
    else:
        k /= k.sum()
    m = n + 2 * radius
    size = 1 << int(np.ceil(np.log2(m + len(k))))
    pad = [(0, 0)] * a.ndim
    pad[axis] = (radius, radius)
    spec = np.fft.rfft(np.pad(a, pad), n=size, axis=axis)
    shape = [1] * a.ndim
    shape[axis] = -1
    spec *= np.fft.rfft(k, n=size).reshape(shape)
    out = np.fft.irfft(spec, n=size, axis=axis)
    sl = [slice(None)] * a.ndim
    sl[axis] = slice(2 * radius, 2 * radius + n)
    return out[tuple(sl)]


def gaussian_blur(a: NDArray[np.float64], sigma_px: float) -> NDArray[np.float64]:
    """Separable Gaussian blur with zero padding (energy leaving the grid is lost).

    ``sigma_px`` is in grid steps; 0 returns ``a`` unchanged.
    """
    if sigma_px <= 0:
        return a
    out = _gaussian_blur_axis(a, sigma_px, 0)
    out = _gaussian_blur_axis(out, sigma_px, 1)
    return np.maximum(out, 0.0)
