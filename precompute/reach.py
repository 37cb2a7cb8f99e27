"""Which visible wavelengths a scan can diffract in a medium (the manifest's ``medium`` entry) and the line a user reads."""

from __future__ import annotations

import math

import numpy as np

from .colour_tables import rgb_weights, wavelengths_nm
from .errors import UserError
from .params import VISIBLE_NM
from .spectrum import SpectrumResult, table_axis
from .validate import is_finite_number

__all__ = ["visible_reach", "retro_reach_visible", "reach_at_scale", "reach_over_scales", "reach_summary", "REACH_POWER_FRACTION", "VISIBLE_WEIGHT_FRACTION"]

#: Fraction of the band's power allowed to lie below the reach radius: window
#: leakage and blur tails carry a little power to every frequency, and a
#: part in a thousand of it is no visible colour.
REACH_POWER_FRACTION = 1e-3
#: Share of a channel's spectral weight the reachable wavelengths must carry.
VISIBLE_WEIGHT_FRACTION = 1e-3


def visible_reach(spec: SpectrumResult, n1: float) -> dict[str, object]:
    """Which visible wavelengths can diffract into the hemisphere (|s| ≤ 2) for some wi.

    The first order of frequency |f| reaches the hemisphere for λ ≤ 2 n1/|f|
    (grazing in, grazing out); the highest such λ comes from the lowest
    frequency that carries power, taken as the radius below which only
    :data:`REACH_POWER_FRACTION` of the power lies (the structure's own
    spectrum: the scattering blur is a spread in direction about each order,
    :mod:`.hemisphere_blur`, and reaches no further).
    """
    power = spec.psd_m4
    total = float(power.sum())
    if not total > 0:
        return {"diffraction_visible": False, "reachable_nm": None, "f_min_power_per_m": None}
    c = table_axis(spec.resolution, spec.f_max_per_m)
    fr = np.hypot(c[:, None], c[None, :]).ravel()
    order = np.argsort(fr)
    cum = np.cumsum(power.ravel()[order])
    k = int(np.searchsorted(cum, REACH_POWER_FRACTION * total, side="right"))
    f_min = float(fr[order][min(k, fr.size - 1)])
    # Visible means colour one can see: the reachable part of the spectrum must
    # carry at least VISIBLE_WEIGHT_FRACTION of some channel's weight (a line
    # reaching 383 nm, where the CMFs are ~0, is not visible diffraction).
    return _reach_from_f_min(f_min, n1)


def retro_reach_visible(f_min: float | None, n1: float, theta_max_deg: float) -> bool:
    """Whether retro-reflection (light at the viewer) within ``theta_max_deg`` of the normal diffracts visible colour.

    Retro-reflection probes ``|f| = 2 n1 sin θ / λ`` (grating equation,
    ``s = 2 ω_xy``), so the lowest powered frequency ``f_min``
    (:func:`visible_reach`'s) reaches only ``λ ≤ 2 n1 sin θ_max / f_min``;
    visible by the same weight share as :func:`visible_reach`.  A 190 nm band
    in air within 60°: λ ≤ 362 nm, none.
    """
    if f_min is None or not f_min > 0:
        return False
    s_max = 2.0 * math.sin(math.radians(float(theta_max_deg)))
    return bool(_reach_from_f_min(float(f_min), n1, s_max)["diffraction_visible"])


def _reach_from_f_min(f_min: float, n1: float, s_max: float = 2.0) -> dict[str, object]:
    """The ``medium`` entry for a lowest powered frequency ``f_min`` (:func:`visible_reach`).

    ``s_max``: the largest ``|s| = |(ωi + ωo)_xy|`` considered (2: grazing in, grazing out).
    """
    lam_max_nm = n1 * s_max / max(f_min, 1e-300) * 1e9
    w = rgb_weights()
    lam = wavelengths_nm(1.0)
    reach_weight = w[lam <= lam_max_nm].sum(axis=0) / w.sum(axis=0)
    visible = bool(np.max(reach_weight) >= VISIBLE_WEIGHT_FRACTION)
    return {
        "diffraction_visible": visible,
        "reachable_nm": [VISIBLE_NM[0], float(min(lam_max_nm, VISIBLE_NM[1]))] if visible else None,
        "f_min_power_per_m": f_min,
    }


def reach_at_scale(medium: dict[str, object], n1: float, period_scale: float) -> dict[str, object]:
    """The manifest's ``medium`` entry for the structure scaled by ``period_scale`` c.

    A lateral scale c moves every frequency f to f/c (``PSD_c(f) = c² PSD(c f)``),
    so the lowest powered frequency becomes ``f_min / c`` and the longest
    wavelength that reaches the hemisphere ``c · 2 n1 / f_min``: periods scaled
    up diffract longer wavelengths.  A scan without power stays without.
    """
    from .brdf import check_period_scale

    c = check_period_scale(period_scale)
    f_min = medium.get("f_min_power_per_m")
    if not is_finite_number(f_min) or f_min <= 0:  # no power (None), or an entry that is not a frequency
        return dict(medium)
    return _reach_from_f_min(float(f_min) / c, n1)


def reach_over_scales(medium: dict[str, object], n1: float, period_scale_range: tuple[float, float]) -> dict[str, object]:
    """The ``medium`` entry for any scale in ``[lo, hi]``: the largest scale reaches the longest λ.

    For a Period Scale socket driven by a texture whose values lie in the
    range: diffraction is visible somewhere when it is at ``hi``.
    """
    lo, hi = (float(v) for v in period_scale_range)
    if not lo <= hi:
        raise UserError(f"period_scale_range: low {lo:g} is above high {hi:g}")
    return reach_at_scale(medium, n1, hi)


def reach_summary(medium: dict[str, object], n1: float, blue_nm: float = 450.0) -> str | None:
    """One line on what the medium limits, for a user; ``None`` when every visible λ can diffract.

    Parameters
    ----------
    medium
        The manifest's ``"medium"`` entry (:func:`visible_reach`).
    n1
        Refractive index of the medium.
    blue_nm
        Wavelength whose least incidence angle is quoted.

    Notes
    -----
    The first order leaves the frequency |f| at sin θo = sin θi − λ|f|/n1, so
    it exists only for sin θi ≥ λ|f|/n1 − 1: fine structure needs oblique light.
    """
    if medium.get("f_min_power_per_m") is None:
        return "No visible diffraction: the scan has no power in the band"
    if not medium.get("diffraction_visible"):
        return "No visible diffraction in this medium: the structure is too fine for visible light here"
    lam_max = float(medium["reachable_nm"][1])
    if lam_max >= VISIBLE_NM[1]:
        return None
    f_min = float(medium["f_min_power_per_m"])

    def sin_min(lam_nm: float) -> float:
        return lam_nm * 1e-9 * f_min / n1 - 1.0

    # Quote the given blue, or violet (400 nm) when even that blue cannot diffract.
    lam_q = blue_nm if sin_min(blue_nm) < 1.0 else 400.0
    sq = sin_min(lam_q)
    if sq <= 0.0:
        where = ""
    elif sq < 1.0:
        where = f"; {lam_q:.0f} nm needs light over {math.degrees(math.asin(sq)):.0f}° from the normal"
    else:
        where = "; only at grazing light"
    return f"Only λ ≤ {lam_max:.0f} nm diffract in this medium{where}"
