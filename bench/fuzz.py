"""Mutation fuzzing of the command line over every real instrument file.

Seeded and deterministic: the cases are truncations, byte flips and header
field edits (numbers in text headers, integers and doubles in binary headers
set to 0, -1, huge, NaN, Inf, denormal) of every file in ``../shared/afm/`` and ``tests/data/afm/``,
plus extremes of every build option, a FIFO, a device, an empty file and a
folder.  Each case runs ``cli.main`` in a worker process that holds an address
space limit (``RLIMIT_AS``), so an allocation above the bound fails instead of
swapping; a case that does not finish in time is a hang (the worker is killed
and a fresh one continues).

A case passes when it either reads (exit 0) or ends with exit 2 and exactly one
stderr line beginning ``structcolor:``, with no traceback and no MemoryError;
the worker's peak resident memory (its ``VmHWM`` after each case; the
parent also reports ``getrusage(RUSAGE_CHILDREN)``) must stay under the bound.

Usage::

    .venv/bin/python bench/fuzz.py                      # the long run (≈9,300 cases)
    .venv/bin/python bench/fuzz.py --per-file 8 --json  # a short run

The test suite (tests/test_fuzz.py) runs a small seeded sample of the same
cases through the same worker.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import resource
import select
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
AFM_DIR = Path(os.environ.get("STRUCTCOLOR_AFM_DIR", ROOT.parent / "shared" / "afm"))
#: The repository's own small reader samples (XYZ lists, .mdt, .sur, .x3p, localised exports).
DATA_DIR = ROOT / "tests" / "data" / "afm"


def real_files() -> list[Path]:
    """Every instrument file the fuzz mutates: ../shared/afm and tests/data/afm."""
    return sorted(p for d in (AFM_DIR, DATA_DIR) if d.is_dir() for p in d.iterdir()
                  if p.is_file() and p.suffix not in (".md", ".py"))

#: Address-space limit of a worker: an allocation that would exceed it fails.
RLIMIT_AS_BYTES = 2 * 1024**3 + 512 * 1024**2
#: Peak resident memory a worker may reach over all its cases.
PEAK_RSS_BOUND_BYTES = 2 * 1024**3
#: One mutation in this many runs ``build`` instead of ``info``.
BUILD_EVERY = 8
#: Seconds one case may take before it counts as a hang.
CASE_TIMEOUT_S = 20.0

_EXTREME_INTS = (0, 1, 0xFFFFFFFF, 0x7FFFFFFF, 0x80000000, 0x10000000)
_EXTREME_DOUBLES = (0.0, -1.0, float("nan"), float("inf"), -float("inf"), 1e308, 5e-324, 1e-300)
_EXTREME_TEXT = ("0", "-1", "999999999999", "1e308", "nan", "inf", "1e-320", "-0", "65536", "")


@dataclass
class Case:
    """One run of the command line on one (possibly mutated) file."""

    name: str
    argv: list[str]
    #: Bytes of the input file (hex), written to ``{file}`` in ``argv``; None: see ``source``.
    data_hex: str | None = None
    suffix: str = ""
    #: ``fifo`` | ``dir`` | ``empty`` | ``device`` | ``""``: a special input.
    special: str = ""
    #: The real file the input is made from, and how: ``copy``, ``truncate:SEED``,
    #: ``flip:SEED``, ``header:SEED`` or ``field:INDEX`` (made in the worker, so a
    #: long run never holds thousands of mutated copies in memory).
    source: str = ""
    recipe: str = ""

    def data(self) -> bytes | None:
        """The input file's bytes (None: no regular file)."""
        if self.data_hex is not None:
            return bytes.fromhex(self.data_hex)
        if not self.source:
            return None
        raw = Path(self.source).read_bytes()
        kind, _, arg = self.recipe.partition(":")
        if kind == "copy":
            return raw
        if kind == "field":
            return _targeted(Path(self.source))[int(arg)][1](raw)  # type: ignore[operator]
        return mutate(raw, random.Random(int(arg)), kind)


@dataclass
class Result:
    """What one case did."""

    name: str
    rc: int | None
    stderr: str
    seconds: float
    maxrss_bytes: int
    leftover: list[str] = field(default_factory=list)
    verdict: str = ""
    problems: list[str] = field(default_factory=list)
    #: What ``info --json`` printed (the first 4 kB): a read must show a plausible scan.
    stdout: str = ""


