"""Readers for AFM instrument files: one module per format, one registry.

:func:`read_scan` picks the reader by file signature (magic bytes) first and by
suffix second, and returns a :class:`~precompute.heightfield.HeightField` with
heights in metres and the pixel size per axis taken from the file.

A reader module defines ``read(path, channel=None, pixel_size_m=None) ->
HeightField`` and registers itself with :func:`register`.  Every failure that
is the file's fault raises :class:`~precompute.errors.UserError` whose message
starts with the file name.
"""

from __future__ import annotations

import contextlib
import os
import re
import stat
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UserError, library_logs_captured, os_error_cause, os_errors_named
from ..heightfield import HeightField, check_plausible_scan

#: Loggers of the reader libraries: their warnings about damaged files are captured, not printed.
THIRD_PARTY_LOGGERS = ("tifffile", "h5py", "igor2", "gwyfile")

__all__ = ["Reader", "register", "read_scan", "READERS", "supported_suffixes", "list_channels", "check_heights",
           "height_channels", "not_heights", "NOT_HEIGHT_WORDS"]

ReadFunc = Callable[..., HeightField]


@dataclass(frozen=True)
class Reader:
    """A format: its name, suffixes, signature test and read function."""

    name: str
    suffixes: tuple[str, ...]
    read: ReadFunc
    sniff: Callable[[bytes], bool] | None = None
    channels: Callable[[Path], list[str]] | None = None
    description: str = ""


READERS: list[Reader] = []

#: Largest file read: a 6000² float64 scan is 288 MB; text exports take ~3x that.
MAX_FILE_BYTES = 2 * 1024**3


def register(reader: Reader) -> Reader:
    """Add a reader to the registry (module import time)."""
    READERS.append(reader)
    return reader


def supported_suffixes() -> list[str]:
    """Every suffix some reader accepts (for the add-on's file browser)."""
    out: list[str] = []
    for r in READERS:
        out.extend(s for s in r.suffixes if s not in out)
    return out


#: Signature priority, explicit (not the import order): specific containers and
#: magic numbers first, headers that a generic text could imitate later, plain
#: arrays last.  A reader not named here comes after all that are.
PRIORITY: tuple[str, ...] = (
    "gwy", "gsf", "ibw", "nanoscope", "tiff", "h5-jpk", "wsxm", "nid", "mi",
    "mdt", "sxm", "sur", "x3p",
    "gwyddion-txt", "xei-txt",
    "npy", "text",
)


def _ordered() -> list[Reader]:
    rank = {n: i for i, n in enumerate(PRIORITY)}
    return sorted(READERS, key=lambda r: rank.get(r.name, len(PRIORITY)))


def _find_reader(path: Path) -> Reader:
    with open(path, "rb") as f:
        head = f.read(4096)
    if not head:
        raise UserError(f"{path.name}: the file is empty")
    readers = _ordered()
    for r in readers:
        if r.sniff is not None and r.sniff(head):
            return r
    name = path.name.lower()
    for r in readers:
        if any(name.endswith(s) for s in r.suffixes):
            return r
    raise UserError(
        f"{path.name}: unknown file format (supported: {', '.join(supported_suffixes())})"
    )


