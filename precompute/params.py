"""Build parameters of the diffraction tables, validated, with their units in their names.

:class:`BuildParams` holds them (SI); :data:`PARAMS` describes each once
(CLI flag, panel label, unit, default, limits) for every front end;
:data:`EGG_SAC_IN_WATER` is the paper's set-up.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from .errors import UserError
from .filters import FILTER_TYPES
from .limits import LIMITS, check, check_band
from .units import scaled

__all__ = ["BuildParams", "MEDIA", "MODELS", "parse_medium", "VISIBLE_NM", "PERIOD_STD_FRACTION",
           "default_period_std_m", "Param", "PARAMS", "cli_options", "EGG_SAC_IN_WATER"]

#: Refractive indices of the named surrounding media.
MEDIA: dict[str, float] = {"air": 1.0, "water": 1.33}
#: The visible range integrated over (nm), CIE 1931 tables at 1 nm.
VISIBLE_NM: tuple[float, float] = (380.0, 780.0)
#: Diffraction models (precompute/brdf.py): small-perturbation Rayleigh–Rice (default), the paper's Kirchhoff/Stam.
MODELS: tuple[str, ...] = ("rayleigh-rice", "paper")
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
        Incoherent-scattering blur (the paper's ``G * D_m``) as an angular
        width: σ of a Gaussian in the projected disk of directions, the same for
        every wavelength (σ_f = n1 σ / λ in frequency), normalised over the
        propagating directions (:mod:`.hemisphere_blur`); ``None`` = the glossy
        α; 0 = off.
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
    medium_ior: float = MEDIA["air"]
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


    def to_json(self) -> dict[str, object]:
        """Plain dict for the manifest (``inf`` written as ``null``)."""
        out = dataclasses.asdict(self)
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}

    def replace(self, **changes: object) -> "BuildParams":
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)


# ----------------------------------------------------------------------------------- described once
@dataclass(frozen=True)
class Param:
    """One table-shaping parameter as every front end shows it.

    The command line (``structcolor build``, ``render``, ``demo``), the
    add-on's settings and panel, its presets and the rebuild line of a table
    folder all read this one description; the valid range is
    :data:`~.limits.LIMITS` under the same :attr:`field`, the default the
    :class:`BuildParams` field's own.

    Attributes
    ----------
    field
        The :class:`BuildParams` field (SI units, as the manifest records it).
    flag
        The command-line option (``None``: the CLI does not take it).
    prop
        The add-on setting holding it, in :attr:`unit` (``None``: not in the panel).
    label, description
        The panel's label and tooltip; the CLI's help is built from them.
    unit, scale
        The unit the panel shows, and SI per that unit (``nm``: 1e-9).
    choices
        The values of a choice parameter.
    off
        The SI value meaning "off" (the coherence window: ``inf``), shown as 0 in
        the panel and as ``off`` on the command line.
    """

    field: str
    flag: str | None
    prop: str | None
    label: str
    description: str
    unit: str = ""
    scale: float = 1.0
    choices: tuple[str, ...] = ()
    off: float | None = None

    @property
    def default(self) -> object:
        """The :class:`BuildParams` default (SI; ``None`` for μ and σ: detected)."""
        return _FIELDS[self.field].default

    @property
    def limits(self):
        """The valid range (:class:`~.limits.Range`, SI), or ``None`` for a choice or flag."""
        return LIMITS.get(self.field)

    def to_panel(self, value_si: float) -> float:
        """The value in the panel's unit (``off`` → 0)."""
        if self.off is not None and value_si == self.off:
            return 0.0
        return scaled(value_si, self.scale, divide=True)

    def to_si(self, value_panel: float) -> float:
        """The panel's value in SI (0 → ``off`` where the parameter has one)."""
        if self.off is not None and value_panel <= 0:
            return self.off
        return scaled(value_panel, self.scale)  # 230 nm is 230e-9, as typed on the command line

    def cli_text(self, value_si: object) -> str:
        """The command-line spelling of ``value_si`` (``230nm``, ``off``, ``ideal``)."""
        if value_si is None or (self.off is not None and value_si == self.off):
            return "off"
        if self.choices or isinstance(value_si, str):
            return str(value_si)
        if isinstance(value_si, bool) or (isinstance(value_si, int) and not self.unit.endswith("m")):
            return str(value_si)
        unit = self.unit.replace("µ", "u") if self.unit in ("nm", "µm") else ""
        return f"{float(value_si) / (self.scale if unit else 1.0):.6g}{unit}"

    def help(self) -> str:
        """The CLI's help line: the description, the default and the valid range."""
        d = self.default
        shown = {"period_mean_m": "detected", "period_std_m": f"{PERIOD_STD_FRACTION * 100:g}%% of μ"}.get(
            self.field, self.cli_text(d))
        valid = f"; {self.limits.text()}" if self.limits is not None and not self.choices else ""
        return f"{self.description.replace('%', '%%')} (default {shown}{valid})"


