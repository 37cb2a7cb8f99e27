"""Synthetic height-fields: the embedded egg-sac-like default scan and test gratings.

The default scan stands in for the paper's AFM scan of a salamander egg-sac
(Dhillon 2021): quasi-periodic folds whose wave vectors point along X with a
mean period of 230 nm and a spread of 72 nm, an orientation that meanders by
about ±12°, and micro-scale bumps (a few µm wide) on top.  It is made by
spectral synthesis (random phases under a prescribed power spectrum), seeded,
so every machine gets the same scan without a download.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .heightfield import HeightField, make_heightfield

__all__ = ["egg_sac_like", "sinusoidal_grating", "chirped_grating", "random_rough", "circular_grating"]


def egg_sac_like(
    size_px: int = 1536,
    extent_m: float = 72e-6,
    period_mean_m: float = 230e-9,
    period_std_m: float = 72e-9,
    orientation_spread_deg: float = 12.0,
    fold_rms_m: float = 8e-9,
    bump_rms_m: float = 40e-9,
    bump_width_m: float = 4e-6,
    seed: int = 20211004,
) -> HeightField:
    """The embedded default scan: egg-sac-like folds plus micro bumps.

    Parameters
    ----------
    size_px
        Pixels per side (square pixels of ``extent_m / size_px``).
    extent_m
        Scan side length, metres (the paper's scan: 72 µm).
    period_mean_m, period_std_m
        Distribution of the fold period (Gaussian in period).
    orientation_spread_deg
        Standard deviation of the wave-vector direction about +X.
    fold_rms_m
        RMS height of the folds (kept small enough for first-order theory:
        k w A/2 < 0.6 in water at 400 nm).
    bump_rms_m, bump_width_m
        RMS and correlation length of the micro-scale bumps.
    seed
        Seed of the random phases.

    Returns
    -------
    HeightField
        Heights in metres, ``format="synthetic"``.
    """
    rng = np.random.default_rng(seed)
    n = int(size_px)
    dx = extent_m / n
    fx = np.fft.fftfreq(n, dx)
    fy = np.fft.fftfreq(n, dx)
    fyy, fxx = np.meshgrid(fy, fx, indexing="ij")
    fr = np.hypot(fxx, fyy)
    with np.errstate(divide="ignore"):
        period = np.where(fr > 0, 1.0 / fr, np.inf)
    # Angle of the wave vector from the X axis, folded so +f and -f agree.
    ang = np.arctan2(fyy, fxx)
    ang = (ang + np.pi / 2) % np.pi - np.pi / 2
    amp_folds = np.exp(-0.5 * ((period - period_mean_m) / period_std_m) ** 2) * np.exp(
        -0.5 * (np.degrees(ang) / orientation_spread_deg) ** 2
    )
    amp_bumps = np.exp(-0.5 * (fr * bump_width_m * 2 * np.pi) ** 2)
    amp_bumps[0, 0] = 0.0

    def synth(amp: NDArray[np.float64], rms: float) -> NDArray[np.float64]:
        phase = np.exp(2j * np.pi * rng.random(amp.shape))
        field = np.fft.ifft2(np.sqrt(amp) * phase).real
        return field * (rms / max(float(field.std()), 1e-300))

    h = synth(amp_folds, fold_rms_m) + synth(amp_bumps, bump_rms_m)
    return make_heightfield(
        h,
        (dx, dx),
        format="synthetic",
        channel="Height",
        source=f"synthetic egg-sac-like scan (seed {seed})",
        metadata={
            "period_mean_m": f"{period_mean_m:g}",
            "period_std_m": f"{period_std_m:g}",
            "extent_m": f"{extent_m:g}",
        },
    )


def sinusoidal_grating(
    period_m: float,
    amplitude_m: float,
    size_px: int = 512,
    pixel_m: float | None = None,
    orientation_deg: float = 0.0,
) -> HeightField:
    """``h = (A/2) sin(2π k·x / T)``: a sinusoidal grating, peak-to-peak ``amplitude_m``.

    ``pixel_m`` defaults to a value that puts a whole number of periods in the
    scan (no leakage), 16 pixels per period.
    """
    if pixel_m is None:
        pixel_m = period_m / 16
    n = int(size_px)
    y, x = np.meshgrid(np.arange(n) * pixel_m, np.arange(n) * pixel_m, indexing="ij")
    t = np.radians(orientation_deg)
    h = 0.5 * amplitude_m * np.sin(2 * np.pi * (x * np.cos(t) + y * np.sin(t)) / period_m)
    return make_heightfield(h, (pixel_m, pixel_m), format="synthetic", source=f"grating T={period_m:g} m")


def chirped_grating(
    period_m: float,
    amplitude_m: float,
    spread: float = 0.1,
    size_px: int = 512,
    pixel_m: float | None = None,
) -> HeightField:
    """A sharp grating whose local period wanders by ±``spread`` across the scan (straight lines along y).

    ``h = (A/2) sin(φ)`` with local spatial frequency ``(1 + spread · sin(2π x / L)) / T``
    (L the scan's width): the local period runs from ``T/(1 + spread)`` to
    ``T/(1 − spread)``, a band of ±10 % by default.  ``pixel_m`` defaults to 12
    pixels per period.
    """
    if pixel_m is None:
        pixel_m = period_m / 12
    n = int(size_px)
    width = n * pixel_m
    y, x = np.meshgrid(np.arange(n) * pixel_m, np.arange(n) * pixel_m, indexing="ij")
    phase = 2 * np.pi / period_m * (x - spread * width / (2 * np.pi) * np.cos(2 * np.pi * x / width))
    h = 0.5 * amplitude_m * np.sin(phase)
    return make_heightfield(h, (pixel_m, pixel_m), format="synthetic",
                            source=f"chirped grating T={period_m:g} m ±{spread:g}")


def circular_grating(period_m: float, amplitude_m: float, size_px: int = 512, pixel_m: float | None = None) -> HeightField:
    """Concentric sinusoidal rings: the relative-units reference of the paper."""
    if pixel_m is None:
        pixel_m = period_m / 16
    n = int(size_px)
    c = (np.arange(n) - n / 2) * pixel_m
    yy, xx = np.meshgrid(c, c, indexing="ij")
    h = 0.5 * amplitude_m * np.sin(2 * np.pi * np.hypot(xx, yy) / period_m)
    return make_heightfield(h, (pixel_m, pixel_m), format="synthetic", source=f"circular grating T={period_m:g} m")


def random_rough(rms_m: float, correlation_m: float, size_px: int = 512, pixel_m: float = 50e-9, seed: int = 1) -> HeightField:
    """Gaussian random surface with Gaussian autocorrelation (for TIS checks)."""
    rng = np.random.default_rng(seed)
    n = int(size_px)
    f = np.fft.fftfreq(n, pixel_m)
    fyy, fxx = np.meshgrid(f, f, indexing="ij")
    amp = np.exp(-((np.pi * correlation_m) ** 2) * (fxx**2 + fyy**2) / 2)
    field = np.fft.ifft2(amp * np.exp(2j * np.pi * rng.random((n, n)))).real
    field *= rms_m / field.std()
    return make_heightfield(field, (pixel_m, pixel_m), format="synthetic", source="random rough")