# ----------------------------------------------------------------------------------- mutations
def _text_header_end(data: bytes) -> int:
    """Bytes of the leading text header (up to the first NUL or 64 KiB)."""
    for marker in (b"\\*File list end", b"[Header end]", b"#!", b"data ", b"\0"):
        i = data.find(marker, 0, 65536)
        if i > 0:
            return i
    return min(len(data), 65536)


def _is_text_header(data: bytes) -> bool:
    head = data[:256]
    return sum(32 <= b < 127 or b in (9, 10, 13) for b in head) > 0.9 * len(head)


def _numbers(data: bytes, end: int) -> list[tuple[int, int]]:
    return [m.span() for m in re.finditer(rb"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?", data[:end])]


def mutate(data: bytes, rng: random.Random, kind: str) -> bytes:
    """One seeded mutation of ``data`` (``truncate`` | ``flip`` | ``header``)."""
    n = len(data)
    if kind == "truncate":
        cut = rng.choice([0, 1, 7, 64, 512, n // 4, n // 2, n - 1, n - 4, rng.randrange(1, max(2, n))])
        return data[: max(0, min(n, cut))]
    if kind == "flip":
        b = bytearray(data)
        region = min(n, 4096) if rng.random() < 0.7 else n
        for _ in range(rng.choice((1, 2, 8, 32))):
            i = rng.randrange(region)
            b[i] = rng.randrange(256)
        return bytes(b)
    # Header field edit.
    if _is_text_header(data):
        spans = _numbers(data, _text_header_end(data))
        if spans:
            s, e = rng.choice(spans)
            return data[:s] + rng.choice(_EXTREME_TEXT).encode() + data[e:]
    b = bytearray(data)
    region = min(n, 1024)
    if region < 8:
        return bytes(b)
    off = rng.randrange(0, region - 8)
    if rng.random() < 0.6:
        off -= off % 4
        endian = "<" if rng.random() < 0.8 else ">"
        struct.pack_into(endian + "I", b, off, rng.choice(_EXTREME_INTS))
    else:
        struct.pack_into("<d", b, off, rng.choice(_EXTREME_DOUBLES))
    return bytes(b)


def _tiff_tag_value_offset(data: bytes, code: int, page: int = 0) -> int | None:
    """Byte offset of the value of tag ``code`` in IFD ``page`` of a classic TIFF
    (the value field itself when the value fits in it)."""
    if data[:4] not in (b"II*\0", b"MM\0*"):
        return None
    e = "<" if data[:2] == b"II" else ">"
    (ifd,) = struct.unpack_from(e + "I", data, 4)
    for _ in range(page):
        (n,) = struct.unpack_from(e + "H", data, ifd)
        (ifd,) = struct.unpack_from(e + "I", data, ifd + 2 + 12 * n)
        if not ifd:
            return None
    (n,) = struct.unpack_from(e + "H", data, ifd)
    sizes = {1: 1, 2: 1, 3: 2, 4: 4, 5: 8, 6: 1, 7: 1, 8: 2, 9: 4, 10: 8, 11: 4, 12: 8}
    for i in range(n):
        tag, typ, count, value = struct.unpack_from(e + "HHII", data, ifd + 2 + 12 * i)
        if tag == code:
            return value if sizes.get(typ, 1) * count > 4 else ifd + 2 + 12 * i + 8
    return None


def _set_tag_int(code: int, page: int, value: int):
    def edit(data: bytes) -> bytes:
        off = _tiff_tag_value_offset(data, code, page)
        return data if off is None else _set_int(data, off, value, ("<" if data[:2] == b"II" else ">") + "I")
    return edit


def _set_double(data: bytes, off: int | None, value: float) -> bytes:
    if off is None:
        return data
    b = bytearray(data)
    struct.pack_into(("<" if data[:2] == b"II" else ">") + "d", b, off, value)
    return bytes(b)


def _set_int(data: bytes, off: int, value: int, fmt: str = "<I") -> bytes:
    b = bytearray(data)
    struct.pack_into(fmt, b, off, value)
    return bytes(b)


def _sub(pattern: bytes, value: bytes, every: bool = False):
    """Replace group 1 of the first (or every) match of ``pattern`` in the header by ``value``."""
    def edit(data: bytes) -> bytes:
        head, tail = data[:65536], data[65536:]
        spans = [m.span(1) for m in re.finditer(pattern, head)][: None if every else 1]
        for s, e in reversed(spans):  # padded with spaces: byte offsets after it stay valid
            head = head[:s] + value.ljust(e - s) + head[e:]
        return head + tail
    return edit


def _gwy_int(key: bytes, value: int):
    def edit(data: bytes) -> bytes:
        i = data.find(key + b"\0i")
        return data if i < 0 else _set_int(data, i + len(key) + 2, value, "<i")
    return edit


_HUGE = b"4000000000"
#: Header-field edits the issue names, by file suffix: (label, edit).
TARGETED: dict[str, list[tuple[str, object]]] = {
    ".ibw": [
        ("noteSize=2^31-1", lambda d: _set_int(d, 12, 0x7FFFFFFF)),
        ("dimLabelsSize[2]=2^31-1", lambda d: _set_int(d, 44, 0x7FFFFFFF)),
        ("wfmSize=-1", lambda d: _set_int(d, 4, 0xFFFFFFFF)),
        ("version=9", lambda d: _set_int(d, 0, 9, "<h")),
    ],
    ".nid": [
        ("GroupCount huge", _sub(rb"GroupCount=(\d+)", _HUGE)),
        ("Gr0-Count huge", _sub(rb"Gr0-Count=(\d+)", _HUGE)),
        ("Points=0", _sub(rb"\nPoints=(\d+)", b"0", True)),
        ("Lines=0", _sub(rb"\nLines=(\d+)", b"0", True)),
        ("Points huge", _sub(rb"\nPoints=(\d+)", _HUGE, True)),
        ("Dim0Range=0", _sub(rb"Dim0Range=([^\r\n]+)", b"0", True)),
        ("Dim0Range=nan", _sub(rb"Dim0Range=([^\r\n]+)", b"nan", True)),
        ("SaveBits=7", _sub(rb"SaveBits=(\d+)", b"7", True)),
    ],
    "nanoscope": [
        ("Samps/line=0", _sub(rb"Samps/line: (\d+)", b"0", True)),
        ("Number of lines=0", _sub(rb"Number of lines: (\d+)", b"0", True)),
        ("Number of lines huge", _sub(rb"Number of lines: (\d+)", _HUGE)),
        ("Scan Size=0", _sub(rb"Scan Size: ([\d.]+)", b"0")),
        ("Data offset huge", _sub(rb"Data offset: (\d+)", _HUGE)),
        ("Data length huge", _sub(rb"Data length: (\d+)", _HUGE, True)),
        ("Bytes/pixel=3", _sub(rb"Bytes/pixel: (\d+)", b"3")),
    ],
    ".mi": [
        ("xPixels=0", _sub(rb"xPixels +(\d+)", b"0")),
        ("yPixels huge", _sub(rb"yPixels +(\d+)", _HUGE)),
        ("xLength=0", _sub(rb"xLength +(\S+)", b"0")),
        ("xLength=nan", _sub(rb"xLength +(\S+)", b"nan")),
    ],
    "wsxm": [
        ("columns=0", _sub(rb"Number of columns: (\d+)", b"0")),
        ("rows huge", _sub(rb"Number of rows: (\d+)", _HUGE)),
        ("X Amplitude=0", _sub(rb"X Amplitude: ([\d.]+)", b"0")),
        ("header size huge", _sub(rb"Image header size: (\d+)", _HUGE)),
        ("Z Amplitude 1e300", _sub(rb"Z Amplitude: ([\d.]+)", b"1e300")),
    ],
    ".jpk": [
        (f"ulength={v}", (lambda v: lambda d: _set_double(d, _tiff_tag_value_offset(d, 32834), v))(v))
        for v in (float("nan"), float("inf"), 5e-324, 1e300, 0.0, -1.0)
    ] + [("ilength huge", _set_tag_int(32838, 0, 0x7FFFFFFF)),
         ("slot count huge", _set_tag_int(32896, 1, 0x7FFFFFFF)),
         ("page-1 width huge", _set_tag_int(256, 1, 0x7FFFFFFF))],
    ".tiff": [
        ("park xres huge", lambda d: _set_int(d, (_tiff_tag_value_offset(d, 50435) or 0) + 100, 0x7FFFFFFF)),
        ("park yres=0", lambda d: _set_int(d, (_tiff_tag_value_offset(d, 50435) or 0) + 104, 0)),
        ("park gain 1e308", lambda d: _set_double(_set_double(d, (_tiff_tag_value_offset(d, 50435) or 0) + 220, 1e308),
                                                  (_tiff_tag_value_offset(d, 50435) or 0) + 228, 1e308)),
        ("park x size nan", lambda d: _set_double(d, (_tiff_tag_value_offset(d, 50435) or 0) + 140, float("nan"))),
        ("width huge", _set_tag_int(256, 0, 0x7FFFFFFF)),
    ],
    ".gwy": [
        ("xres=0", _gwy_int(b"xres", 0)),
        ("xres huge", _gwy_int(b"xres", 0x7FFFFFFF)),
        ("yres=-1", _gwy_int(b"yres", -1)),
    ],
    ".gsf": [
        ("XRes=0", _sub(rb"XRes = (\d+)", b"0")),
        ("YRes huge", _sub(rb"YRes = (\d+)", _HUGE)),
        ("XReal=nan", _sub(rb"XReal = (\S+)", b"nan")),
    ],
    ".txt": [
        ("Width=0", _sub(rb"Width ?: ([\d.]+)", b"0")),
        ("Image Width huge", _sub(rb"Image Width : (\d+)", _HUGE)),
        ("cut to 1 kB", lambda d: d[:1024]),
        ("a height 1.6e299", _sub(rb"\n(-?[\d.]+e[-+]?\d+)\t", b"1.6e+299")),
    ],
}


def _targeted(path: Path) -> list[tuple[str, object]]:
    name = path.name.lower()
    if name.endswith((".di", ".000", ".003", ".spm")):
        return TARGETED["nanoscope"]
    if name.endswith((".stp", ".top")):
        return TARGETED["wsxm"]
    return TARGETED.get(path.suffix.lower(), [])


def _file_cases(path: Path, rng: random.Random, per_file: int) -> list[Case]:
    kinds = ("truncate", "flip", "header")
    src = str(path)
    # Every BUILD_EVERY-th mutation is built (tables at 64²), so header-derived values
    # (pixel size, heights) go through the whole pipeline; the rest are read by ``info``.
    build = ["build", "{file}", "-o", "{out}", "--resolution", "64"]
    out = [Case(f"{path.name}:{kinds[i % 3]}:{i}", build if i % BUILD_EVERY == BUILD_EVERY - 1 else ["info", "{file}", "--json"],
                suffix=path.name, source=src, recipe=f"{kinds[i % 3]}:{rng.randrange(2**32)}") for i in range(per_file)]
    data = path.read_bytes()
    for j, (label, edit) in enumerate(_targeted(path)):
        if edit(data) != data:  # type: ignore[operator]
            out.append(Case(f"{path.name}:field:{label}", ["info", "{file}", "--json"], suffix=path.name, source=src,
                            recipe=f"field:{j}"))
    return out


#: Build-option extremes (each on the small valid reference file): exit 0 or one clear line.
OPTION_EXTREMES: list[list[str]] = [
    ["--pixel-size", v] for v in ("1e-300", "1e-310", "1e300", "1m", "1", "0", "-5nm", "nan", "inf", "5nm,0", "1e-12,1m")
] + [
    ["--period-mean", v] for v in ("230", "0", "-1nm", "1e-300", "1e300", "nan", "inf", "1pm", "1km")
] + [
    ["--period-mean", "230nm", "--period-std", v] for v in ("300nm", "230nm", "-1nm", "1e300", "nan", "inf")
] + [
    ["--layers-sigma", v] for v in ("1e4", "1e6", "1e9", "1e300", "-1", "nan", "inf")
] + [
    ["--coherence-fwhm", v] for v in ("0", "-1um", "1e-300", "1e300", "nan", "1pm")
] + [
    ["--resolution", v] for v in ("0", "-1", "15", "4097", "100000000", "99999999999999999999")
] + [
    ["--medium", v] for v in ("0", "nan", "inf", "-1", "1e300", "vacuum")
] + [
    ["--material-ior", v] for v in ("0", "nan", "inf", "1e300", "-1")
] + [
    ["--channel", "x" * 10000], ["--channel", "\u00b5\u2603\U0001f600"], ["--channel", ""], ["--filter", "bogus"],
    ["--period-mean", "230nm", "--period-std", "0", "--filter", "butterworth", "--layers-sigma", "100",
     "--coherence-fwhm", "100nm", "--medium", "4", "--material-ior", "1"],
    ["--period-mean", "1mm"], ["--coherence-fwhm", "off"], ["--resolution", "4096", "--period-mean", "230nm"],
]


def option_cases(valid_file: Path) -> list[Case]:
    """Every option extreme as a ``build`` of a small valid array."""
    out = []
    for extra in OPTION_EXTREMES:
        argv = ["build", "{file}", "-o", "{out}", "--resolution", "64", *extra]
        if "--pixel-size" not in extra:
            argv += ["--pixel-size", "20nm"]
        out.append(Case("option:" + " ".join(extra), argv, suffix="grating.npy", source=str(valid_file), recipe="copy"))
    return out


def special_cases() -> list[Case]:
    """A FIFO, a device, an empty file, a folder, a missing file."""
    return [
        Case("special:fifo", ["info", "{file}"], None, "scan.gwy", "fifo"),
        Case("special:fifo-build", ["build", "{file}", "-o", "{out}"], None, "scan.ibw", "fifo"),
        Case("special:device", ["info", "/dev/zero"], None, "", "device"),
        Case("special:empty", ["info", "{file}"], "", "scan.gwy", "empty"),
        Case("special:dir", ["info", "{file}"], None, "scan.gwy", "dir"),
        Case("special:missing", ["info", "{file}"], None, "missing.gwy", ""),
    ]


def npy_cases() -> list[Case]:
    """Hand-made damaged ``.npy`` headers: negative shape, garbage, pickle."""
    def npy(header: str) -> bytes:
        h = header.encode("latin-1")
        h += b" " * ((64 - (10 + len(h) + 1) % 64) % 64) + b"\n"
        return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(h)) + h

    bodies = {
        "negative-shape": npy("{'descr': '<f8', 'fortran_order': False, 'shape': (-4, 4), }") + b"\0" * 128,
        "huge-shape": npy("{'descr': '<f8', 'fortran_order': False, 'shape': (4000000000, 4000000000), }"),
        "garbage-header": npy("{'descr': <f8 fortran_order: False, shape: (4, 4) }") + b"\0" * 128,
        "pickle": npy("{'descr': '|O', 'fortran_order': False, 'shape': (2, 2), }") + b"\x80\x04N." * 8,
        "bad-dtype": npy("{'descr': '<c16', 'fortran_order': False, 'shape': (4, 4), }") + b"\0" * 256,
        "huge-header-len": b"\x93NUMPY\x01\x00\xff\xff" + b" " * 100,
    }
    return [Case(f"npy:{k}", ["info", "{file}", "--pixel-size", "5nm"], v.hex(), suffix="scan.npy")
            for k, v in bodies.items()]


def make_cases(seed: int, per_file: int, files: list[Path] | None = None,
               valid_file: Path | None = None) -> list[Case]:
    """All cases, in a fixed order for a given seed."""
    rng = random.Random(seed)
    files = sorted(files if files is not None else real_files())
    cases: list[Case] = []
    for p in files:
        cases += _file_cases(p, rng, per_file)
    cases += special_cases() + npy_cases()
    if valid_file is not None:
        cases += option_cases(valid_file)
    return cases


# ------------------------------------------------------------------------------------- worker
def _materialise(case: Case, work: Path) -> tuple[list[str], Path | None]:
    target = work / (case.suffix or "input")
    if case.special == "fifo":
        os.mkfifo(target)
    elif case.special == "dir":
        target.mkdir()
    else:
        data = case.data()
        if data is not None:
            target.write_bytes(data)
    out = work / "out"
    argv = [a.replace("{file}", str(target)).replace("{out}", str(out)) for a in case.argv]
    return argv, target


def peak_rss_bytes() -> int:
    """This process's peak resident memory: ``VmHWM`` of its own address space.

    (``ru_maxrss`` would do, but Linux carries the forking parent's RSS into a
    child's ``ru_maxrss`` at exec; ``VmHWM`` starts afresh with the new image.)
    """
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # pragma: no cover


def _worker() -> int:
    """Run cases read as JSON lines on stdin; write one JSON result per line."""
    import contextlib
    import io

    resource.setrlimit(resource.RLIMIT_AS, (RLIMIT_AS_BYTES, RLIMIT_AS_BYTES))
    sys.path.insert(0, str(ROOT))
    import _bootstrap

    _bootstrap.load()
    from structcolor.cli import main

    for line in sys.stdin:
        case = Case(**json.loads(line))
        work = Path(tempfile.mkdtemp(prefix="case-", dir=os.environ.get("SCFUZZ_BASE")))
        try:
            argv, _ = _materialise(case, work)
            err, out = io.StringIO(), io.StringIO()
            t0 = time.perf_counter()
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
                try:
                    rc = main(argv)
                except SystemExit as exc:  # argparse
                    rc = exc.code if isinstance(exc.code, int) else 1
                except BaseException:  # noqa: BLE001 - the fuzz records what escapes main
                    import traceback

                    traceback.print_exc(file=err)
                    rc = 1
            seconds = time.perf_counter() - t0
            keep = {(case.suffix or "input")} | ({"out"} if rc == 0 else set())
            left = sorted(q.name for q in work.iterdir() if q.name not in keep)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        rss = peak_rss_bytes()
        sys.__stdout__.write(json.dumps({"name": case.name, "rc": rc, "stderr": err.getvalue(),
                                         "seconds": seconds, "maxrss_bytes": rss, "leftover": left,
                                         "stdout": out.getvalue()[:4096]}) + "\n")
        sys.__stdout__.flush()
    return 0


# ------------------------------------------------------------------------------------- parent
def classify(r: Result) -> Result:
    """Set the verdict: ``read`` | ``clear`` | ``bad`` (with the problems)."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    if r.rc is None:
        r.problems.append(f"hang (> {CASE_TIMEOUT_S:g} s)")
    elif r.rc == 0:
        pass
    elif r.rc != 2:
        r.problems.append(f"exit {r.rc}")
    if r.rc is not None and r.rc != 0 and len(lines) != 1:
        r.problems.append(f"{len(lines)} stderr lines")
    if "Traceback" in r.stderr:
        r.problems.append("traceback")
    if "MemoryError" in r.stderr or "out of memory" in r.stderr:
        r.problems.append("memory")
    if r.rc not in (None, 0) and lines and not lines[0].startswith("structcolor"):
        r.problems.append("line does not start 'structcolor'")
    if r.leftover:
        r.problems.append(f"left behind {r.leftover}")
    if r.maxrss_bytes > PEAK_RSS_BOUND_BYTES:
        r.problems.append(f"peak RSS {r.maxrss_bytes / 2**30:.2f} GiB")
    if r.rc == 0 and r.stdout.lstrip().startswith("{"):
        why = implausible_read(r.stdout)
        if why:
            r.problems.append(f"implausible read: {why}")
    r.verdict = "bad" if r.problems else ("read" if r.rc == 0 else "clear")
    return r


#: Largest |height| a read may show (``precompute.limits.LIMITS["file_height_m"]``, written out: independent).
PLAUSIBLE_HEIGHT_M = 1e3


def implausible_read(stdout: str) -> str:
    """What is wrong with the scan ``info --json`` reported as read ("" when nothing, or not info's JSON)."""
    import math

    try:
        data = json.loads(stdout)
    except ValueError:
        return "stdout is not JSON"
    if not isinstance(data, dict) or "shape" not in data:
        return ""
    rows, cols = data["shape"]
    if rows < 2 or cols < 2:
        return f"a {rows}x{cols} grid"
    for key in ("height_min_m", "height_max_m"):
        v = data.get(key)
        if not isinstance(v, (int, float)) or not math.isfinite(v) or abs(v) > PLAUSIBLE_HEIGHT_M:
            return f"{key} = {v}"
    px = data.get("pixel_size_m") or []
    if len(px) != 2 or not all(isinstance(p, (int, float)) and math.isfinite(p) and p > 0 for p in px):
        return f"pixel size {px}"
    return ""


def _spawn(base: Path) -> subprocess.Popen:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               PYTHONWARNINGS="default", SCFUZZ_BASE=str(base))
    return subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env, bufsize=1)


