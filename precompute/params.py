"""Build parameters of the diffraction tables, validated, with their units in their names."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from .errors import UserError
from .filters import FILTER_TYPES
from .limits import LIMITS, check, check_band

__all__ = ["BuildParams", "MEDIA", "MODELS", "parse_medium", "VISIBLE_NM", "SCATTER_BLUR_REF_NM", "PERIOD_STD_FRACTION",
           "default_period_std_m"]

#: Refractive indices of the named surrounding media.
MEDIA: dict[str, float] = {"air": 1.0, "water": 1.33}
#: The visible range integrated over (nm), CIE 1931 tables at 1 nm.
VISIBLE_NM: tuple[float, float] = (380.0, 780.0)
#: Diffraction models (precompute/brdf.py): small-perturbation Rayleigh–Rice (default), the paper's Kirchhoff/Stam.
MODELS: tuple[str, ...] = ("rayleigh-rice", "paper")
#: Wavelength at which the scattering blur's angular width is converted to frequency (mid-visible).
SCATTER_BLUR_REF_NM = 550.0
#: The band's spread σ when only the period mean μ is known (detected, or given alone): σ = 0.3 μ
#: (the paper's egg sac has 72 nm over 230 nm, 0.31).
PERIOD_STD_FRACTION = 0.3


def default_period_std_m(period_mean_m: float) -> float:
    """σ of the band when only μ is known: :data:`PERIOD_STD_FRACTION` of ``period_mean_m``."""
    return PERIOD_STD_FRACTION * float(period_mean_m)


def parse_medium(text: str | float) -> float:
    """``"air"``, ``"water"`` or a refractive index like ``"1.33"``."""
    if isinstance(text, (int, float)):
        n = float(text)
    else:
        key = str(text).strip().lower()
        if key in MEDIA:
            return MEDIA[key]
        try:
            n = float(key)
        except ValueError:
            raise UserError(f"medium: '{text}' is not air, water or a refractive index") from None
    return check("medium_ior", n, "medium")


@dataclass(frozen=True)
class BuildParams:
    """Everything that shapes the tables (the cache key, with the scan hash).

    Attributes
    ----------
    period_mean_m, period_std_m
        Band-pass centre μ and spread σ (pass band ``1/(μ+σ) ≤ |f| ≤ 1/(μ−σ)``);
        ``None`` mean: detected from the scan.
    filter
        ``ideal`` | ``gaussian`` | ``butterworth``.
    layers_sigma_per_um
        Multi-layer blur σ_m of the power spectrum, cycles/µm (0 = off).
    coherence_fwhm_m
        Coherence window FWHM (sunlight ≈ 65 µm; ``inf`` = off).
    medium_ior, material_ior
        n1 (surrounding medium) and n2 (the surface).
    resolution
        Texels per side of the spectrum and alias tables.
    level, remove_lines
        Plane levelling and scan-line median removal before the FFT.
    reference_rms_m
        Fallback of the relative units when no diffraction reaches a
        retro-reflection geometry (θ ≤ 60°): the band-passed heights scaled to
        this RMS.  Otherwise relative units follow the paper's rule
        (``tables.relative_scale_m4``: the diffraction peak equals the planar
        reflectance peak).
    direct_resolution
        Texels per side of the direct-light table L(s) over |s| ≤ 2.
    units
        ``relative`` | ``physical``: the normalisation the direct-light table
        is written in (both scales are always in the manifest).
    glossy_exponent
        The paper's Blinn–Phong exponent; sets the glossy roughness α and, by
        default, the incoherent-scattering blur.
    scatter_blur
        Incoherent-scattering blur of the spectrum (the paper's ``G * D_m``) as
        an angular width: σ in s = (ωi + ωo)_xy at :data:`SCATTER_BLUR_REF_NM`,
        applied once in frequency space (σ_f = n1 σ / λ_ref); ``None`` = the
        glossy α; 0 = off.
    model
        Diffraction model the tables are shaded with: ``rayleigh-rice``
        (default) or ``paper`` (Kirchhoff/Stam factor, Schlick Fresnel).
    period_scale_max
        Largest period scale c (the shader's Period Scale input) the tables
        serve in full: a structure scaled by c probes the spectrum at c f and
        the direct table at c s, so the spectrum keeps frequencies up to
        c_max times the visible reach and the direct table covers
        ``|s| ≤ 2 c_max`` (scales ≤ 1 need nothing extra).  1..4; 2 matches the
        socket's soft range 0.5–2.
    """

    period_mean_m: float | None = None
    period_std_m: float | None = None
    filter: str = "ideal"
    layers_sigma_per_um: float = 0.41
    coherence_fwhm_m: float = 65e-6
    medium_ior: float = 1.33
    material_ior: float = 1.56
    resolution: int = 512
    level: bool = True
    remove_lines: bool = False
    reference_rms_m: float = 10e-9
    direct_resolution: int = 256
    units: str = "relative"
    glossy_exponent: float = 500.0
    scatter_blur: float | None = None
    model: str = "rayleigh-rice"
    period_scale_max: float = 2.0

    def __post_init__(self) -> None:
        if self.filter not in FILTER_TYPES:
            raise UserError(f"filter: '{self.filter}' is not one of {', '.join(FILTER_TYPES)}")
        if self.period_mean_m is not None:
            check("period_mean_m", self.period_mean_m)
        if self.period_std_m is not None:
            check("period_std_m", self.period_std_m)
        if self.period_mean_m is not None and self.period_std_m is not None:
            check_band(self.period_mean_m, self.period_std_m)
        check("layers_sigma_per_um", self.layers_sigma_per_um)
        check("coherence_fwhm_m", self.coherence_fwhm_m)
        check("medium_ior", self.medium_ior, "medium")
        check("material_ior", self.material_ior)
        for key in ("resolution", "direct_resolution"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
                raise UserError(f"{LIMITS[key].name}: {value!r} is not a whole number of texels")
            check(key, value)
        if self.units not in ("relative", "physical"):
            raise UserError(f"units: '{self.units}' is not relative or physical")
        check("glossy_exponent", self.glossy_exponent)
        check("reference_rms_m", self.reference_rms_m)
        if self.scatter_blur is not None:
            check("scatter_blur", self.scatter_blur)
        if self.model not in MODELS:
            raise UserError(f"model: '{self.model}' is not one of {', '.join(MODELS)}")
        if not (math.isfinite(self.period_scale_max) and 1.0 <= self.period_scale_max <= 4.0):
            raise UserError(f"period-scale-max: must be in [1, 4], got {self.period_scale_max}")

    @property
    def scatter_blur_s(self) -> float:
        """σ of the incoherent-scattering blur in s units: ``scatter_blur``, or the glossy Beckmann α."""
        if self.scatter_blur is not None:
            return float(self.scatter_blur)
        return math.sqrt(2.0 / (self.glossy_exponent + 2.0))

    @property
    def scatter_blur_per_m(self) -> float:
        """The same blur in frequency space (cycles/m): ``σ_f = n1 σ_s / λ_ref`` (s = −λ f / n1)."""
        return self.medium_ior * self.scatter_blur_s / (SCATTER_BLUR_REF_NM * 1e-9)

    def to_json(self) -> dict[str, object]:
        """Plain dict for the manifest (``inf`` written as ``null``)."""
        out = dataclasses.asdict(self)
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}

    def replace(self, **changes: object) -> "BuildParams":
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)
