"""Every real file read both ways: our readers against SurfaceTopography's.

SurfaceTopography (ContactEngineering, PyPI, pinned in requirements.txt as a
test-only dependency) is a well-kept reader library no one here wrote.  For
each real file in shared/afm this compares the grid shape, the physical size
and the heights (in metres, after each library's own unit handling).

Orientation conventions differ and are pinned here, per file:
SurfaceTopography returns ``heights[x, y]``; ours are ``[row = y, col = x]``
with row 0 the image's top line as Gwyddion shows it.  So ours equals
SurfaceTopography's transposed array (``"T"``) for most formats; for JPK
TIFF, Nanosurf .nid and PicoView .mi SurfaceTopography runs y the other way
(``"flipud(T)"``); for WSxM it reverses both axes (``"rot180(T)"``).

Files SurfaceTopography 1.27.1 does not read, and why (seen running it):
Gwyddion .gwy/.gsf (``CannotDetectFileFormat``), JPK .h5-jpk ("physical_sizes
could not be extracted from file"), the Park XEI text export (read as a
16384x1 line scan), the unitless gwyfile test file (ours refuses it too).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from structcolor.precompute.readers import read_scan
from structcolor.precompute.units import LENGTH_UNITS_M

import SurfaceTopography as ST  # noqa: E402  (pinned in requirements.txt: a missing install is an error, not a skip)

TRANSFORMS = {
    "T": lambda h: h.T,
    "flipud(T)": lambda h: np.flipud(h.T),
    "rot180(T)": lambda h: h.T[::-1, ::-1],
}

# file -> how SurfaceTopography's array maps onto ours
CASES = {
    "AFMReader__sample_0.jpk": "flipud(T)",
    "SciFiDatasets__IgorIBWReader_P0089OP0027.ibw": "T",
    "SciFiDatasets__PTO_110_Virgin0001.gwy": "T",
    "SurfaceTopography__di-5.di": "T",
    "SurfaceTopography__matrix-3.txt": "T",
    "SurfaceTopography__mi-1.mi": "flipud(T)",
    "SurfaceTopography__stp-1.stp": "rot180(T)",
    "SurfaceTopography__top-1.top": "rot180(T)",
    "jmarini__full_multiple_images.000": "T",
    "nanoscopeAFM__AR_20211011.ibw": "T",
    "nanoscopeAFM__NanoSurf_20160301.nid": "flipud(T)",
    "nanoscopeAFM__Park_20210916_034.tiff": "T",
    "nanoscopeAFM__Veeco_20160622.003": "T",
}
NOT_READ_BY_SURFACETOPOGRAPHY = {
    "SciFiDatasets__GwiddionReader_bipm.gwy", "SciFiDatasets__GwiddionReader_chip.gwy",
    "SciFiDatasets__GwiddionReader_chip.gsf", "DERIVED__bipm_from_gwyo.gsf",
    "AFMReader__sample_0.h5-jpk", "erma0x__topography_in_nanometers.txt", "gwyfile__test.gwy",
}


def _metres(unit: str) -> float:
    k = LENGTH_UNITS_M.get(unit.replace("µ", "u").replace("μ", "u"))
    assert k is not None, f"SurfaceTopography unit {unit!r} is not a length"
    return k


def test_every_real_file_is_covered(afm_dir):
    files = {p.name for p in afm_dir.iterdir() if p.name != "MANIFEST.md"}
    assert files <= set(CASES) | NOT_READ_BY_SURFACETOPOGRAPHY, files - set(CASES) - NOT_READ_BY_SURFACETOPOGRAPHY


@pytest.mark.parametrize("name", sorted(CASES))
def test_same_grid_size_and_heights(name, afm_dir):
    path = afm_dir / name
    if not path.is_file():
        pytest.skip(f"no {name}")
    ours = read_scan(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        topo = ST.open_topography(str(path)).topography()  # its default channel
        heights = np.asarray(topo.heights(), dtype=np.float64)
    k = _metres(topo.unit)
    theirs = TRANSFORMS[CASES[name]](heights) * k
    assert theirs.shape == ours.shape
    sx, sy = topo.physical_sizes
    assert (sy * k, sx * k) == pytest.approx(ours.size_m, rel=1e-6)
    m = ours.valid & np.isfinite(theirs)
    assert m.mean() > 0.99
    a, b = ours.heights_m[m], theirs[m]
    # Same heights up to a constant (a reader may or may not subtract an offset).
    diff = (a - a.mean()) - (b - b.mean())
    assert np.max(np.abs(diff)) <= 1e-9 * np.ptp(a), f"{name}: max |diff| {np.max(np.abs(diff)):.3g} m"
    assert np.std(a) == pytest.approx(np.std(b), rel=1e-9)
