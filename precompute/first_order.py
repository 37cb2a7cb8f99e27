"""Is the scan shallow enough for first-order theory?  One check, written into every manifest.

Both diffraction models are first order in the heights: the efficiency grows
as σ² while the true one (RCWA) saturates and spills into higher orders.
What decides how far off it is is the Rayleigh parameter of the band RMS,
``4π n1 σ / λ``: over 231 sinusoidal gratings (air and water over n = 1.56,
T 190–600 nm, depth 10–100 nm, θi 0–75°, λ 400–700 nm) every case with a
value up to 0.443 is within 10 % of RCWA, the first beyond it is at 0.444,
and the median is 1.20× at 0.6–0.8, 1.54× at 1–1.5 (``bench/first_order.py
validity``; the table is in bench/README.md).  With the cosine of the
incidence angle in it the cases scatter more (10 % is left from 0.17 at 75°),
so the check uses the angle that maximises it, normal incidence, and the
shortest visible λ: a build is *within first order* when
``4π n1 σ_band / 380 nm ≤`` :data:`FIRST_ORDER_LIMIT`.

The albedo bound (glossy + diffraction ≤ the Fresnel reflectance + 2 %) is
what the glossy's scatter loss (:func:`.brdf.specular_loss`) is for, but the
loss is Bennett–Porteus' while the diffraction is the spectrum's own, and the
two need not balance at every angle (a 30 nm-deep 450 nm sinusoid in air
reads 1.067 F in relative units), and once the loss reaches 1 (a deep scan in
physical units) nothing is left to give up.  So each build runs the white furnace of
tests/test_physics.py on its own tables at a few incidences, azimuths and
wavelengths (:func:`white_furnace`, ≈ 0.1 s on any tables) and records the
largest ratio; the ``paper`` model, which has no loss term, is not held to it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from .params import VISIBLE_NM

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from .heightfield import HeightField
    from .params import BuildParams
    from .table_layout import Tables

__all__ = ["FIRST_ORDER_LIMIT", "FIRST_ORDER_RULE", "ALBEDO_BOUND", "rayleigh_parameter", "first_order_check", "first_order_note",
           "glossy_directional_albedo", "white_furnace", "scan_first_order"]

#: Largest ``4π n1 σ_band / λ`` at which first-order (Rayleigh–Rice) efficiency stays within 10 % of RCWA
#: (measured: ``bench/first_order.py validity``).
FIRST_ORDER_LIMIT = 0.44
#: The albedo bound: glossy + diffraction within this factor of the Fresnel reflectance (tests/test_physics.py).
ALBEDO_BOUND = 1.02
#: What the manifest's ``first_order.rule`` says.
FIRST_ORDER_RULE = (
    f"rayleigh_parameter = 4 pi n1 sigma_band / {VISIBLE_NM[0]:.0f} nm (normal incidence, shortest visible wavelength); "
    f"within first order (Rayleigh-Rice efficiency within 10 % of RCWA) up to {FIRST_ORDER_LIMIT}; "
    f"albedo_bound_holds: glossy less its scatter loss + diffraction within {ALBEDO_BOUND} of the Fresnel reflectance "
    "at the sampled incidences, azimuths and wavelengths (albedo_over_fresnel, albedo_at), in the units shaded "
    "(rayleigh-rice model; the paper model has no scatter loss)"
)


def rayleigh_parameter(sigma_m: float, n1: float, lam_nm: float = VISIBLE_NM[0], cos_theta: float = 1.0) -> float:
    """``4π n1 σ cos θ / λ``: the phase spread the heights put on light of wavelength λ (σ in metres).

    Examples
    --------
    >>> round(rayleigh_parameter(15e-9 / (2 * 2**0.5), 1.0), 3)  # a 15 nm-deep sinusoid in air at 380 nm
    0.175
    """
    return 4.0 * math.pi * float(n1) * max(float(sigma_m), 0.0) * float(cos_theta) / (float(lam_nm) * 1e-9)


def first_order_check(band_rms_m: float, n1: float, furnace: dict[str, float] | None, model: str) -> dict[str, object]:
    """The manifest's ``first_order`` entry.

    Parameters
    ----------
    band_rms_m
        RMS height of the scan in the pass band (m): what the surface is.
    n1
        Index of the medium.
    furnace
        :func:`white_furnace` of the tables in the units they shade, or
        ``None`` (the ``paper`` model: it has no scatter loss and is not held
        to the bound).
    model
        The diffraction model.

    Returns
    -------
    dict
        ``rayleigh_parameter`` (of ``band_rms_m``), ``limit``, ``within``
        (bool), ``albedo_over_fresnel`` (the furnace's largest ratio, or
        ``None``), ``albedo_bound_holds`` (bool), ``model`` and ``rule`` (text).
    """
    g = rayleigh_parameter(band_rms_m, n1)
    ratio = None if furnace is None else float(furnace["albedo_over_fresnel"])
    return {
        "rayleigh_parameter": g,
        "limit": FIRST_ORDER_LIMIT,
        "within": bool(g <= FIRST_ORDER_LIMIT),
        "albedo_over_fresnel": ratio,
        "albedo_at": None if furnace is None else {"theta_deg": furnace["theta_deg"], "lambda_nm": furnace["lambda_nm"]},
        "albedo_bound_holds": bool(model == "rayleigh-rice" and ratio is not None and ratio <= ALBEDO_BOUND),
        "model": model,
        "rule": FIRST_ORDER_RULE,
    }


def first_order_note(check: dict[str, object], band_rms_m: float | None = None) -> str | None:
    """One line for the user when the tables leave first order or the albedo bound; ``None`` when neither.

    Examples
    --------
    >>> check = first_order_check(21.2e-9, 1.0, {"albedo_over_fresnel": 1.01, "theta_deg": 60.0, "lambda_nm": 380.0},
    ...                           "rayleigh-rice")
    >>> first_order_note(check, 21.2e-9)[:66]
    'outside first order: band RMS 21.2 nm, 4π n1 σ/λ = 0.701 at 380 nm'
    """
    g = float(check["rayleigh_parameter"])  # type: ignore[arg-type]
    holds = bool(check["albedo_bound_holds"])
    rr = check.get("model") == "rayleigh-rice"
    if check["within"] and (holds or not rr):
        return None  # the paper model is never held to the bound (README): no note on every build of it
    lam = f"{VISIBLE_NM[0]:.0f} nm"
    rms = f"band RMS {band_rms_m * 1e9:.1f} nm, " if band_rms_m is not None else ""
    if check["within"]:
        head = f"within first order ({rms}4π n1 σ/λ = {g:.3f} at {lam})"
    else:
        head = (f"outside first order: {rms}4π n1 σ/λ = {g:.3f} at {lam} exceeds {check['limit']} "
                "(there first-order efficiency is more than 10 % above RCWA's)")
    if holds:
        tail = "the albedo bound holds"
    elif not rr:
        tail = "the albedo bound does not hold (the paper model has no scatter loss)"
    else:
        at = check.get("albedo_at") or {}
        tail = (f"the albedo bound does not hold: glossy + diffraction reach {float(check['albedo_over_fresnel']):.3f} "  # type: ignore[arg-type]
                f"of the Fresnel reflectance at {at.get('theta_deg', 0.0):.0f}°, {at.get('lambda_nm', 0.0):.0f} nm "
                f"(the bound is {ALBEDO_BOUND:.2f})")
    return f"{head}; {tail}"


#: Incidences, azimuths (of the structure) and wavelengths the build's white furnace samples.
FURNACE_THETA_DEG = (0.0, 30.0, 45.0, 60.0, 75.0, 85.0, 89.9)
FURNACE_PHI_DEG = (0.0, 90.0)
FURNACE_LAM_NM = (380.0, 450.0, 550.0, 700.0)
#: Largest spectrum side the furnace sums the diffraction over (:func:`_furnace_tables`).
FURNACE_MAX_RESOLUTION = 128
#: Gauss–Hermite nodes per slope axis of the glossy's albedo (a 2-D Gaussian in the half-vector's slopes).
_HERMITE_NODES = 24


def glossy_directional_albedo(tables: "Tables", wi: "NDArray[np.float64]", lam_nm: "NDArray[np.float64]", units: str | None = None) -> "NDArray[np.float64]":
    """∫ glossy · what it keeps · cos θo dωo for light from ``wi``, per wavelength (shape ``(L,)``).

    A Beckmann lobe's ``D(h) cos θh dωh`` is a 2-D Gaussian of variance α²/2
    in the half vector's slopes, so Gauss–Hermite nodes in the slopes
    integrate it (``dωo = 4 (wi·h) dωh``); the integrand is
    :func:`.brdf.specular_per_sr` × :func:`.brdf.specular_loss`, directions
    reflected below the surface count 0.
    """
    import numpy as np

    from . import brdf

    x, w = np.polynomial.hermite.hermgauss(_HERMITE_NODES)  # ∫ e^{−x²} f(x) dx
    alpha = tables.glossy_alpha
    p, q = np.meshgrid(alpha * x, alpha * x, indexing="ij")  # slopes, density e^{−(p²+q²)/α²}/(π α²)
    weight = (w[:, None] * w[None, :] / np.pi).ravel()
    h = np.stack([-p.ravel(), -q.ravel(), np.ones(p.size)], axis=-1)
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    wi = np.asarray(wi, dtype=np.float64).reshape(3)
    wih = h @ wi
    wo = 2.0 * wih[:, None] * h - wi
    up = (wo[:, 2] > 0) & (wih > 0)
    f = brdf.glossy_per_sr(tables, wi, wo[up])
    d_cos = brdf.beckmann_D(h[up, 2], alpha) * h[up, 2]  # D cos θh: the slope density's Jacobian
    jac = f * wo[up, 2] * 4.0 * wih[up] / d_cos
    keep = brdf.specular_loss(brdf.scattered_variance_m2(tables, units), wi, wo[up], lam_nm, tables.n1)
    if tables.model != "rayleigh-rice":
        keep = np.ones_like(keep)
    return (weight[up] * jac) @ keep


def _furnace_tables(tables: "Tables") -> "Tables":
    """``tables`` with the spectrum averaged over k × k blocks to at most :data:`FURNACE_MAX_RESOLUTION` a side.

    The mean keeps the power (``Σ T · texel²``), and the efficiency, a smooth
    angular factor times the power, moves by a fraction of a percent (the block
    centre stands for its texels); a side without a divisor that leaves at
    least 64 texels is kept as it is.
    """
    import dataclasses

    n = tables.resolution
    k = next(k for k in range(1, n + 1) if n % k == 0 and n // k <= FURNACE_MAX_RESOLUTION)
    if k == 1 or n // k < 64:
        return tables
    coarse = tables.spectrum.reshape(n // k, k, n // k, k).mean(axis=(1, 3))
    return dataclasses.replace(tables, spectrum=coarse, alias=None, direct=None)


def white_furnace(tables: "Tables", units: str | None = None) -> dict[str, float]:
    """The largest (glossy less its loss + diffraction) / Fresnel reflectance over the sampled incidences.

    :data:`FURNACE_THETA_DEG` × :data:`FURNACE_PHI_DEG` × :data:`FURNACE_LAM_NM`; the
    diffraction is :func:`.brdf.diffraction_efficiency` (on :func:`_furnace_tables`:
    a 4096² spectrum would cost minutes).  Returns ``albedo_over_fresnel`` and
    where it is largest (``theta_deg``, ``lambda_nm``).
    """
    import numpy as np

    from . import brdf

    tables = _furnace_tables(tables)

    lam = np.asarray(FURNACE_LAM_NM)
    best = {"albedo_over_fresnel": 0.0, "theta_deg": 0.0, "lambda_nm": float(lam[0])}
    for theta in FURNACE_THETA_DEG:
        fres = float(brdf.fresnel_dielectric(math.cos(math.radians(theta)), tables.n1, tables.n2))
        if not fres > 0.0:
            continue
        glossy = glossy_directional_albedo(tables, brdf.direction(theta, 0.0), lam, units)  # rotation-invariant
        for phi in FURNACE_PHI_DEG:
            ratio = (glossy + brdf.diffraction_efficiency(tables, brdf.direction(theta, phi), lam, units)) / fres
            k = int(np.argmax(ratio))
            if ratio[k] > best["albedo_over_fresnel"]:
                best = {"albedo_over_fresnel": float(ratio[k]), "theta_deg": float(theta), "lambda_nm": float(lam[k])}
    return best


def scan_first_order(hf: "HeightField", params: "BuildParams | None" = None) -> dict[str, object]:
    """The check for a scan before any build: ``params``' band (the detected period by default), physical units.

    For ``structcolor info``: tables built on a coarse grid (128², one period
    scale; the band variance does not depend on the grid, the resampling
    keeps power), with ``band_rms_m``, ``band_m`` and ``medium_ior`` added.
    Raises :class:`.UserError` when the band cannot be built (no period,
    band outside the scan).
    """
    from .params import BuildParams
    from .tables import build_tables

    p = (params or BuildParams()).replace(resolution=128, period_scale_max=1.0)
    m = build_tables(hf, p, units="physical").manifest
    return {**m["first_order"], "band_rms_m": m["band"]["band_rms_m"], "band_m": m["band"]["band_m"],
            "medium_ior": p.medium_ior, "units": "physical"}
