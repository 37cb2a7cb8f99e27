"""Dominant period and orientation of a real AFM scan, with a confidence.

Real instrument scans are not clean gratings: a 1/f roughness background,
scan-line offsets (a ridge of power along f_x = 0), tilt residue, particles,
pits and electrical-noise specks dominate their spectra.  The method (see
DESIGN.md §1, "Period detection on real scans"; validated on every real file
by ``bench/period_profiles.py``):

1. Level the plane, fill holes, subtract the mean; Hann window (main lobe
   ±2 bins, so a coarse grating with 2-4 periods keeps its fundamental apart
   from DC, unlike Blackman-Harris' ±4).
2. Search only between ``MIN_PERIODS`` periods per scan and
   ``MIN_PIXELS_PER_PERIOD`` pixels per period.  The scan-line columns
   ``|k_x| <= SCAN_LINE_MASK_BINS`` are masked (a grating exactly parallel to
   the scan lines is indistinguishable from line offsets).
3. No whitening by a pixel's own ring: off the axes, a 2-D peak (5x5
   binomial smoothing) is measured against the median of raw power over a
   window of rings holding >= ``MIN_BACKGROUND_BINS`` bins; the axis bands
   (within ``AXIS_BINS`` bins or a ±6° wedge of an axis: scan-line and
   row/column artefacts) against their own median along the band.
4. 2-D candidates (gratings, lattice row sets, anisotropic ridges): local
   maxima with prominence >= ``GRATING_MIN_PROMINENCE``, most excess power
   first; each must also (a) repeat: the profile across its ridges, band-passed
   to an octave either side, has an autocorrelation side maximum within
   ±35 % of the period of at least ``ACF_MIN_GRATING``, and (b) matter: its
   direction carries >= ``MIN_PEAK_SHARE`` of the power in its octave.
5. Ring candidate (isotropic order: labyrinths, ordered pits): the ring mean
   of the off-axis power must rise above the lowest level on both sides by
   ``RING_MIN_PROMINENCE`` and ``RING_MIN_SIGNIFICANCE`` ring noises, and the
   angle-averaged autocorrelation must swing >= ``ACF_MIN_RING`` from its
   trough to its side peak (a J0 pattern: trough at 0.61/f0, peak at 1.117/f0).
6. Confidence is 0.5 at a threshold and 1 at its square (the weakest of a
   candidate's tests); below 0.5 for every candidate the answer is ``nan``
   with a reason that names the strongest evidence seen.

The period is refined by parabolic interpolation of the peak.  A lattice
reports its strongest row spacing (the diffraction period), not the
nearest-neighbour distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .heightfield import HeightField, filled, level_plane

__all__ = ["Periodicity", "detect_period", "MIN_PIXELS_PER_PERIOD", "MIN_PERIODS"]

#: Upper frequency limit: a period must span at least this many pixels.
MIN_PIXELS_PER_PERIOD = 4.0
#: Lower frequency limit: at least this many periods must fit in the scan.
MIN_PERIODS = 2.0
#: Columns |k_x| <= this are never searched (scan-line offsets).
SCAN_LINE_MASK_BINS = 1
#: Axis band half-width in bins (the Hann main lobe).
AXIS_BINS = 2
#: ...widened to a wedge of this slope (about ±6°) for lines that drift along X.
AXIS_WEDGE = 0.1
#: A 2-D peak must carry this many times the background power (smoothed).
GRATING_MIN_PROMINENCE = 8.5
#: Width (factor either side of the candidate) of the band kept for the profile check.
BANDPASS_FACTOR = 2.0
#: The autocorrelation side peak is sought within this factor of the candidate period.
ACF_WINDOW = 1.35
#: The band-passed profile's autocorrelation at one period must reach this (a grating ~0.9).
ACF_MIN_GRATING = 0.2
#: Trough-to-peak swing of the angle-averaged one for a ring (AR labyrinth 0.18; a perfect ring 0.70).
ACF_MIN_RING = 0.14
#: First maximum of J0(2πx) after its first zero, x = 7.0156/(2π).
J0_FIRST_MAX = 7.0155867 / (2.0 * math.pi)
#: Bins in the window that sets a 2-D peak's background.
MIN_BACKGROUND_BINS = 64
#: A 2-D peak must carry this share of the power in its octave (a noise speck: ~1-8 %).
MIN_PEAK_SHARE = 0.1
#: Half-width of the sector around a peak's direction that its share is summed over.
PEAK_SECTOR_DEG = 15.0
#: At most this many 2-D peaks are checked on their profile.
MAX_CANDIDATES = 8
#: Off-axis bins per independent sample of a ring mean (conjugate pairs x the window).
RING_BINS_PER_SAMPLE = 4.0
#: A ring's mean must rise above the lowest level on both sides by this factor.
RING_MIN_PROMINENCE = 1.6
#: ...and by this many ring noises (ring-to-ring jitter or counting noise, whichever is larger).
RING_MIN_SIGNIFICANCE = 5.0


@dataclass(frozen=True)
class Periodicity:
    """Result of :func:`detect_period`.

    Attributes
    ----------
    period_m
        Dominant period (metres); ``nan`` when no period is found with
        confidence (see ``reason``).
    orientation_deg
        Direction of the dominant wave vector (across the ridges) from +X,
        counter-clockwise towards +Y, in [-90, 90); ``nan`` with no period.
        For a ring (isotropic) answer it is the ring's strongest direction.
    prominence
        Peak power over the background at its radius (> 1 is an excess).
    confidence
        In [0, 1]: 1 when the winning candidate clears both of its thresholds
        by a factor of two, 0.5 at the thresholds, lower below them.
    kind
        ``"grating"`` (a 2-D peak), ``"ring"`` (an isotropic excess) or ``"none"``.
    reason
        Why there is no period (empty when there is one).
    autocorrelation
        The band-passed profile's autocorrelation at one period (1 for a perfect
        grating): how much the scan repeats itself at ``period_m``.
    """

    period_m: float
    orientation_deg: float
    prominence: float
    confidence: float = 0.0
    kind: str = "none"
    reason: str = ""
    autocorrelation: float = 0.0

    @property
    def found(self) -> bool:
        """True when a period was detected with confidence."""
        return math.isfinite(self.period_m)





def _none(reason: str, prominence: float = 0.0, confidence: float = 0.0) -> Periodicity:
    return Periodicity(float("nan"), float("nan"), float(prominence), float(confidence), "none", reason)


def _hann(n: int) -> NDArray[np.float64]:
    return 0.5 - 0.5 * np.cos(2.0 * np.pi * (np.arange(n) + 0.5) / n)


def _smooth(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """5x5 binomial smoothing with wrap-around (the spectrum is periodic).

    Averaging ~12 bins takes a noise speck from ~10x its ring (the maximum of
    10^4 exponential samples) down to < 3x, while a grating peak (a few bins
    wide after the window) or a broad quasi-periodic blob keeps its contrast.
    """
    k = np.array([1.0, 4.0, 6.0, 4.0, 1.0]) / 16.0
    out = np.zeros_like(a)
    for i, w in enumerate(k):
        out += w * np.roll(a, i - 2, axis=0)
    tmp = out
    out = np.zeros_like(a)
    for i, w in enumerate(k):
        out += w * np.roll(tmp, i - 2, axis=1)
    return out


def _windowed_median(ring: NDArray[np.int64], values: NDArray[np.float64], nring: int,
                     min_count: int, min_half: int) -> NDArray[np.float64]:
    """Per ring k, the median of ``values`` over rings k-w..k+w.

    ``w`` is at least ``min_half`` and k/4, and grows until the window holds
    ``min_count`` values; nan where there are none at all.
    """
    order = np.argsort(ring, kind="stable")
    r, v = ring[order], values[order]
    edges = np.searchsorted(r, np.arange(nring + 1))
    out = np.full(nring, np.nan)
    for k in range(nring):
        w = max(min_half, k // 4)
        while True:
            lo, hi = edges[max(k - w, 0)], edges[min(k + w + 1, nring)]
            if hi - lo >= min_count or (k - w <= 0 and k + w >= nring - 1):
                break
            w += 1
        if hi > lo:
            out[k] = np.median(v[lo:hi])
    return out


def _bandpassed(h: NDArray[np.float64], pixel: tuple[float, float], f0: float) -> NDArray[np.float64]:
    """The levelled scan restricted to |f| in [f0/BANDPASS_OCTAVES, f0*BANDPASS_OCTAVES]: the pattern, not the 1/f background."""
    ny, nx = h.shape
    fy = np.fft.fftfreq(ny, pixel[0])
    fx = np.fft.rfftfreq(nx, pixel[1])
    fr = np.hypot(fy[:, None], fx[None, :])
    keep = (fr >= f0 / BANDPASS_FACTOR) & (fr <= f0 * BANDPASS_FACTOR)
    return np.fft.irfft2(np.fft.rfft2(h) * keep, s=h.shape)


def profile_autocorrelation(
    h: NDArray[np.float64], pixel: tuple[float, float], angle_deg: float, max_lag_m: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Autocorrelation of the scan's profile along a direction.

    The heights are averaged along the lines perpendicular to ``angle_deg``
    (the wave vector's direction), which leaves the profile across the ridges
    (projection-slice: a lattice's rows collapse onto their spacing); its
    normalised autocorrelation is returned at lags 0 .. ``max_lag_m``.

    Returns
    -------
    lags_m, acf
        ``acf[0] == 1``; a periodic profile has a side maximum at its period.
    """
    ny, nx = h.shape
    dy, dx = pixel
    step = min(dy, dx)
    t = math.radians(angle_deg)
    s = (np.arange(nx) * dx * math.cos(t))[None, :] + (np.arange(ny) * dy * math.sin(t))[:, None]
    b = np.rint((s - s.min()) / step).astype(np.int64).ravel()
    n = np.bincount(b)
    p = np.bincount(b, weights=h.ravel()) / np.maximum(n, 1)
    w = n.astype(np.float64)  # lines of the rotated grid hold different pixel counts
    p = p - float(np.sum(w * p) / np.sum(w))
    m = len(p)
    nfft = 1 << int(math.ceil(math.log2(2 * m)))
    num = np.fft.irfft(np.abs(np.fft.rfft(w * p, nfft)) ** 2, nfft)[:m]
    cnt = np.fft.irfft(np.abs(np.fft.rfft(w, nfft)) ** 2, nfft)[:m]
    nlag = min(m - 1, int(max_lag_m / step) + 1)
    # Unbiased (per overlapping pair) so a coarse grating's far lags are not shrunk.
    acf = num[: nlag + 1] / np.maximum(cnt[: nlag + 1], 1.0)
    acf = acf / acf[0] if acf[0] > 0 else acf
    return np.arange(nlag + 1) * step, acf


