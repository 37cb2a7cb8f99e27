"""What a table folder holds: layout, format number, units, and :class:`Tables`, the tables in memory.

A table folder holds::

    manifest.json     inputs, scan hash, every parameter, units, grid, constants,
                      each file's size and SHA-256 ("integrity")
    spectrum.exr      Y: power spectrum T(f) in band-mean units (mean 1 over μ±σ)
    alias.exr         RGB: (keep threshold, texel index, alias texel index) per bucket,
                      buckets in a fixed shuffled order (alias.alias_buckets)
    rgb_weights.exr   RGB: spectral weights per nm, 380-780 nm, 401 x 1
    direct.exr        RGB: L(s), the spectral integral of the direct-light path over |s| ≤ 2

Grid (spectrum and alias): ``N x N`` texels covering ``|f_x|, |f_y| ≤ f_max``;
texel ``(row i, col j)`` is centred at ``f = (−f_max + (j+½)Δf, −f_max + (i+½)Δf)``,
so texture coordinates are ``s = (f_x + f_max)/(2 f_max)``,
``t = (f_y + f_max)/(2 f_max)`` (OSL: array row 0 is t = 0).  Flat texel index
``k = i N + j``.

PSD in m⁴ = ``T · psd_scale_m4[units]``: ``physical`` is the scan as measured,
``relative`` follows the paper's normalisation (:func:`relative_scale_m4`):
the brightest diffraction colour just saturates the planar reflectance, i.e.
at its peak (retro-reflection, θ ≤ 60°, brightest channel) the diffraction
BRDF equals the specular peak of the flat surface (light and view along the
normal).  Energy wins over that rule (:func:`.direct_table.relative_energy_cap_m4`):
the scale is capped where the glossy's total integrated scatter reaches 1
(normal incidence, 380 nm), which keeps glossy + diffraction within the
Fresnel reflectance; on every scan measured the cap applies (bench/relative_cap.py).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .brdf import DEFAULT_MODEL, blinn_phong_to_beckmann, check_model, r0_from_ior
from .errors import UserError
from .params import BuildParams
from .spectrum import table_axis

__all__ = ["Tables", "UNITS", "TABLES_FORMAT", "LOBE_ALPHA", "DEFAULT_GLOSSY_EXPONENT", "Progress"]

UNITS = ("relative", "physical")
#: Bumped when the folder layout or a formula behind a table changes (invalidates caches).
#: 5: the manifest records each file's size and SHA-256 ("integrity", issue 19; 3 and 4 are
#: taken by issues 12 and 14); 6: 5 plus issue 14's relative-units rule; 7: 6 plus issue 12's
#: diffraction model, scattering blur in frequency space, area-weighted resampling, unblurred L(s);
#: 8: relative units capped by energy (direct_table.relative_energy_cap_m4, issue 12's furnace);
#: 9: the paper model's L(s) carries its own λ⁻² weight (brdf.spectral_prefactor), not λ⁻⁴;
#: 10: relative units fall back to band-RMS units where retro-reflection within 60° reaches no visible
#: colour by the grating equation (reach.retro_reach_visible; the paper model's 190 nm band in air);
#: 11: alias.exr in shuffled buckets (threshold, texel, alias texel), read consecutively by the
#: lobes (alias.alias_buckets; issue 12's lobe cost); 12: the scattering blur on the hemisphere
#: (hemisphere_blur): the spectrum unblurred, direct.exr a stack of blur levels; 13: the layer blur
#: keeps the band's power (spectrum._layer_blur, band.layer_blur_kept) and the manifest's first_order
#: check (first_order.py).
TABLES_FORMAT = 13
#: Glossy exponent of the paper's renders (Blinn–Phong).
DEFAULT_GLOSSY_EXPONENT = BuildParams.glossy_exponent
#: Roughness of each diffraction lobe (Beckmann, brdf.LOBE_DISTRIBUTION): near-delta, because each lobe's
#: direction is already drawn from the scattering blur's kernel (hemisphere_blur); a wider lobe would blur a
#: second time, anisotropically (its footprint shrinks with the angles), where the direct table cannot follow.
LOBE_ALPHA = 0.01

Progress = Callable[[float, str], None]


@dataclass
class Tables:
    """Diffraction tables in memory (what a table folder holds).

    Attributes
    ----------
    spectrum
        ``(N, N)`` float64, T(f) ≥ 0, mean 1 over the pass band (0 if no power).
    f_max_per_m
        Half extent of the frequency grid (cycles/m).
    psd_scale_m4
        ``{"relative": ..., "physical": ...}``: m⁴ per unit of T.
    n1, n2
        Medium and material indices.
    manifest
        Everything else, JSON-ready.
    """

    spectrum: NDArray[np.float64]
    f_max_per_m: float
    psd_scale_m4: dict[str, float]
    n1: float
    n2: float
    units: str = "relative"
    glossy_exponent: float = DEFAULT_GLOSSY_EXPONENT
    manifest: dict = field(default_factory=dict)
    model: str = DEFAULT_MODEL
    alias: NDArray[np.float32] | None = None
    direct: NDArray[np.float32] | None = None
    #: Spectra blurred per wavelength (brdf.blurred_psd_m4), by blur width in texels.
    blur_cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def resolution(self) -> int:
        return int(self.spectrum.shape[0])

    @property
    def texel_per_m(self) -> float:
        return 2.0 * self.f_max_per_m / self.resolution

    @property
    def r0(self) -> float:
        return r0_from_ior(self.n1, self.n2)

    @property
    def glossy_alpha(self) -> float:
        return blinn_phong_to_beckmann(self.glossy_exponent)

    @property
    def direct_s_max(self) -> float:
        """Half extent of the direct table's s grid: 2 (the hemisphere) times the largest period scale it serves."""
        return float(self.manifest.get("direct", {}).get("s_max", 2.0))

    @property
    def blur_alpha(self) -> float:
        """σ of the incoherent-scattering blur in the projected disk (:mod:`.hemisphere_blur`; 0: none)."""
        return float(self.manifest.get("shading", {}).get("scatter_blur_s", 0.0))

    @property
    def direct_levels(self) -> list[float]:
        """Period scales of the direct table's blur levels (stacked along its rows)."""
        return [float(c) for c in self.manifest.get("direct", {}).get("blur_levels", [1.0])]

    def direct_level(self, k: int) -> NDArray[np.float32]:
        """Level k of the direct table, ``(n, n, 3)``."""
        n = self.direct.shape[1]
        return self.direct[k * n:(k + 1) * n]

    @property
    def lobe_alpha(self) -> float:
        """Roughness of the diffraction lobes (near-delta, :data:`LOBE_ALPHA`)."""
        return float(self.manifest.get("shading", {}).get("lobe_alpha", LOBE_ALPHA))

    def without_blur(self) -> "Tables":
        """The same tables read with the scattering blur off: the spectrum's own BRDF (brdf.diffraction_per_sr at α = 0).

        For the reference functions that read the spectrum (the shader's spectral-sum mode has no blur);
        the direct table keeps its blur levels.
        """
        import copy
        import dataclasses

        manifest = copy.deepcopy(self.manifest)
        manifest.setdefault("shading", {})["scatter_blur_s"] = 0.0
        return dataclasses.replace(self, manifest=manifest, blur_cache={})

    def with_model(self, model: str | None) -> "Tables":
        """The same tables shaded with another diffraction model (``None``: unchanged)."""
        if model is None or model == self.model:
            return self
        import dataclasses

        return dataclasses.replace(self, model=check_model(model))

    def _scale(self, units: str | None) -> float:
        u = units or self.units
        if u not in UNITS:
            raise UserError(f"units: '{u}' is not one of {', '.join(UNITS)}")
        return float(self.psd_scale_m4[u])

    def psd_m4(self, fx: ArrayLike, fy: ArrayLike, units: str | None = None) -> NDArray[np.float64]:
        """PSD (m⁴) at frequencies (cycles/m): the texel holding f, 0 off the grid."""
        fx = np.asarray(fx, dtype=np.float64)
        fy = np.asarray(fy, dtype=np.float64)
        n = self.resolution
        df = self.texel_per_m
        j = np.floor((fx + self.f_max_per_m) / df)
        i = np.floor((fy + self.f_max_per_m) / df)
        inside = (i >= 0) & (i < n) & (j >= 0) & (j < n)
        ii = np.where(inside, i, 0).astype(np.int64)
        jj = np.where(inside, j, 0).astype(np.int64)
        return np.where(inside, self.spectrum[ii, jj], 0.0) * self._scale(units)

    def nonzero_texels(self, units: str | None = None) -> tuple[NDArray, NDArray, float]:
        """Centres (K, 2) as (f_x, f_y), PSD (K,) in m⁴ and texel area (m⁻²) of texels with power."""
        c = table_axis(self.resolution, self.f_max_per_m)
        i, j = np.nonzero(self.spectrum > 0)
        fxy = np.stack([c[j], c[i]], axis=1)
        return fxy, self.spectrum[i, j] * self._scale(units), self.texel_per_m**2
