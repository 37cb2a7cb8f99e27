"""How the DERIVED__ files in this folder were made from their upstream originals.

Run from the repository root with the upstream file's path:
``.venv/bin/python tests/data/afm/make_derived.py sur /path/to/test_uncompressed.sur``
or ``... mdt /path/to/test_mdt.mdt``.  Only what the cut needs is changed (a
line or frame count and a size field in the header; to keep the test data
small); every other byte kept is the instrument's.
"""

from __future__ import annotations

import struct
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def crop_sur(src: Path, lines: int = 160) -> Path:
    """Keep the first ``lines`` lines of a Digital Surf .sur (header fields 112 and 116 updated)."""
    buf = bytearray(src.read_bytes())
    nx, ny = struct.unpack_from("<ii", buf, 108)
    pointsize = struct.unpack_from("<h", buf, 98)[0]
    comment, private = struct.unpack_from("<HH", buf, 334)
    assert lines <= ny
    struct.pack_into("<iI", buf, 112, lines, nx * lines)
    end = 512 + comment + private + nx * lines * pointsize // 8
    out = HERE / "DERIVED__surfalize_cd_stamper_160lines.sur"
    out.write_bytes(bytes(buf[:end]))
    return out


def first_frames_mdt(src: Path, keep: int = 2) -> Path:
    """Keep the first ``keep`` frames of an NT-MDT .mdt (file size at 4 and last frame at 12 updated)."""
    buf = bytearray(src.read_bytes())
    pos = 33
    for _ in range(keep):
        pos += struct.unpack_from("<I", buf, pos)[0]
    struct.pack_into("<I", buf, 4, pos - 33)
    struct.pack_into("<H", buf, 12, keep - 1)
    out = HERE / "DERIVED__SciFiDatasets_test_mdt_2frames.mdt"
    out.write_bytes(bytes(buf[:pos]))
    return out


if __name__ == "__main__":
    if sys.argv[1] == "sur":
        print(crop_sur(Path(sys.argv[2])))
    elif sys.argv[1] == "mdt":
        print(first_frames_mdt(Path(sys.argv[2])))
