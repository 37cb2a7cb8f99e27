"""How the DERIVED__ files in this folder were made from their upstream originals.

Run from the repository root with the upstream file's path:
``.venv/bin/python tests/data/afm/make_derived.py sur /path/to/test_uncompressed.sur``.
Only the number of lines in the header and the matrix are cut (to keep the
test data small); every other header byte and every kept value is the
instrument's.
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


if __name__ == "__main__":
    if sys.argv[1] == "sur":
        print(crop_sur(Path(sys.argv[2])))
