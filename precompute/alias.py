"""Walker/Vose alias table: sampling the spectrum's texels in proportion to their power (the lobe path).

:func:`build_alias_table` gives the table per texel; :func:`alias_buckets` lays it
out as the shader reads it (``alias.exr``): buckets in a fixed shuffled order, so
that the few draws of one shading point, taken from consecutive buckets, sit in
one or two cache lines and are still independent texels of the spectrum.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["build_alias_table", "alias_buckets", "ALIAS_SHUFFLE_SEED"]


#: Seed of the fixed bucket order of :func:`alias_buckets` (a build is reproducible byte for byte).
ALIAS_SHUFFLE_SEED = 0x5C12


#: Rounds of bulk pairing before the few texels left go through Vose's loop.
_ALIAS_BULK_ROUNDS = 64


def _pair_in_bulk(scaled: NDArray[np.float64], threshold: NDArray[np.float64], alias: NDArray[np.int64]) -> None:
    """Vose's pairing of light (< 1) and heavy (≥ 1) texels, a round at a time, in place.

    Lay the light texels' deficits (1 − s) end to end against the heavy
    texels' surpluses (s − 1): each light texel takes its whole deficit from
    the heavy one whose cumulative surplus covers the end of its deficit.  A
    heavy texel so loses at most one deficit more than its surplus, never
    below 0; if it drops under 1 it is light in the next round.  Each texel
    is settled once, as in Vose's loop, which finishes the rare remainder.
    """
    light = np.flatnonzero(scaled < 1.0)
    heavy = np.flatnonzero(scaled >= 1.0)
    for _ in range(_ALIAS_BULK_ROUNDS):
        if light.size == 0 or heavy.size == 0:
            break
        surplus = np.cumsum(scaled[heavy] - 1.0)
        deficit = np.cumsum(1.0 - scaled[light])
        j = np.searchsorted(surplus, deficit * (1.0 - 1e-12), side="left")
        ok = j < heavy.size  # beyond the total surplus only by rounding: left for the loop
        if not ok.any():
            break
        k, g = light[ok], heavy[j[ok]]
        threshold[k] = scaled[k]
        alias[k] = g
        taken = np.bincount(j[ok], weights=1.0 - scaled[k], minlength=heavy.size)
        scaled[heavy] = np.maximum(scaled[heavy] - taken, 0.0)
        scaled[k] = 1.0  # settled
        dropped = scaled[heavy] < 1.0
        light = np.concatenate([light[~ok], heavy[dropped]])
        heavy = heavy[~dropped]
    # Vose's loop for what is left (plain Python lists: numpy scalars are slow).
    sc = scaled.tolist()
    small, large = light.tolist(), heavy.tolist()
    while small and large:
        k = small.pop()
        g = large[-1]
        threshold[k] = sc[k]
        alias[k] = g
        sc[g] -= 1.0 - sc[k]
        if sc[g] < 1.0:
            large.pop()
            small.append(g)
    # Leftovers are 1 up to rounding: they keep themselves.
    for k in small + large:
        threshold[k] = 1.0
        alias[k] = k


def build_alias_table(weights: NDArray[np.float64]) -> NDArray[np.float32]:
    """Walker/Vose alias table for sampling texels in proportion to ``weights``.

    Returns ``(N, N, 3)`` float32: keep threshold, alias index (exact integer
    in float32 for N ≤ 4096) and the texel's probability.  Sampling: pick
    ``k = floor(u₁ N²)``; keep it if ``u₂ < threshold[k]``, else take
    ``alias[k]``.  Texels of zero weight are never returned.  All-zero
    weights give threshold 0 and probability 0 everywhere (nothing to sample).
    """
    n_rows, n_cols = weights.shape
    w = np.asarray(weights, dtype=np.float64).ravel()
    w = np.where(np.isfinite(w) & (w > 0), w, 0.0)
    if w.max(initial=0.0) > 0:
        w = w / w.max()  # huge weights must not overflow the sum, denormal ones not lose precision
    m = w.size
    out = np.zeros((m, 3), dtype=np.float64)
    total = w.sum()
    if total <= 0 or not np.isfinite(total):
        return out.reshape(n_rows, n_cols, 3).astype(np.float32)
    prob = w / total
    scaled = prob * m
    threshold = np.ones(m)
    alias = np.arange(m, dtype=np.int64)
    _pair_in_bulk(scaled, threshold, alias)
    # A zero-weight texel with threshold 1 (rounding) must not return itself.
    zero = prob == 0
    if zero.any():
        fix = zero & (alias == np.arange(m))
        threshold[fix] = 0.0
        alias[fix] = int(np.argmax(prob))
    out[:, 0] = threshold
    out[:, 1] = alias
    out[:, 2] = prob
    return out.reshape(n_rows, n_cols, 3).astype(np.float32)


def alias_buckets(table: NDArray[np.float32]) -> NDArray[np.float32]:
    """The alias table as ``alias.exr`` holds it: ``(N, N, 3)`` float32 buckets in a shuffled order.

    Bucket ``b`` (flat index, row-major) holds ``(keep threshold, texel, alias
    texel)`` of texel ``π(b)``, ``π`` a fixed pseudo-random permutation
    (:data:`ALIAS_SHUFFLE_SEED`).  Sampling: pick a bucket ``b`` uniformly,
    keep its texel if ``u < threshold`` else take its alias texel: since ``π(b)``
    is then uniform too, the outcome probabilities are those of ``table``
    exactly.  The shader reads a shading point's draws from consecutive buckets
    ``b₀, b₀ + 1, …`` (mod N²), ``b₀`` uniform: each draw has the right
    distribution (the sum of the lobes stays unbiased), the texels of one point
    are those of a random permutation (as good as independent), and the reads
    share cache lines — a random read into a 4 MB table is a cache miss, the
    dearest step of a lobe (bench/lobe_cost.py).  The texel probability (channel
    2 of ``table``) is not stored: the lobe weights do not need it.  An empty
    ``table`` (all zeros, nothing to sample) gives all zeros.

    Parameters
    ----------
    table : ndarray, shape (N, N, 3)
        :func:`build_alias_table`'s output.
    """
    n_rows, n_cols, _ = table.shape
    flat = table.reshape(-1, 3)
    m = flat.shape[0]
    out = np.zeros((m, 3), dtype=np.float32)
    if not np.any(flat[:, 2] > 0):
        return out.reshape(n_rows, n_cols, 3)
    perm = np.random.default_rng(ALIAS_SHUFFLE_SEED).permutation(m).astype(np.int32)
    out[:, 0] = flat[perm, 0]
    out[:, 1] = perm  # exact in float32 for N ≤ 4096
    out[:, 2] = flat[perm, 1]
    return out.reshape(n_rows, n_cols, 3)
