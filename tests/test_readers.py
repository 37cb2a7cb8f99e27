"""Readers against the real instrument files in shared/afm.

Expected numbers are literals read by eye from each file's own header (the
comment says where), not from the readers' output.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from structcolor.precompute.errors import UserError
from structcolor.precompute.readers import list_channels, read_scan

AFM = Path(os.environ.get("STRUCTCOLOR_AFM_DIR", Path(__file__).resolve().parents[2] / "shared" / "afm"))
pytestmark = pytest.mark.skipif(not AFM.is_dir(), reason=f"no AFM sample folder at {AFM}")

UM, NM = 1e-6, 1e-9

# file -> (format, (rows, cols), (dy, dx) in m, default channel) from the headers.
CASES = {
    # GWYP: /0/data xres=yres=256, xreal=yreal=1.003921568627451e-05 m, /0/data/title HeightRetrace
    "SciFiDatasets__PTO_110_Virgin0001.gwy": ("gwy", (256, 256), (1.003921568627451e-05 / 256,) * 2, "HeightRetrace"),
    # GWYO: GwyDataField xres=yres=500; xreal 5e-6 (the .gsf conversion says XReal = 4.9999999999999996e-06)
    "SciFiDatasets__GwiddionReader_bipm.gwy": ("gwy", (500, 500), (5e-6 / 500,) * 2, None),
    # GWYO chip: xres=yres=300, the matching .gsf says XReal = YReal = 8e-05
    "SciFiDatasets__GwiddionReader_chip.gwy": ("gwy", (300, 300), (8e-5 / 300,) * 2, None),
    # GSF header: XRes = YRes = 300, XReal = YReal = 8e-05, XYUnits = m
    "SciFiDatasets__GwiddionReader_chip.gsf": ("gsf", (300, 300), (8e-5 / 300,) * 2, "Topography"),
    # GSF header: XRes = 500, XReal = 4.9999999999999996e-06
    "DERIVED__bipm_from_gwyo.gsf": ("gsf", (500, 500), (5e-6 / 500,) * 2, None),
    # Igor wave header: nDim 256x256x5, sfA = 7.84313725e-09 m (note: ScanSize 2e-06 / (256-1))
    "SciFiDatasets__IgorIBWReader_P0089OP0027.ibw": ("ibw", (256, 256), (2e-6 / 255,) * 2, "HeightRetrace"),
    # Igor: nDim 128x128x4, sfA = 3.1496063e-08 (ScanSize 4e-06 / 127)
    "nanoscopeAFM__AR_20211011.ibw": ("ibw", (128, 128), (4e-6 / 127,) * 2, "HeightRetrace"),
    # \Scan size: 1.76908 1.76908 ~m, \Samps/line: 512, \Number of lines: 512
    "nanoscopeAFM__Veeco_20160622.003": ("nanoscope", (512, 512), (1.76908 * UM / 512,) * 2, "Height"),
    # \Scan size: 2 2 ~m, 512 x 512
    "jmarini__full_multiple_images.000": ("nanoscope", (512, 512), (2 * UM / 512,) * 2, "Height"),
    # \Scan Size: 1 1 ~m, 512 x 512, @2:Image Data: S [ZSensor] "Height Sensor"
    "SurfaceTopography__di-5.di": ("nanoscope", (512, 512), (1 * UM / 512,) * 2, "Height Sensor"),
    # Park header (tag 50435): xres=yres=256, scan 2.5 x 2.5 µm, source "Topography"
    "nanoscopeAFM__Park_20210916_034.tiff": ("park", (256, 256), (2.5 * UM / 256,) * 2, "Topography"),
    # JPK page 0: tags 32834/32835 (ulength/vlength) = 3.2691651420070083e-07 m, 32838/32839 = 256
    "AFMReader__sample_0.jpk": ("jpk", (256, 256), (3.2691651420070083e-07 / 256,) * 2, "Height (retrace)"),
    # WSxM: X/Y Amplitude: 600 nm, Number of columns/rows: 256
    "SurfaceTopography__stp-1.stp": ("wsxm", (256, 256), (600 * NM / 256,) * 2, "Topography"),
    "SurfaceTopography__top-1.top": ("wsxm", (256, 256), (600 * NM / 256,) * 2, "Topography"),
    # [DataSet-0:1] Points=128 Lines=128 Dim0Range=Dim1Range=1e-005 (m)
    "nanoscopeAFM__NanoSurf_20160301.nid": ("nid", (128, 128), (1e-5 / 128,) * 2, "Z-Axis (Scan forward)"),
    # xPixels/yPixels 256, xLength/yLength 2.0000000000000002e-005 (m)
    "SurfaceTopography__mi-1.mi": ("mi", (256, 256), (2e-5 / 256,) * 2, "Topography (Trace)"),
    # "# Width: 10.00 µm", "# Height: 10.00 µm"; 256 values per line, 256 lines
    "SurfaceTopography__matrix-3.txt": ("gwyddion-txt", (256, 256), (10 * UM / 256,) * 2, "ZSensor"),
    # "Image Width : 128", "Real Width : 10.00 µm", "Z Unit : nm"
    "erma0x__topography_in_nanometers.txt": ("xei-txt", (128, 128), (10 * UM / 128,) * 2, "Topography_Flat_Bwd"),
}


def _need(name: str) -> Path:
    p = AFM / name
    if not p.exists():
        pytest.skip(f"{name} not in {AFM}")
    return p


@pytest.mark.parametrize("name", sorted(CASES))
def test_loads_with_header_geometry(name: str) -> None:
    fmt, shape, pixel, channel = CASES[name]
    hf = read_scan(_need(name))
    assert hf.format == fmt
    assert hf.shape == shape
    assert hf.pixel_size_m == pytest.approx(pixel, rel=1e-6)
    if channel is not None:
        assert hf.channel == channel
    v = hf.heights_m[hf.valid]
    rng = float(v.max() - v.min())
    assert 1e-10 < rng < 1e-4, f"height range {rng} m is not AFM-like"
    assert float(np.abs(v).max()) < 1e-4
    assert hf.invalid_count == 0  # none of these files has dropouts


def _lsb_multiples(h: np.ndarray, lsb: float, offset: float = 0.0) -> bool:
    q = (h - offset) / lsb
    return bool(np.allclose(q, np.round(q), atol=1e-3))


def test_nanoscope_z_scale_16bit() -> None:
    # Veeco .003: @2:Z scale: V [Sens. Zscan] (...) 41.60368 V; @Sens. Zscan: V 7.000000 nm/V; 2 bytes/pixel
    hf = read_scan(_need("nanoscopeAFM__Veeco_20160622.003"))
    assert _lsb_multiples(hf.heights_m, 41.60368 * 7.0 / 65536 * NM)
    # jmarini .000: 438.6572 V x 12.95302 nm/V / 2**16 = 0.0867 nm, the step of upstream reference_converted.csv
    hf = read_scan(_need("jmarini__full_multiple_images.000"))
    assert _lsb_multiples(hf.heights_m, 438.6572 * 12.95302 / 65536 * NM)


def test_nanoscope_z_scale_32bit() -> None:
    # di-5: @2:Z scale: V [Sens. ZsensSens] (0.00000000572205 V/LSB) 24.57600 V; ZsensSens 842.6266 nm/V; 4 B/px
    hf = read_scan(_need("SurfaceTopography__di-5.di"))
    assert _lsb_multiples(hf.heights_m, 24.576 * 842.6266 / 2**32 * NM)
    assert np.isclose(24.576 / 2**32, 0.00000000572205, rtol=1e-5)  # the V/LSB figure agrees


def test_nanoscope_9x_int32_storage_with_2_bytes_per_pixel(tmp_path: Path) -> None:
    """NanoScope 9.x: int32 storage (Data length = 4 x samps x lines) while Bytes/pixel is 2.

    Built from di-5's own header by changing the Height Sensor channel's
    ``Bytes/pixel: 4`` to ``2`` (same length, offsets unchanged), as 9.x
    writes Height / Amplitude Error: heights = int32 / 2**16 x Z scale x sens.
    """
    src = _need("SurfaceTopography__di-5.di")
    buf = bytearray(src.read_bytes())
    end = buf.find(b"\\*File list end")
    first = buf.find(b"\\Bytes/pixel: 4", buf.find(b"\\*Ciao image list"))
    assert 0 < first < end
    buf[first : first + 15] = b"\\Bytes/pixel: 2"
    path = tmp_path / "nanoscope9.spm"
    path.write_bytes(bytes(buf))
    ref = read_scan(src)
    hf = read_scan(path)
    assert hf.channel == "Height Sensor" and hf.shape == ref.shape == (512, 512)
    assert hf.metadata["storage_bytes"] == "4" and hf.metadata["bytes_per_pixel"] == "2"
    # raw int32 / 2**16 (not 2**32) x 24.576 V x 842.6266 nm/V
    assert _lsb_multiples(hf.heights_m, 24.576 * 842.6266 / 2**16 * NM)
    np.testing.assert_allclose(hf.heights_m, ref.heights_m * 2.0**16, rtol=1e-12)


def test_nanoscope_data_length_not_a_storage_width(tmp_path: Path) -> None:
    src = _need("SurfaceTopography__di-5.di")
    buf = src.read_bytes().replace(b"\\Data length: 1048576", b"\\Data length: 1048577", 1)
    (tmp_path / "bad.spm").write_bytes(buf)
    with pytest.raises(UserError, match=r"bad.spm: .*Data length 1048577 is not 2 or 4 bytes x 512x512"):
        read_scan(tmp_path / "bad.spm")


def test_gwyp_matches_gwyfile() -> None:
    gwyfile = pytest.importorskip("gwyfile")
    p = _need("SciFiDatasets__PTO_110_Virgin0001.gwy")
    ref = gwyfile.util.get_datafields(gwyfile.load(str(p)))
    assert list_channels(p) == list(ref)
    for name, field in ref.items():
        hf = read_scan(p, channel=name)
        np.testing.assert_array_equal(hf.heights_m, field.data)


def test_gwyo_matches_its_gsf_conversion() -> None:
    a = read_scan(_need("SciFiDatasets__GwiddionReader_bipm.gwy")).heights_m
    b = read_scan(_need("DERIVED__bipm_from_gwyo.gsf")).heights_m
    np.testing.assert_allclose(a, b, rtol=1e-6)  # gsf is float32 of the same values
    a = read_scan(_need("SciFiDatasets__GwiddionReader_chip.gwy")).heights_m
    b = read_scan(_need("SciFiDatasets__GwiddionReader_chip.gsf")).heights_m
    np.testing.assert_allclose(a, b, rtol=1e-6)


def test_wsxm_z() -> None:
    # stp (double, nm): [Miscellaneous] Maximum: 12.8379, Minimum: -0.862931
    hf = read_scan(_need("SurfaceTopography__stp-1.stp"))
    assert hf.heights_m.max() == pytest.approx(12.8379 * NM, rel=1e-5)
    assert hf.heights_m.min() == pytest.approx(-0.862931 * NM, rel=1e-5)
    # top (short): Maximum 6900, Minimum 5927 counts span Z Amplitude: 18.8851 nm
    hf = read_scan(_need("SurfaceTopography__top-1.top"))
    assert float(np.ptp(hf.heights_m)) == pytest.approx(18.8851 * NM, rel=1e-5)


def test_text_exports_first_value() -> None:
    # matrix-3.txt first number 1.8823e-008 with "# Value units: m"
    assert read_scan(_need("SurfaceTopography__matrix-3.txt")).heights_m[0, 0] == pytest.approx(1.8823e-8)
    # XEI: first number 562.102234, "Z Unit : nm"
    assert read_scan(_need("erma0x__topography_in_nanometers.txt")).heights_m[0, 0] == pytest.approx(562.102234 * NM)


def test_nid_and_mi_quantisation() -> None:
    # nid: Dim2Min=-1e-005, Dim2Range=2e-005, SaveBits=16
    hf = read_scan(_need("nanoscopeAFM__NanoSurf_20160301.nid"))
    assert _lsb_multiples(hf.heights_m, 2e-5 / 65536, offset=-1e-5)
    # mi: Topography bufferRange 2.9025 um, data BINARY_32
    hf = read_scan(_need("SurfaceTopography__mi-1.mi"))
    assert _lsb_multiples(hf.heights_m, 2.9025 * UM / 2**31)


@pytest.mark.parametrize(
    "name, channels",
    [
        ("SciFiDatasets__PTO_110_Virgin0001.gwy", ["HeightRetrace", "AmplitudeRetrace", "DeflectionRetrace", "PhaseRetrace"]),
        # dimension-2 labels of the wave
        ("SciFiDatasets__IgorIBWReader_P0089OP0027.ibw", ["HeightRetrace", "AmplitudeRetrace", "DeflectionRetrace", "PhaseRetrace", "UserIn0Retrace"]),
        ("nanoscopeAFM__AR_20211011.ibw", ["HeightRetrace", "AmplitudeRetrace", "PhaseRetrace", "ZSensorRetrace"]),
        # @2:Image Data quoted names
        ("jmarini__full_multiple_images.000", ["Height", "Amplitude"]),
        ("SurfaceTopography__di-5.di", ["Height Sensor", "Peak Force Error"]),
        ("nanoscopeAFM__NanoSurf_20160301.nid", ["Z-Axis (Scan forward)", "Amplitude (Scan forward)", "Z-Axis (Scan backward)", "Amplitude (Scan backward)"]),
        ("SurfaceTopography__mi-1.mi", ["Topography (Trace)", "Deflection (Trace)", "Friction (Trace)", "Friction (Retrace)"]),
    ],
)
def test_channel_lists(name: str, channels: list[str]) -> None:
    assert list_channels(_need(name)) == channels


def test_channel_selection_case_insensitive() -> None:
    hf = read_scan(_need("nanoscopeAFM__AR_20211011.ibw"), channel="zsensorretrace")
    assert hf.channel == "ZSensorRetrace"
    hf = read_scan(_need("jmarini__full_multiple_images.000"), channel="AMPLITUDE")
    assert hf.channel == "Amplitude" and hf.metadata["z_unit"] == "V"
    hf = read_scan(_need("AFMReader__sample_0.jpk"), channel="Height (trace)")
    assert hf.channel == "Height (trace)"


@pytest.mark.parametrize("name", ["SciFiDatasets__PTO_110_Virgin0001.gwy", "SciFiDatasets__IgorIBWReader_P0089OP0027.ibw",
                                  "SurfaceTopography__di-5.di", "nanoscopeAFM__NanoSurf_20160301.nid"])
def test_wrong_channel(name: str) -> None:
    with pytest.raises(UserError) as err:
        read_scan(_need(name), channel="Foo")
    msg = str(err.value)
    assert msg.startswith(name + ":") and "'Foo'" in msg and "channels:" in msg and "\n" not in msg


def test_unitless_gwy_needs_pixel_size() -> None:
    p = _need("gwyfile__test.gwy")  # si_unit_xy unitstr '' (synthetic test file)
    with pytest.raises(UserError, match="pixel"):
        read_scan(p)
    hf = read_scan(p, pixel_size_m=1e-9)
    assert hf.shape == (128, 128) and hf.pixel_size_m == (1e-9, 1e-9)


@pytest.mark.parametrize("name", sorted(CASES) + ["gwyfile__test.gwy"])
def test_truncated_file(name: str, tmp_path: Path) -> None:
    src = _need(name)
    data = src.read_bytes()
    cut = tmp_path / name
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(UserError) as err:
        read_scan(cut, pixel_size_m=1e-9)
    assert str(err.value).startswith(name + ":") and "\n" not in str(err.value)


@pytest.mark.parametrize("suffix", [".gwy", ".spm", ".ibw", ".tiff", ".nid"])
def test_empty_file(suffix: str, tmp_path: Path) -> None:
    p = tmp_path / f"empty{suffix}"
    p.write_bytes(b"")
    with pytest.raises(UserError, match=r"^empty"):
        read_scan(p)


class TestJpkHdf5:
    """AFMReader__sample_0.h5-jpk: 128 x 128 px over 150 nm (position-pattern.grid.*), 4 frames."""

    FILE = "AFMReader__sample_0.h5-jpk"

    def test_grid_and_units_from_the_header(self, afm_dir):
        hf = read_scan(afm_dir / self.FILE)
        assert hf.format == "h5-jpk" and hf.channel == "Height"
        # Header: grid.ilength = jlength = 128, ulength = vlength = 1.5e-07 m.
        assert hf.shape == (128, 128)
        np.testing.assert_allclose(hf.pixel_size_m, (1.5e-7 / 128, 1.5e-7 / 128))
        rng = np.nanmax(hf.heights_m) - np.nanmin(hf.heights_m)
        # Z range of the scanner is 1440 nm; glass in liquid: a few nm of relief.
        assert 1e-9 < rng < 1.44e-6

    def test_net_encoder_is_the_calibration_chain(self, afm_dir):
        """raw → volts (encoder) → nominal → calibrated equals the header's net-encoder."""
        import h5py

        with h5py.File(afm_dir / self.FILE, "r") as f:
            a = f["Measurement_000/Channel_001"].attrs
            raw = f["Measurement_000/Channel_001/Height"][:, 0].astype(np.float64)
            volts = raw * a["encoder.scaling.multiplier"] + a["encoder.scaling.offset"]
            nominal = volts * a["conversion.nominal.scaling.multiplier"] + a["conversion.nominal.scaling.offset"]
            calibrated = nominal * a["conversion.calibrated.scaling.multiplier"] + a["conversion.calibrated.scaling.offset"]
        hf = read_scan(afm_dir / self.FILE)
        np.testing.assert_allclose(hf.heights_m.ravel(), calibrated, rtol=1e-9)

    def test_channels_frames_and_errors(self, afm_dir):
        names = list_channels(afm_dir / self.FILE)
        assert "Height (retrace)" in names and "Lock-In Phase" in names
        f3 = read_scan(afm_dir / self.FILE, channel="Height #3")
        f1 = read_scan(afm_dir / self.FILE, channel="Height")
        assert f3.channel == "Height #3" and not np.array_equal(f1.heights_m, f3.heights_m)
        with pytest.raises(UserError, match="frame #9"):
            read_scan(afm_dir / self.FILE, channel="Height #9")
        with pytest.raises(UserError, match="not a height"):
            read_scan(afm_dir / self.FILE, channel="Lock-In Phase")
        with pytest.raises(UserError, match="no channel 'Foo'"):
            read_scan(afm_dir / self.FILE, channel="Foo")

    def test_truncated(self, afm_dir, tmp_path):
        data = (afm_dir / self.FILE).read_bytes()
        cut = tmp_path / "cut.h5-jpk"
        cut.write_bytes(data[: len(data) // 2])
        with pytest.raises(UserError, match="cut.h5-jpk"):
            read_scan(cut)