def run_cases(cases: list[Case], timeout_s: float = CASE_TIMEOUT_S) -> list[Result]:
    """Run the cases one after another in a worker; respawn it after a hang.

    Every case's folder lives in one run folder, removed at the end (a killed
    worker cannot clean up after itself); the worker reports what a case left
    behind in its own folder.
    """
    base = Path(tempfile.mkdtemp(prefix="scfuzz-run-"))
    try:
        return _run_cases(cases, timeout_s, base)
    finally:
        shutil.rmtree(base, ignore_errors=True)


def _run_cases(cases: list[Case], timeout_s: float, base: Path) -> list[Result]:
    results: list[Result] = []
    proc = _spawn(base)
    i = 0
    while i < len(cases):
        case = cases[i]
        assert proc.stdin is not None and proc.stdout is not None
        try:
            proc.stdin.write(json.dumps(asdict(case)) + "\n")
            proc.stdin.flush()
        except BrokenPipeError:
            pass
        ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
        line = proc.stdout.readline() if ready else ""
        if line:
            results.append(classify(Result(**json.loads(line))))
        else:  # hang or a crash of the worker itself
            crashed = proc.poll() is not None
            proc.kill()
            proc.wait()
            results.append(classify(Result(case.name, None if not crashed else -9,
                                           "" if not crashed else "worker died", timeout_s, 0)))
            proc = _spawn(base)
        i += 1
    assert proc.stdin is not None
    proc.stdin.close()
    proc.wait(timeout=60)
    return results