_FIELDS = {f.name: f for f in dataclasses.fields(BuildParams)}

#: Every table-shaping parameter a user sets, by :class:`BuildParams` field.
PARAMS: dict[str, Param] = {p.field: p for p in (
    Param("period_mean_m", "--period-mean", "period_mean_nm", "Period μ (nm)",
          "Typical spacing of the structure μ: the colour comes from this period", "nm", 1e-9),
    Param("period_std_m", "--period-std", "period_std_nm", "Spread σ (nm)",
          "How much the spacing varies σ (below μ): keeps periods from μ−σ to μ+σ; wider = broader, paler colours",
          "nm", 1e-9),
    Param("filter", "--filter", "filter", "Filter", "Shape of the band-pass filter", choices=FILTER_TYPES),
    Param("layers_sigma_per_um", "--layers-sigma", "layers_sigma_per_um", "Layer Softening (per µm)",
          "Softens the colour bands as stacked, slightly different layers do (the paper: 0.41 per µm); "
          "0 = one sharp layer", "cycles/µm"),
    Param("coherence_fwhm_m", "--coherence-fwhm", "coherence_um", "Coherence Length (µm)",
          "Patch of surface that scatters together (sunlight ≈ 65 µm): smaller = smoother, less sparkly colour; "
          "off = the whole scan", "µm", 1e-6, off=math.inf),
    Param("medium_ior", "--medium", None, "Medium IOR",
          "Refractive index n₁ of what surrounds the surface: air, water or a number"),
    Param("material_ior", "--material-ior", "material_ior", "Surface IOR",
          "Refractive index n₂ of the surface material, chitin ≈ 1.56"),
    Param("resolution", "--resolution", "resolution", "Table Resolution",
          "Texels per side of the colour tables: higher = finer colour detail, slower to build, more disk", "texels"),
    Param("glossy_exponent", None, "glossy_exponent", "Highlight Sharpness",
          "How sharp the highlight and the colour bands are (the paper's Blinn–Phong 500): lower = broader, "
          "softer highlight"),
    Param("units", "--units", "units", "Brightness",
          "PSD scale: relative (the paper's normalisation, its peak at the highlight's level) or physical "
          "(the scan's measured heights)", choices=("relative", "physical")),
    Param("model", "--model", "model", "Model",
          "Diffraction model: rayleigh-rice (small-perturbation, exact Fresnel) or paper (Kirchhoff/Stam, Schlick)",
          choices=MODELS),
    Param("period_scale_max", "--period-scale-max", None, "Period Scale Max",
          "Largest Period Scale c the tables serve in full (1..4; the direct table covers |s| ≤ 2c)"),
)}


def cli_options(params: dict[str, object], explicit: bool = False) -> list[str]:
    """``structcolor build`` options that rebuild the tables of ``params`` (a manifest's ``params``).

    Only values that differ from the defaults are spelled out, unless
    ``explicit`` (a rebuild line that must not depend on a later version's
    defaults); μ and σ always are when known (a detected period is then pinned
    to what was detected).
    """
    out: list[str] = []
    for field, p in PARAMS.items():
        if p.flag is None or field not in params:
            continue
        v = params[field]
        if v is None and p.off is not None:
            v = p.off  # the manifest writes inf as null
        if v is None or (not explicit and v == p.default and field not in ("period_mean_m", "period_std_m")):
            continue
        out += [p.flag, p.cli_text(v)]
    if params.get("remove_lines"):
        out.append("--remove-lines")
    if params.get("level") is False:
        out.append("--no-level")
    return out


#: The paper's set-up (Dhillon 2021): an egg sac under water, μ 230 nm, σ 72 nm, ideal band-pass,
#: layer blur 0.41 per µm, sunlight's 65 µm coherence, chitin n₂ 1.56, Blinn–Phong 500.  The default of
#: ``structcolor render`` and ``demo`` without a scan, and the add-on's "Egg Sac" presets.
EGG_SAC_IN_WATER = BuildParams(
    period_mean_m=230e-9,
    period_std_m=72e-9,
    filter="ideal",
    layers_sigma_per_um=0.41,
    coherence_fwhm_m=65e-6,
    medium_ior=MEDIA["water"],
    material_ior=1.56,
    glossy_exponent=500.0,
)
