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

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..errors import UserError, library_logs_captured
from ..heightfield import HeightField

#: Loggers of the reader libraries: their warnings about damaged files are captured, not printed.
THIRD_PARTY_LOGGERS = ("tifffile", "h5py")

__all__ = ["Reader", "register", "read_scan", "READERS", "supported_suffixes", "list_channels"]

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
    p = Path(path)
    if not p.exists():
        raise UserError(f"{p}: no such file")
    if p.is_dir():
        raise UserError(f"{p}: is a folder, not a scan file")
    if not os.access(p, os.R_OK):
        raise UserError(f"{p}: not readable (permission denied)")
    return p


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
        Unreadable, truncated or unknown file, missing channel, no pixel size.
    """
    p = _check_path(path)
    reader = _find_reader(p)
    try:
        with library_logs_captured(*THIRD_PARTY_LOGGERS):  # their warnings do not reach the terminal
            return reader.read(p, channel=channel, pixel_size_m=pixel_size_m)
    except UserError:
        raise
    except (OSError, ValueError, KeyError, IndexError, EOFError, TypeError) as exc:
        # Third-party readers raise all sorts on damaged files; the user needs one line.
        raise UserError(f"{p.name}: cannot read as {reader.name} ({type(exc).__name__}: {exc})") from exc


def list_channels(path: str | os.PathLike) -> list[str]:
    """Channel names in a file (one entry for single-channel formats)."""
    p = _check_path(path)
    reader = _find_reader(p)
    with library_logs_captured(*THIRD_PARTY_LOGGERS):
        if reader.channels is None:
            return [reader.read(p).channel]
        return reader.channels(p)


# Each module registers its readers; the order of lookup is PRIORITY above.
from . import gwy, gsf, ibw, nanoscope, tiff, jpk_hdf5, wsxm, nid, mi, ascii_matrix  # noqa: E402,F401
from . import mdt, sur, sxm, x3p  # noqa: E402,F401
from . import arrays  # noqa: E402,F401  (registers .npy, text, TIFF arrays; last-resort suffixes)