def radial_autocorrelation(
    h: NDArray[np.float64], pixel: tuple[float, float], max_lag_m: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Angle-averaged autocorrelation of the scan (isotropic patterns)."""
    ny, nx = h.shape
    dy, dx = pixel
    step = min(dy, dx)
    num = np.fft.irfft2(np.abs(np.fft.rfft2(h, s=(2 * ny, 2 * nx))) ** 2, s=(2 * ny, 2 * nx))
    one = np.ones_like(h)
    cnt = np.fft.irfft2(np.abs(np.fft.rfft2(one, s=(2 * ny, 2 * nx))) ** 2, s=(2 * ny, 2 * nx))
    acf2 = num / np.maximum(cnt, 1.0)
    ly = np.fft.fftfreq(2 * ny, 1.0 / (2 * ny)) * dy
    lx = np.fft.fftfreq(2 * nx, 1.0 / (2 * nx)) * dx
    r = np.hypot(ly[:, None], lx[None, :])
    ok = (cnt >= 0.25 * h.size) & (r <= max_lag_m)
    b = np.rint(r[ok] / step).astype(np.int64)
    prof = np.bincount(b, weights=acf2[ok]) / np.maximum(np.bincount(b), 1)
    prof = prof / prof[0] if prof[0] > 0 else prof
    return np.arange(len(prof)) * step, prof


def _side_peak(lags: NDArray[np.float64], acf: NDArray[np.float64], lag: float) -> tuple[float, float]:
    """Position and height of the autocorrelation's side maximum near ``lag``.

    Only an interior local maximum within a factor ``ACF_WINDOW`` of ``lag``
    counts (an autocorrelation still falling or rising through the window is
    no repeat); ``(nan, 0)`` when there is none.
    """
    sel = (lags >= lag / ACF_WINDOW) & (lags <= lag * ACF_WINDOW)
    idx = np.nonzero(sel)[0]
    if len(idx) < 3:
        return float("nan"), 0.0
    j = int(idx[np.argmax(acf[idx])])
    if j in (idx[0], idx[-1]) or j == 0 or j >= len(acf) - 1:
        return float("nan"), 0.0
    dj = _parabolic(acf[j - 1], acf[j], acf[j + 1]) if 0 < j < len(acf) - 1 else 0.0
    step = lags[1] - lags[0]
    return float(lags[j] + dj * step), float(acf[j])


def _swing(lags: NDArray[np.float64], acf: NDArray[np.float64], f0: float) -> float:
    """Rise of the angle-averaged autocorrelation from its trough to its side peak.

    A ring of radius f0 correlates as J0(2π f0 r): trough -0.40 at r = 0.61/f0,
    side peak +0.30 at 1.117/f0 (swing 0.70); liquid-like order (pits,
    labyrinths) keeps a clear trough and a weak side peak.
    """
    trough = (lags >= 0.3 / f0) & (lags <= 0.9 / f0)
    peak = (lags >= 0.9 / f0) & (lags <= 1.5 / f0)
    if not trough.any() or not peak.any():
        return 0.0
    return float(np.max(acf[peak]) - np.min(acf[trough]))


def _neighbour_max(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Maximum over the 3x3 neighbourhood (wrap-around)."""
    out = a.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy or dx:
                out = np.maximum(out, np.roll(np.roll(a, dy, axis=0), dx, axis=1))
    return out


def _refine(smooth: NDArray[np.float64], iy: int, ix: int, kx: NDArray[np.int64], ky: NDArray[np.int64],
            size_x: float, size_y: float) -> tuple[float, float]:
    """Sub-bin |f| and wave-vector angle (degrees, [-90, 90)) of a spectral peak."""
    ny, nx = smooth.shape

    def at(y: int, x: int) -> float:
        return float(np.log(max(smooth[y % ny, x % nx], 1e-300)))

    ddy = _parabolic(at(iy - 1, ix), at(iy, ix), at(iy + 1, ix))
    ddx = _parabolic(at(iy, ix - 1), at(iy, ix), at(iy, ix + 1))
    fx, fy = (kx[ix] + ddx) / size_x, (ky[iy] + ddy) / size_y
    return math.hypot(fx, fy), (math.degrees(math.atan2(fy, fx)) + 90.0) % 180.0 - 90.0


def _peak_share(power: NDArray[np.float64], background: NDArray[np.float64], fr: NDArray[np.float64],
                ang_map: NDArray[np.float64], f: float, angle_deg: float, exclude: NDArray[np.bool_]) -> float:
    """Share of the power in the annulus |f|/√2..|f|√2 that the peak's direction carries above background.

    Summed over the sector within ``PEAK_SECTOR_DEG`` of the peak's direction
    (both half-planes), unclipped, so noise averages to zero: a grating, a
    lattice row set or a bundle of ridges with some orientation spread carries
    tens of per cent; an electrical-noise speck, however sharp, a per cent.
    ``exclude`` (the scan-line band, unless the peak lies in it) is left out.
    """
    ann = (fr >= f / math.sqrt(2.0)) & (fr <= f * math.sqrt(2.0))
    total = float(power[ann].sum())
    dang = np.abs((ang_map - angle_deg + 90.0) % 180.0 - 90.0)
    sector = ann & (dang <= PEAK_SECTOR_DEG) & ~exclude
    excess = float((power - background)[sector].sum())
    return max(excess, 0.0) / total if total > 0 else 0.0


def _times(ratio: float) -> str:
    """A ratio for a message in words: "1.8 times", "35 times", "over a thousand times" (no 10²² figures)."""
    if not math.isfinite(ratio) or ratio >= 1000.0:
        return "over a thousand times"
    return f"{ratio:.2g} times" if ratio < 10.0 else f"{ratio:.0f} times"


def _length(m: float) -> str:
    """A length for a message: nm below 10 µm, µm below 10 mm, else mm."""
    if m < 1e-5:
        return f"{m * 1e9:.3g} nm"
    if m < 1e-2:
        return f"{m * 1e6:.3g} µm"
    return f"{m * 1e3:.3g} mm"


def _parabolic(v_m: float, v_0: float, v_p: float) -> float:
    """Sub-bin offset of a peak from three samples (in [-0.5, 0.5])."""
    den = v_m - 2.0 * v_0 + v_p
    if den >= 0 or not math.isfinite(den):
        return 0.0
    return float(np.clip(0.5 * (v_m - v_p) / den, -0.5, 0.5))


def _confidence(prominence: float, threshold: float) -> float:
    """0.5 at the threshold, 1 at its square (geometric scale), 0 at no excess."""
    if prominence <= 1.0:
        return 0.0
    return float(min(1.0, 0.5 * math.log(prominence) / math.log(threshold)))


def detect_period(hf: HeightField, max_pixels: int = 1024) -> Periodicity:
    """Find the dominant spatial period of a scan, or say why there is none.

    Parameters
    ----------
    hf
        The scan (levelled here; the original is not changed).
    max_pixels
        A central crop of at most this many pixels per side is analysed: the
        period needs a few dozen periods, not every pixel.

    Returns
    -------
    Periodicity
        ``period_m`` is ``nan`` with a ``reason`` when the confidence is low.
    """
    ny0, nx0 = hf.shape
    cy, cx = min(ny0, max_pixels), min(nx0, max_pixels)
    oy, ox = (ny0 - cy) // 2, (nx0 - cx) // 2
    crop = hf.replace(heights_m=hf.heights_m[oy : oy + cy, ox : ox + cx], valid=hf.valid[oy : oy + cy, ox : ox + cx])
    if not crop.valid.any():
        return _none("the scan has no valid pixel")
    ny, nx = crop.shape
    if ny < 16 or nx < 16:
        return _none(f"the scan is too small ({nx}x{ny} px) to find a period")
    h0 = filled(level_plane(crop))
    h0 = h0 - h0.mean()
    h = h0
    if not np.any(h):
        return _none("the scan is flat")
    dy, dx = crop.pixel_size_m
    h = h * _hann(ny)[:, None] * _hann(nx)[None, :]
    power = np.fft.fftshift(np.abs(np.fft.fft2(h)) ** 2)
    # Frequencies in bins of the coarser axis step, so rings are round in metres.
    ky = np.arange(ny) - ny // 2
    kx = np.arange(nx) - nx // 2
    kyy, kxx = np.meshgrid(ky, kx, indexing="ij")
    fyy, fxx = kyy / (ny * dy), kxx / (nx * dx)
    fr = np.hypot(fxx, fyy)
    df = max(1.0 / (ny * dy), 1.0 / (nx * dx))
    ring = np.rint(fr / df).astype(np.int64)
    nring = int(ring.max()) + 1
    f_lo = MIN_PERIODS / min(ny * dy, nx * dx)
    f_hi = 1.0 / (MIN_PIXELS_PER_PERIOD * max(dy, dx))
    k_lo, k_hi = int(math.ceil(f_lo / df - 1e-9)), int(math.floor(f_hi / df + 1e-9))
    if k_hi - k_lo < 4:
        return _none("the scan is too small to search between 2 periods and 4 px per period")
    band = (ring >= k_lo) & (ring <= k_hi)
    half = (kyy > 0) | ((kyy == 0) & (kxx > 0))  # a real field's spectrum is symmetric
    # Scan-line offsets put power at all f_y near f_x = 0; lines that are not
    # constant along X widen it into a narrow wedge.  Row/column artefacts do the
    # same at f_y = 0.  These bands are searched against a background of their own.
    on_fx0 = np.abs(kxx) <= np.maximum(AXIS_BINS, AXIS_WEDGE * np.abs(kyy))
    on_fy0 = (np.abs(kyy) <= np.maximum(AXIS_BINS, AXIS_WEDGE * np.abs(kxx))) & ~on_fx0
    off_axis = ~(on_fx0 | on_fy0)
    smooth = _smooth(power)

    # Background of the 2-D peak search: the ring median off the axes; along each
    # axis band, the median of that band over a window of radii (a broadband line
    # artefact is its own background there, a sharp grating on the axis is not).
    background = np.zeros_like(power)
    # Raw-power medians (/ln 2: the median of an exponential variable) are not
    # pulled up by a peak that fills a few bins; smoothing would spread it.
    # Off the axes a ring is widened until it holds MIN_BACKGROUND_BINS (the
    # first rings hold a handful, and a lattice peak would be its own median).
    off_bg = _windowed_median(ring[off_axis], power[off_axis], nring, MIN_BACKGROUND_BINS, 0)
    background[off_axis] = off_bg[ring[off_axis]] / math.log(2.0)
    # (the masked scan-line columns are left out: their power is the artefact)
    for part in (on_fx0 & (np.abs(kxx) > SCAN_LINE_MASK_BINS), on_fy0):
        bg = _windowed_median(ring[part], power[part], nring, MIN_BACKGROUND_BINS // 2, 3)
        bg = np.where(np.isfinite(bg), bg, off_bg)
        background[part] = bg[ring[part]] / math.log(2.0)
    # Scan-line offsets are masked: the f_x = 0 column and its window neighbours
    # (a grating exactly parallel to the scan lines looks the same; see DESIGN §1).
    search = band & half & (background > 0) & (np.abs(kxx) > SCAN_LINE_MASK_BINS)
    if not search.any():
        return _none("no spectral power in the searchable band")
    score = np.where(search, smooth / np.where(background > 0, background, 1.0), 0.0)

    # --- 2-D candidates (gratings, lattices, anisotropic ridges) ----------------------------
    # Local maxima that stand out from their background, most excess power
    # first (a tiny electrical-noise speck does not beat the pattern); each is
    # checked on the profile across its ridges below, the first that repeats wins.
    pixel = (dy, dx)
    ang_map = (np.degrees(np.arctan2(fyy, fxx)) + 90.0) % 180.0 - 90.0
    peaks = search & (score >= GRATING_MIN_PROMINENCE) & (smooth >= _neighbour_max(smooth))
    order = np.argsort(-np.where(peaks, smooth - background, -np.inf), axis=None)[: int(peaks.sum())]
    g_best: tuple[float, float, float, float, float] | None = None  # (conf, f, angle, prom, acf)
    g_prom = float(np.max(score))
    for idx in order[:MAX_CANDIDATES]:
        iy, ix = np.unravel_index(int(idx), score.shape)
        prom = float(score[iy, ix])
        f, ang = _refine(smooth, iy, ix, kx, ky, nx * dx, ny * dy)
        lags, acf = profile_autocorrelation(_bandpassed(h0, pixel, f), pixel, ang, ACF_WINDOW / f)
        _, rep = _side_peak(lags, acf, 1.0 / f)
        share = _peak_share(power, background, fr, ang_map, f, ang,
                            on_fx0 if not on_fx0[iy, ix] else np.abs(kxx) <= SCAN_LINE_MASK_BINS)
        conf = min(_confidence(prom, GRATING_MIN_PROMINENCE), _confidence(1.0 + rep, 1.0 + ACF_MIN_GRATING),
                   _confidence(1.0 + share, 1.0 + MIN_PEAK_SHARE)) if rep > 0 else 0.0
        if g_best is None or conf > g_best[0]:
            g_best = (conf, f, ang, prom, rep)
        if conf >= 0.5:
            break

    # --- ring candidate (isotropic quasi-periodic: labyrinths, ordered pits) ---------------
    # Ring mean of the off-axis power; a period is a bump that rises above the
    # lowest level on both sides of it (topographic prominence in log power).
    r_conf, r_prom, r_f, r_sig = 0.0, 1.0, float("nan"), 0.0
    kb = np.arange(k_lo, k_hi + 1)
    sums = np.bincount(ring[off_axis], weights=power[off_axis], minlength=nring)
    cnts = np.bincount(ring[off_axis], minlength=nring)
    kb = kb[cnts[kb] > 0]
    if len(kb) >= 5:
        prof = np.log(np.maximum(sums[kb] / cnts[kb], 1e-300))
        left = np.minimum.accumulate(prof)
        right = np.minimum.accumulate(prof[::-1])[::-1]
        bump = prof - np.maximum(left, right)
        d = np.diff(prof)
        noise = max(1.4826 * float(np.median(np.abs(d - np.median(d)))) / math.sqrt(2.0), 1e-3)
        # A ring's own noise too (log of a mean of N/RING_BINS_PER_SAMPLE independent
        # values: conjugate pairs, the window's correlation): the first rings hold few bins.
        noise = np.maximum(noise, 1.0 / np.sqrt(np.maximum(cnts[kb], 1) / RING_BINS_PER_SAMPLE))
        z = bump / noise
        j = int(np.argmax(z))
        r_prom = float(math.exp(bump[j]))
        r_sig = float(z[j])
        dj = _parabolic(prof[j - 1], prof[j], prof[j + 1]) if 0 < j < len(prof) - 1 else 0.0
        r_f = (kb[j] + dj) * df
        r_conf = min(_confidence(r_prom, RING_MIN_PROMINENCE), 0.5 * r_sig / RING_MIN_SIGNIFICANCE)

    if r_conf > 0 and r_f > 0:
        lags, acf = radial_autocorrelation(_bandpassed(h0, pixel, r_f), pixel, ACF_WINDOW * J0_FIRST_MAX / r_f)
        r_acf = _swing(lags, acf, r_f)
        r_conf = min(r_conf, _confidence(1.0 + r_acf, 1.0 + ACF_MIN_RING)) if r_acf > 0 else 0.0
    else:
        r_acf = 0.0
    g_conf, g_f, g_ang, g_prom_best, g_acf = g_best if g_best is not None else (0.0, float("nan"), float("nan"), g_prom, 0.0)
    # A ring at the same radius is the grating seen by angle: keep the orientation.
    if g_conf >= 0.5 and (g_conf >= r_conf or abs(g_f / r_f - 1.0) < 0.25):
        return Periodicity(1.0 / g_f, g_ang, g_prom_best, g_conf, "grating", "", g_acf)
    if r_conf >= 0.5:
        near = band & half & off_axis & (ring == int(round(r_f / df)))
        k = int(np.argmax(np.where(near, smooth, -1.0)))
        ang = (math.degrees(math.atan2(fyy.flat[k], fxx.flat[k])) + 90.0) % 180.0 - 90.0
        return Periodicity(1.0 / r_f, ang, r_prom, r_conf, "ring", "", r_acf)
    best = max(g_conf, r_conf)
    return _none(
        f"no clear period between {_length(1.0 / f_hi)} and {_length(1.0 / f_lo)} "
        f"(the strongest peak of the spectrum stands {_times(g_prom)} above its background and a ring "
        f"{_times(r_prom)}, the profile repeats with a correlation of {max(g_acf, r_acf):.2f} at that period; "
        f"confidence {best:.2f} of the 0.5 needed)",
        prominence=g_prom, confidence=best,
    )