def _check_path(path: str | os.PathLike) -> Path:
    """The path as a readable regular file, refused at once otherwise.

    Checked with ``stat`` before anything opens it: opening a FIFO blocks until
    a writer comes, and a device such as ``/dev/zero`` never ends.
    """
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise UserError(f"{p}: no such file") from None
    except OSError as exc:
        raise UserError(f"{p}: cannot access ({os_error_cause(exc)})") from None
    if stat.S_ISDIR(st.st_mode):
        raise UserError(f"{p}: is a folder, not a scan file")
    if not stat.S_ISREG(st.st_mode):
        kind = "a FIFO (named pipe)" if stat.S_ISFIFO(st.st_mode) else (
            "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else "a socket or special file")
        raise UserError(f"{p}: is {kind}, not a regular scan file")
    if st.st_size > MAX_FILE_BYTES:
        raise UserError(
            f"{p.name}: the file is {st.st_size / 2**30:.1f} GiB, more than the {MAX_FILE_BYTES / 2**30:.0f} GiB "
            "a scan of at most 6000x6000 pixels needs (not a scan, or crop it first)"
        )
    if not os.access(p, os.R_OK):
        raise UserError(f"{p}: not readable (permission denied)")
    return p


@contextlib.contextmanager
def _quiet_numbers():
    """Overflow to ``inf`` in a damaged file's scaling is handled (masked or refused), not printed;
    the parsers' own log lines are collected, not printed (the error line says what went wrong)."""
    with library_logs_captured(*THIRD_PARTY_LOGGERS), warnings.catch_warnings(), \
            np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        yield


def _call(reader: Reader, p: Path, func: Callable[..., object], *args: object, **kw: object):
    """Run a reader function; anything it raises on a damaged file becomes one line."""
    try:
        with _quiet_numbers():
            return func(p, *args, **kw)
    except UserError:
        raise
    except MemoryError as exc:
        raise UserError(f"{p.name}: {reader.name}: cannot read (out of memory: the header declares "
                        "more data than fits; the file is damaged)") from exc
    except RecursionError as exc:
        raise UserError(f"{p.name}: {reader.name}: cannot read (nesting too deep; the file is damaged)") from exc
    except OSError as exc:  # the system's refusal (I/O error, permission), not the file's damage
        raise UserError(f"{p}: cannot read ({os_error_cause(exc)})") from exc
    except Exception as exc:  # noqa: BLE001 - third-party parsers raise anything on damage
        text = " ".join(str(exc).split())[:120]
        raise UserError(f"{p.name}: {reader.name}: cannot read ({type(exc).__name__}: {text}); "
                        "the file is truncated or corrupted") from exc


def read_scan(
    path: str | os.PathLike,
    channel: str | None = None,
    pixel_size_m: tuple[float, float] | float | None = None,
) -> HeightField:
    """Read a scan file into a height-field in metres.

    Parameters
    ----------
    path
        The instrument file.
    channel
        Channel name (case-insensitive); default: the height/topography channel.
    pixel_size_m
        Pixel size ``(dy, dx)`` or one value, metres; required for plain arrays
        (``.npy``, text, TIFF without calibration), overrides nothing in files
        that carry their own calibration unless the file has none.

    Raises
    ------
    UserError
        Unreadable, truncated or unknown file, missing channel, no pixel size;
        an implausible result (:func:`~precompute.heightfield.check_plausible_scan`).
    """
    p = _check_path(path)
    with os_errors_named(p, "read"):
        reader = _find_reader(p)
    hf = _call(reader, p, reader.read, channel=channel, pixel_size_m=pixel_size_m)
    check_plausible_scan(hf)  # what info shows, build would accept as a scan
    return hf


#: Words in a channel's name that say it holds no heights, whatever unit its file gives it (an Igor
#: wave's layers share one unit tag, metres for the phase too).
NOT_HEIGHT_WORDS: tuple[str, ...] = ("phase", "amplitude", "deflection", "error", "friction", "current",
                                     "userin", "potential", "adhesion", "stiffness")


def _words(name: str) -> list[str]:
    return re.findall(r"[a-z]+", name.lower())


def not_heights(hf: HeightField) -> str | None:
    """Why the channel read into ``hf`` holds no heights (its unit, or what its name says), else None."""
    from ._common import length_unit_m

    unit = (hf.metadata or {}).get("z_unit")
    if unit and length_unit_m(str(unit)) is None:
        return f"its unit is '{unit}', not a length"
    words = _words(hf.channel or "")
    for w in NOT_HEIGHT_WORDS:
        if any(x == w or (x.startswith(w) and x[len(w):] in ("retrace", "trace")) for x in words):
            return f"it is {'an' if w[0] in 'aeiou' else 'a'} {w} channel"
    return None


def height_channels(names: list[str]) -> list[str]:
    """The names among ``names`` that read as height channels (:data:`._common.HEIGHT_NAMES`, by prefix)."""
    from ._common import HEIGHT_NAMES

    out = []
    for n in names:
        low = " ".join(n.lower().replace("_", " ").split())
        if any(w.startswith(x) for x in NOT_HEIGHT_WORDS for w in _words(low)):
            continue
        if any(low == c or (low.startswith(c) and (len(c) > 1 or not low[1:2].isalpha())) for c in HEIGHT_NAMES):
            out.append(n)
    return out


def check_heights(hf: HeightField, channels: list[str] | None = None) -> None:
    """Refuse a channel that holds no heights, in one line naming the file's height channels.

    Raises
    ------
    UserError
        ``"<file>: channel '<name>' holds no heights (<why>); its height channels: <names>"``.
    """
    why = not_heights(hf)
    if why is None:
        return
    name = Path(hf.source).name if hf.source else hf.format
    heights = height_channels(list(channels or []))
    tail = (f"pick one of its height channels: {', '.join(heights)}" if heights
            else "the file names no height channel; pick the channel that holds the topography")
    raise UserError(f"{name}: channel '{hf.channel}' holds no heights ({why}); {tail}")


def list_channels(path: str | os.PathLike) -> list[str]:
    """Channel names in a file (one entry for single-channel formats)."""
    p = _check_path(path)
    with os_errors_named(p, "read"):
        reader = _find_reader(p)
    if reader.channels is None:
        return [_call(reader, p, reader.read).channel]
    return _call(reader, p, reader.channels)


# Each module registers its readers; the order of lookup is PRIORITY above.
from . import gwy, gsf, ibw, nanoscope, tiff, jpk_hdf5, wsxm, nid, mi, ascii_matrix  # noqa: E402,F401
from . import mdt, sur, sxm, x3p  # noqa: E402,F401
from . import arrays  # noqa: E402,F401  (registers .npy, text, TIFF arrays; last-resort suffixes)
