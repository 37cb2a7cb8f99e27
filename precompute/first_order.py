"""Is the scan shallow enough for first-order theory?  One check, written into every manifest.

Both diffraction models are first order in the heights: the efficiency grows
as σ² while the true one (RCWA) saturates and spills into higher orders.
What decides how far off it is is the Rayleigh parameter of the band RMS,
``4π n1 σ / λ``: over 231 sinusoidal gratings (air and water over n = 1.56,
T 190–600 nm, depth 10–100 nm, θi 0–75°, λ 400–700 nm) every case with a
value up to 0.443 is within 10 % of RCWA, the first beyond it is at 0.444,
and past 0.6 the median is 1.35× (``bench/first_order.py validity``; the
table is in bench/README.md).  With the cosine of the incidence angle in it
the cases scatter more (10 % is left from 0.17 at 75°), so the check uses the
angle that maximises it, normal incidence, and the shortest visible λ: a
build is *within first order* when ``4π n1 σ_band / 380 nm ≤``
:data:`FIRST_ORDER_LIMIT`.

The albedo bound (glossy + diffraction ≤ the Fresnel reflectance, + 2 %)
rests on the glossy's scatter loss ``1 − (4π n1 σ cos θ/λ)²``
(:func:`.brdf.specular_loss`): it holds while that loss has not reached 1 at
380 nm and normal incidence for the spectrum's RMS in the units shaded
(relative units are capped there: :func:`.direct_table.relative_energy_cap_m4`),
and only in the ``rayleigh-rice`` model (``paper`` has no loss term).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from .params import VISIBLE_NM

if TYPE_CHECKING:
    from .heightfield import HeightField
    from .params import BuildParams

__all__ = ["FIRST_ORDER_LIMIT", "FIRST_ORDER_RULE", "rayleigh_parameter", "first_order_check", "first_order_note", "scan_first_order"]

#: Largest ``4π n1 σ_band / λ`` at which first-order (Rayleigh–Rice) efficiency stays within 10 % of RCWA
#: (measured: ``bench/first_order.py validity``).
FIRST_ORDER_LIMIT = 0.44
#: What the manifest's ``first_order.rule`` says.
FIRST_ORDER_RULE = (
    f"rayleigh_parameter = 4 pi n1 sigma_band / {VISIBLE_NM[0]:.0f} nm (normal incidence, shortest visible wavelength); "
    f"within first order (Rayleigh-Rice efficiency within 10 % of RCWA) up to {FIRST_ORDER_LIMIT}; "
    "albedo_bound_holds: the glossy's scatter loss stays below 1 there in the units shaded (rayleigh-rice model)"
)


def rayleigh_parameter(sigma_m: float, n1: float, lam_nm: float = VISIBLE_NM[0], cos_theta: float = 1.0) -> float:
    """``4π n1 σ cos θ / λ``: the phase spread the heights put on light of wavelength λ (σ in metres).

    Examples
    --------
    >>> round(rayleigh_parameter(15e-9 / (2 * 2**0.5), 1.0), 3)  # a 15 nm-deep sinusoid in air at 380 nm
    0.175
    """
    return 4.0 * math.pi * float(n1) * max(float(sigma_m), 0.0) * float(cos_theta) / (float(lam_nm) * 1e-9)


def first_order_check(band_rms_m: float, n1: float, shaded_rms_m: float, model: str) -> dict[str, object]:
    """The manifest's ``first_order`` entry.

    Parameters
    ----------
    band_rms_m
        RMS height of the scan in the pass band (m): what the surface is.
    n1
        Index of the medium.
    shaded_rms_m
        RMS height of the spectrum in the units the tables shade (m): what
        the glossy's scatter loss is computed from (relative units rescale it).
    model
        The diffraction model (only ``rayleigh-rice`` has the scatter loss).

    Returns
    -------
    dict
        ``rayleigh_parameter`` (of ``band_rms_m``), ``limit``, ``within``
        (bool), ``shaded_rayleigh_parameter`` (of ``shaded_rms_m``),
        ``albedo_bound_holds`` (bool), ``model`` and ``rule`` (text).
    """
    g = rayleigh_parameter(band_rms_m, n1)
    shaded = rayleigh_parameter(shaded_rms_m, n1)
    return {
        "rayleigh_parameter": g,
        "limit": FIRST_ORDER_LIMIT,
        "within": bool(g <= FIRST_ORDER_LIMIT),
        "shaded_rayleigh_parameter": shaded,
        # the relative units' energy cap puts the shaded parameter at 1 up to rounding
        "albedo_bound_holds": bool(model == "rayleigh-rice" and shaded <= 1.0 + 1e-9),
        "model": model,
        "rule": FIRST_ORDER_RULE,
    }


def first_order_note(check: dict[str, object], band_rms_m: float | None = None) -> str | None:
    """One line for the user when the tables leave first order or the albedo bound; ``None`` when neither.

    Examples
    --------
    >>> first_order_note(first_order_check(21.2e-9, 1.0, 21.2e-9, "rayleigh-rice"), 21.2e-9)[:58]
    'outside first order: band RMS 21.2 nm, 4π n1 σ/λ = 0.70 at'
    """
    g = float(check["rayleigh_parameter"])  # type: ignore[arg-type]
    holds = bool(check["albedo_bound_holds"])
    if check["within"] and (holds or check.get("model") != "rayleigh-rice"):
        return None  # the paper model is never held to the bound (README): no note on every build of it
    lam = f"{VISIBLE_NM[0]:.0f} nm"
    rms = f"band RMS {band_rms_m * 1e9:.1f} nm, " if band_rms_m is not None else ""
    if check["within"]:
        head = f"within first order ({rms}4π n1 σ/λ = {g:.2f} at {lam})"
    else:
        head = (f"outside first order: {rms}4π n1 σ/λ = {g:.2f} at {lam} exceeds {check['limit']} "
                "(there first-order efficiency is more than 10 % above RCWA's)")
    if holds:
        tail = "the albedo bound holds"
    elif check.get("model") != "rayleigh-rice":
        tail = "the albedo bound does not hold (the paper model has no scatter loss)"
    else:
        tail = (f"the albedo bound does not hold (the glossy's scatter loss saturates at {lam}: "
                f"4π n1 σ/λ = {float(check['shaded_rayleigh_parameter']):.2f} in the units shaded; "  # type: ignore[arg-type]
                "glossy + diffraction may exceed the Fresnel reflectance)")
    return f"{head}; {tail}"


def scan_first_order(hf: "HeightField", params: "BuildParams | None" = None, period_mean_m: float | None = None) -> dict[str, object]:
    """The check for a scan before any build: its band RMS in ``params``' band (the detected period by default).

    For ``structcolor info``: the spectrum is computed on a coarse table grid
    (the band variance does not depend on it: the resampling keeps power),
    physical units (the heights as measured).  Raises :class:`.UserError`
    when the band cannot be built (no period, band outside the scan).
    """
    from .errors import UserError
    from .params import BuildParams, default_period_std_m
    from .limits import check_band
    from .spectrum import compute_spectrum

    p = (params or BuildParams()).replace(resolution=64, period_scale_max=1.0)
    mu = p.period_mean_m if p.period_mean_m is not None else period_mean_m
    if mu is None or not math.isfinite(mu):
        raise UserError(f"{hf.source or hf.format}: no period to judge the band by")
    sigma = p.period_std_m if p.period_std_m is not None else default_period_std_m(mu)
    check_band(mu, sigma, ("period-mean", "period-std"))
    spec = compute_spectrum(hf, p, mu, sigma)
    rms = math.sqrt(max(spec.band_variance_m2, 0.0))
    return {**first_order_check(rms, p.medium_ior, rms, p.model), "band_rms_m": rms, "band_m": [1.0 / spec.band_per_m[1], 1.0 / spec.band_per_m[0]],
            "medium_ior": p.medium_ior, "units": "physical"}
