"""Readers on the small public test files in tests/data/afm (see its MANIFEST.md).

Expected values are read from the files themselves (their text headers or
the numbers they hold), not from the readers' output.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from structcolor.precompute.errors import UserError
from structcolor.precompute.readers import read_scan

DATA = Path(__file__).resolve().parent / "data" / "afm"
ROOT = Path(__file__).resolve().parents[1]
UM, NM = 1e-6, 1e-9


class TestGwyddionAscii:
    @pytest.mark.parametrize("lang", ["english", "german"])
    def test_localised_header(self, lang):
        # "# Width: 12.34 µm" / "# Breite: 12.34 µm", "# Height: 5678.9 nm" / "# Höhe: 5678.9 nm"; 4 lines x 3 values
        hf = read_scan(DATA / f"SurfaceTopography__gwyddion-export-{lang}.txt")
        assert hf.format == "gwyddion-txt" and hf.channel == "My Channel Name"
        assert hf.shape == (4, 3)
        assert hf.pixel_size_m == pytest.approx((5678.9 * NM / 4, 12.34 * UM / 3))
        np.testing.assert_array_equal(hf.heights_m[1], [-2.0, -3.0, -6.0])  # "# Value units: m"

    def test_unknown_language_falls_back_to_gwyddions_order(self, tmp_path):
        text = (DATA / "SurfaceTopography__gwyddion-export-english.txt").read_text(encoding="utf-8")
        text = text.replace("# Channel", "# Canale").replace("# Width", "# Larghezza").replace("# Height", "# Altezza")
        (tmp_path / "it.txt").write_text(text, encoding="utf-8")
        hf = read_scan(tmp_path / "it.txt")
        assert hf.format == "gwyddion-txt" and hf.channel == "My Channel Name"
        assert hf.pixel_size_m == pytest.approx((5678.9 * NM / 4, 12.34 * UM / 3))


class TestPointListsAndProfiles:
    def test_xyz_on_a_regular_grid(self):
        # x, y in 0..3 step 1, z = 1 except 2 at (x=1, y=1) and (x=1, y=2)
        hf = read_scan(DATA / "SurfaceTopography__xyz-1.txt")
        assert hf.format == "xyz" and hf.shape == (4, 4) and hf.pixel_size_m == (1.0, 1.0)
        expected = np.ones((4, 4))
        expected[1, 1] = expected[2, 1] = 2.0
        np.testing.assert_array_equal(hf.heights_m, expected)

    def test_xyz_order_does_not_matter(self):
        a = read_scan(DATA / "SurfaceTopography__xyz-1.txt")
        b = read_scan(DATA / "SurfaceTopography__xyz-1-different-order.txt")
        np.testing.assert_array_equal(a.heights_m, b.heights_m)

    def test_xyz_nan_is_an_invalid_pixel(self):
        hf = read_scan(DATA / "SurfaceTopography__xyz-2.txt")  # "1 0 NaN", "2 1 NaN"
        assert hf.invalid_count == 2 and not hf.valid[0, 1] and not hf.valid[1, 2]

    def test_irregular_xyz_is_refused(self, tmp_path):
        pts = np.array([[0, 0, 1], [1, 0, 1], [2.5, 0, 1], [0, 1, 1], [1, 1, 1], [2.5, 1, 1]], float)
        np.savetxt(tmp_path / "irr.xyz", pts)
        with pytest.raises(UserError, match="irr.xyz: an x y z point list whose x values are not evenly spaced"):
            read_scan(tmp_path / "irr.xyz")
        np.savetxt(tmp_path / "gap.xyz", pts[[0, 1, 3, 4, 5]] * [1, 1, 1] + [[0, 0, 0]] * 5)
        with pytest.raises(UserError, match="gap.xyz: an x y z point list"):
            read_scan(tmp_path / "gap.xyz")

    @pytest.mark.parametrize("name", ["SurfaceTopography__single_column.txt", "SurfaceTopography__xy-3.txt"])
    def test_line_profiles_are_refused(self, name):
        with pytest.raises(UserError, match=f"{name}: a line profile, not a 2-D scan"):
            read_scan(DATA / name, pixel_size_m=10 * NM)

    def test_cli_line_profile_one_line_exit_2(self):
        r = subprocess.run([str(ROOT / "structcolor"), "info", str(DATA / "SurfaceTopography__xy-3.txt"),
                            "--pixel-size", "10nm"], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2
        assert len(r.stderr.strip().splitlines()) == 1 and "a line profile, not a 2-D scan" in r.stderr


class TestX3p:
    """ISO 25178-72 x3p: a real Sensofar S neox bullet-land scan (x3ptools' sample-land.x3p)."""

    PATH = DATA / "x3ptools__sample-land.x3p"

    def test_grid_from_main_xml(self):
        # main.xml: SizeX 918, SizeY 256, CX/CY Increment 2.58e-06 (m), CZ DataType D, Increment 1
        hf = read_scan(self.PATH)
        assert hf.format == "x3p" and hf.shape == (256, 918)
        assert hf.pixel_size_m == pytest.approx((2.58e-6, 2.58e-6))
        assert hf.metadata["instrument"] == "Sensofar Sneox1" and hf.metadata["z_data_type"] == "D"
        v = hf.heights_m[hf.valid]
        assert 0 < hf.invalid_count < hf.heights_m.size // 2  # NaN where the confocal had no return
        assert 1e-6 < np.ptp(v) < 1e-3  # a bullet land's curvature: tens of micrometres

    def _write(self, tmp_path, xml: str, data: bytes, name: str = "s.x3p") -> Path:
        import zipfile

        p = tmp_path / name
        with zipfile.ZipFile(p, "w") as z:
            z.writestr("main.xml", xml)
            z.writestr("bindata/data.bin", data)
        return p

    XML = """<?xml version="1.0" encoding="UTF-8"?>
<p:ISO5436_2 xmlns:p="http://www.opengps.eu/2008/ISO5436_2"><Record1><Revision>ISO5436 - 2000</Revision>
<FeatureType>{feature}</FeatureType><Axes>
<CX><AxisType>I</AxisType><DataType>D</DataType><Increment>5e-08</Increment><Offset>0</Offset></CX>
<CY><AxisType>I</AxisType><DataType>D</DataType><Increment>4e-08</Increment><Offset>0</Offset></CY>
<CZ><AxisType>A</AxisType><DataType>I</DataType><Increment>2e-09</Increment><Offset>1e-06</Offset></CZ>
</Axes></Record1><Record3><MatrixDimension><SizeX>3</SizeX><SizeY>2</SizeY><SizeZ>1</SizeZ></MatrixDimension>
<DataLink><PointDataLink>bindata/data.bin</PointDataLink></DataLink></Record3></p:ISO5436_2>"""

    def test_integer_data_scaled_by_increment_and_offset(self, tmp_path):
        """ISO 5436-2: z = raw * Increment + Offset; X fastest; namespaced main.xml at the root."""
        raw = np.array([[0, 1, 2], [-3, 4, 500]], dtype="<i2")
        hf = read_scan(self._write(tmp_path, self.XML.format(feature="SUR"), raw.tobytes()))
        assert hf.shape == (2, 3) and hf.pixel_size_m == pytest.approx((4e-8, 5e-8))
        np.testing.assert_allclose(hf.heights_m, raw * 2e-9 + 1e-6)

    def test_profile_and_truncated_data_are_one_line_errors(self, tmp_path):
        raw = np.zeros((2, 3), dtype="<i2").tobytes()
        with pytest.raises(UserError, match=r"prf.x3p: x3p: feature type 'PRF' is not an areal surface"):
            read_scan(self._write(tmp_path, self.XML.format(feature="PRF"), raw, "prf.x3p"))
        with pytest.raises(UserError, match=r"cut.x3p: x3p: data file 'bindata/data.bin' has 10 bytes, 3x2 I values need 12"):
            read_scan(self._write(tmp_path, self.XML.format(feature="SUR"), raw[:10], "cut.x3p"))
        (tmp_path / "junk.x3p").write_bytes(b"PK\x03\x04 not really a zip")
        with pytest.raises(UserError, match=r"junk.x3p: x3p: not a valid x3p"):
            read_scan(tmp_path / "junk.x3p")


class TestSur:
    """Digital Surf .sur: an AFM scan of a CD stamper (surfalize's test_uncompressed.sur, first 160 lines)."""

    PATH = DATA / "DERIVED__surfalize_cd_stamper_160lines.sur"

    def test_grid_and_units_from_the_header(self):
        # header: 512 points/line, 160 lines (cut from 512), dx 1.9570916e-05 mm, dy 1.9580209e-05 mm,
        # dz 9.185743e-09 mm, int32, comment "China CD stamper bbw"
        hf = read_scan(self.PATH)
        assert hf.format == "sur" and hf.shape == (160, 512)
        assert hf.pixel_size_m == pytest.approx((1.9580209e-08, 1.9570916e-08), rel=1e-6)
        assert hf.metadata["comment"] == "China CD stamper bbw" and hf.metadata["z_unit"] == "mm"
        q = hf.heights_m / (9.185742833039967e-09 * 1e-3)
        assert np.allclose(q, np.round(q), atol=1e-6)  # integer multiples of dz
        assert 100e-9 < np.ptp(hf.heights_m) < 2e-6  # pits of a CD stamper: a few hundred nm

    def test_matches_surfacetopography(self):
        import warnings

        import SurfaceTopography as ST

        hf = read_scan(self.PATH)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t = ST.open_topography(str(self.PATH)).topography()
        assert t.unit == "mm" and t.nb_grid_pts == (512, 160)
        np.testing.assert_allclose(hf.heights_m, np.asarray(t.heights()).T * 1e-3, rtol=0, atol=1e-15)
        assert (t.physical_sizes[1] * 1e-3, t.physical_sizes[0] * 1e-3) == pytest.approx(hf.size_m, rel=1e-9)

    def test_damaged_files(self, tmp_path):
        buf = self.PATH.read_bytes()
        (tmp_path / "cut.sur").write_bytes(buf[:100000])
        with pytest.raises(UserError, match=r"cut.sur: sur: file is truncated: the 512x160 matrix needs"):
            read_scan(tmp_path / "cut.sur")
        (tmp_path / "z.sur").write_bytes(b"DSCOMPRESSED" + buf[12:])
        with pytest.raises(UserError, match=r"z.sur: sur: compressed Digital Surf files are not supported"):
            read_scan(tmp_path / "z.sur")


class TestMdt:
    """NT-MDT .mdt: a real Nova file (SciFiDatasets' test_mdt.mdt, its first two frames: text + MDA image)."""

    PATH = DATA / "DERIVED__SciFiDatasets_test_mdt_2frames.mdt"

    def test_mda_image_frame(self):
        # MDA frame title "1F:Iprobe"; its XML comment: scshXSize 3.00083354418604 (µm),
        # scshXPoints = scshYPoints = 256; measurand unit "nA", float64
        hf = read_scan(self.PATH)
        assert hf.format == "mdt" and hf.channel == "1F:Iprobe" and hf.shape == (256, 256)
        assert hf.pixel_size_m == pytest.approx((3.00083354418604e-6 / 255,) * 2, rel=1e-9)
        assert hf.metadata["z_unit"] == "nA" and "not a length" in hf.metadata["note"]
        assert 0 < np.ptp(hf.heights_m) < 1e3  # probe current in nA

    def test_matrix_ends_at_the_frame_end(self):
        """The parsed matrix offset + 256*256 float64 lands within 4 bytes of the MDA frame's end."""
        import struct

        from structcolor.precompute.readers.mdt import _images

        buf = self.PATH.read_bytes()
        (im,) = _images(self.PATH, buf)
        frame1 = 33 + struct.unpack_from("<I", buf, 33)[0]
        frame_end = frame1 + struct.unpack_from("<I", buf, frame1)[0]
        assert 0 <= frame_end - (im.offset + 256 * 256 * 8) <= 4

    def test_scanned_frame_from_the_header_layout(self, tmp_path):
        """A type-0 scanned frame built from the documented layout: z = offset + step * int16, bottom line first."""
        import struct

        raw = np.arange(12, dtype="<i2").reshape(3, 4) - 5
        scales = struct.pack("<ffh", 0.0, 10.0, -1) + struct.pack("<ffh", 0.0, 20.0, -1) + struct.pack("<ffh", 1.0, 0.1, -1)
        var = scales + bytes(77)
        body = var + struct.pack("<HHHH", 0, 4, 3, 0) + raw.tobytes()
        frame = struct.pack("<IHBBHHHHHHH", 22 + len(body), 0, 0, 1, 2024, 1, 1, 0, 0, 0, len(var)) + body
        head = b"\x01\xb0\x93\xff" + struct.pack("<I", len(frame)) + bytes(4) + struct.pack("<H", 0) + bytes(19)
        (tmp_path / "s.mdt").write_bytes(head + frame)
        hf = read_scan(tmp_path / "s.mdt")
        assert hf.shape == (3, 4) and hf.pixel_size_m == pytest.approx((20e-9, 10e-9))
        np.testing.assert_allclose(hf.heights_m, np.flipud(1e-9 + 0.1e-9 * raw))
        (tmp_path / "cut.mdt").write_bytes((head + frame)[:-6])
        with pytest.raises(UserError, match=r"cut.mdt: mdt: file is truncated: frame 0 needs"):
            read_scan(tmp_path / "cut.mdt")


class TestSxm:
    """Nanonis .sxm built from the documented header keys (no real .sxm was found in the public
    corpora searched: SciFiDatasets' NanonisReader file is not stored, nanonispy, nanonis-xarray,
    nanonis_load, nanonis-data-browser, nanonis_reader, nanonis-sxm-thumbnail ship none)."""

    def _write(self, tmp_path, scan_dir="up", order="MSBFIRST", cut=0):
        nx, ny = 4, 3
        z_fwd = np.arange(12, dtype=np.float64).reshape(ny, nx) * 1e-10
        z_bwd = z_fwd + 5e-11
        cur = np.full((ny, nx), 2e-12)
        head = (
            ":NANONIS_VERSION:\n2\n:SCANIT_TYPE:\n              FLOAT            " + order + "\n"
            ":SCAN_PIXELS:\n       4       3\n:SCAN_RANGE:\n           4.000000E-8           6.000000E-8\n"
            ":SCAN_DIR:\n" + scan_dir + "\n:DATA_INFO:\n"
            "\tChannel\tName\tUnit\tDirection\tCalibration\tOffset\n"
            "\t14\tZ\tm\tboth\t-1.000E-8\t0.000E+0\n"
            "\t0\tCurrent\tA\tforward\t1.000E-9\t0.000E+0\n\n"
            ":SCANIT_END:\n\n\n"
        ).encode("latin-1")
        dt = ">f4" if order == "MSBFIRST" else "<f4"
        # stored as scanned: bottom line first when scanning up, backward lines right to left
        store = lambda a: (a[::-1] if scan_dir == "up" else a)
        data = b"".join(store(a).astype(dt).tobytes() for a in (z_fwd, z_bwd[:, ::-1], cur))
        p = tmp_path / "scan.sxm"
        p.write_bytes((head + b"\x1a\x04" + data)[: len(head) + 2 + len(data) - cut])
        return p, z_fwd, z_bwd

    @pytest.mark.parametrize("scan_dir", ["up", "down"])
    @pytest.mark.parametrize("order", ["MSBFIRST", "LSBFIRST"])
    def test_channels_orientation_and_units(self, tmp_path, scan_dir, order):
        from structcolor.precompute.readers import list_channels

        p, z_fwd, z_bwd = self._write(tmp_path, scan_dir, order)
        assert list_channels(p) == ["Z (forward)", "Z (backward)", "Current (forward)"]
        hf = read_scan(p)
        assert hf.format == "sxm" and hf.channel == "Z (forward)" and hf.shape == (3, 4)
        assert hf.pixel_size_m == pytest.approx((2e-8, 1e-8))
        np.testing.assert_allclose(hf.heights_m, z_fwd, rtol=1e-6)
        np.testing.assert_allclose(read_scan(p, channel="z (backward)").heights_m, z_bwd, rtol=1e-6)
        assert "not a length" in read_scan(p, channel="Current (forward)").metadata["note"]

    def test_truncated(self, tmp_path):
        p, _, _ = self._write(tmp_path, cut=10)
        with pytest.raises(UserError, match=r"scan.sxm: sxm: file is truncated: 3 images of 4x3 need"):
            read_scan(p)


@pytest.mark.parametrize("name", ["x3ptools__sample-land.x3p", "DERIVED__surfalize_cd_stamper_160lines.sur",
                                  "DERIVED__SciFiDatasets_test_mdt_2frames.mdt"])
def test_damaged_copies_fail_with_one_line(name, tmp_path):
    """Cut and byte-flipped copies of each new format: read, or a UserError naming the file; nothing else."""
    buf = (DATA / name).read_bytes()
    rng = np.random.default_rng(13)
    cuts = sorted({int(c) for c in rng.integers(1, len(buf), 12)} | {1, 33, 100, 511, 600})
    copies = [buf[:c] for c in cuts]
    for _ in range(12):
        b = bytearray(buf)
        for at in rng.integers(0, min(len(b), 4096), 8):
            b[at] = int(rng.integers(0, 256))
        copies.append(bytes(b))
    for k, data in enumerate(copies):
        p = tmp_path / f"c{k}{Path(name).suffix}"
        p.write_bytes(data)
        try:
            read_scan(p)
        except UserError as exc:
            msg = str(exc)
            assert msg.startswith(p.name) and "\n" not in msg, msg