def summarise(results: list[Result]) -> dict[str, object]:
    """Counts and bounds of a run."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024
    return {
        "cases": len(results),
        "reads": sum(r.verdict == "read" for r in results),
        "clear_errors": sum(r.verdict == "clear" for r in results),
        "bad": sum(r.verdict == "bad" for r in results),
        "tracebacks": sum("traceback" in r.problems for r in results),
        "hangs": sum(r.rc is None for r in results),
        "memory_errors": sum("memory" in r.problems for r in results),
        "max_case_seconds": max((r.seconds for r in results if r.rc is not None), default=0.0),
        "peak_rss_bytes_children": children,
        "peak_rss_bytes_worker_vmhwm": max((r.maxrss_bytes for r in results), default=0),
        "rlimit_as_bytes": RLIMIT_AS_BYTES,
        "peak_rss_bound_bytes": PEAK_RSS_BOUND_BYTES,
        "case_timeout_s": CASE_TIMEOUT_S,
        "failures": [{"name": r.name, "problems": r.problems, "stderr": r.stderr[-400:]}
                     for r in results if r.verdict == "bad"],
    }


def valid_grating(path: Path) -> Path:
    """A small 64x64 sinusoidal grating (.npy, metres) for the option extremes."""
    import numpy as np

    y, x = np.mgrid[0:64, 0:64]
    np.save(path, 20e-9 * np.sin(2 * np.pi * x * 20e-9 / 230e-9))
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--seed", type=int, default=18)
    ap.add_argument("--per-file", type=int, default=300, help="mutations per real file (300 → ≈9,300 cases)")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    ap.add_argument("--out", type=Path, help="write the summary JSON here")
    a = ap.parse_args(argv)
    if a.worker:
        return _worker()
    tmp = Path(tempfile.mkdtemp(prefix="scfuzz-ref-"))
    try:
        cases = make_cases(a.seed, a.per_file, valid_file=valid_grating(tmp / "grating.npy"))
        t0 = time.perf_counter()
        results = run_cases(cases)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    summary = summarise(results)
    summary["seed"], summary["per_file"], summary["wall_s"] = a.seed, a.per_file, time.perf_counter() - t0
    text = json.dumps(summary, indent=1)
    if a.out:
        a.out.write_text(text)
    if a.json:
        print(text)
    else:
        for k, v in summary.items():
            if k != "failures":
                print(f"{k}: {v}")
        for f in summary["failures"]:
            print(f"BAD {f['name']}: {', '.join(f['problems'])}: {f['stderr'].strip().splitlines()[-1:] }")
    return 0 if summary["bad"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
