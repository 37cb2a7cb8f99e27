"""Range checks for options and parameters: one line naming the parameter and what is wrong.

Used by the command line (render, brdf, demo) and wherever a number comes
from a user; pure Python, no NumPy needed.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

from .errors import UserError

__all__ = ["check_number", "check_output_file", "check_folder_target", "is_finite_number"]


def is_finite_number(v: object) -> bool:
    """True for a finite int or float that is not a bool (a JSON value read from a manifest)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _fmt(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def check_number(
    value: str | float | int,
    name: str,
    lo: float | None = None,
    hi: float | None = None,
    *,
    integer: bool = False,
    lo_open: bool = False,
    unit: str = "",
) -> float | int:
    """``value`` (text or number) as a finite number within ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``).

    Raises
    ------
    UserError
        ``"{name}: ..."`` when it is not a number, not finite, not whole
        (``integer``) or out of range; the message gives the range.
    """
    text = str(value).strip()
    try:
        x = float(text) if not isinstance(value, (int, float)) or isinstance(value, bool) else float(value)
    except ValueError:
        raise UserError(f"{name}: '{text}' is not a number") from None
    if not math.isfinite(x):
        raise UserError(f"{name}: {text} must be a finite number")
    if integer:
        if x != math.floor(x):
            raise UserError(f"{name}: {text} must be a whole number")
    u = f" {unit}" if unit else ""
    below = lo is not None and (x <= lo if lo_open else x < lo)
    above = hi is not None and x > hi
    if below or above:
        if lo is not None and hi is not None:
            rng = f"{'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}]"
            raise UserError(f"{name}: {text}{u} is outside {rng}")
        if below:
            raise UserError(f"{name}: {text}{u} must be {'>' if lo_open else '>='} {_fmt(lo)}")
        raise UserError(f"{name}: {text}{u} must be <= {_fmt(hi)}")
    return int(x) if integer else x


def _exists(p: Path, name: str) -> bool:
    """``p.exists()``, with the system's refusal (name too long, permission) as one line naming ``name``."""
    try:
        os.stat(p)
    except (FileNotFoundError, NotADirectoryError):
        return False
    except OSError as exc:
        from .errors import os_error_cause

        raise UserError(f"{name}: '{p}': {os_error_cause(exc)}") from None
    return True


def _first_existing(path: Path, name: str = "path") -> Path:
    p = path
    while not _exists(p, name) and p != p.parent:
        p = p.parent
    return p


#: What a writer adds to a name for its temporary sibling (``.NAME.tmp-PID-TOKEN.SUFFIX``).
_TEMP_NAME_EXTRA = 40
#: A Windows drive path (``Z:\r.png``, ``C:/out``): on other systems it names a file in the current folder.
_DRIVE = re.compile(r"^[A-Za-z]:[\\/]")


def _check_names(p: Path, name: str) -> None:
    """Refuse a path the file system will refuse (a part, or the whole, too long) or a foreign drive path."""
    if os.name != "nt" and _DRIVE.match(str(p)):
        raise UserError(f"{name}: '{p}' is a Windows path; give a path of this system")
    try:
        name_max = os.pathconf(_first_existing(p.parent, name), "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = 255
    for part in p.parts:
        if len(os.fsencode(part)) + _TEMP_NAME_EXTRA > name_max:
            raise UserError(f"{name}: '{part[:40]}…' is too long a name ({len(os.fsencode(part))} bytes; "
                            f"at most {name_max - _TEMP_NAME_EXTRA} here)")
    if len(os.fsencode(os.path.abspath(p))) + _TEMP_NAME_EXTRA > 4096:
        raise UserError(f"{name}: the path is too long ({len(os.fsencode(os.path.abspath(p)))} bytes)")


def _probe_writable(folder: Path, target: Path, name: str) -> None:
    """Make and remove an empty folder in ``folder``: the one proof that files can be made there.

    ``os.access`` says yes to root everywhere and knows nothing of read-only or
    virtual file systems (``/proc``); nothing is left behind.
    """
    import secrets

    probe = folder / f".structcolor-probe-{os.getpid()}-{secrets.token_hex(4)}"
    try:
        os.mkdir(probe)
    except OSError as exc:
        from .errors import os_error_cause

        raise UserError(f"{name}: cannot create '{target}' in '{folder}' ({os_error_cause(exc)})") from None
    try:
        os.rmdir(probe)
    except OSError:
        pass


def check_folder_target(path: str | os.PathLike, name: str, _for: Path | None = None) -> Path:
    """A folder we may create or write into: an existing folder we can write, or creatable under one.

    Checked before any work: the names' lengths, that the nearest existing folder
    can hold a new entry (a probe folder made and removed), a foreign drive path.
    """
    p = Path(path).expanduser()
    _check_names(p, name)
    if _exists(p, name):
        if not p.is_dir():
            raise UserError(f"{name}: '{p}' is a file, not a folder")
        if not os.access(p, os.W_OK | os.X_OK):
            raise UserError(f"{name}: cannot write in '{p}' (permission denied)")
        _probe_writable(p, _for or p, name)
        return p
    base = _first_existing(p.parent, name)
    if not base.is_dir():
        raise UserError(f"{name}: cannot create '{p}': '{base}' is a file")
    if not os.access(base, os.W_OK | os.X_OK):
        raise UserError(f"{name}: cannot create '{p}' in '{base}' (permission denied)")
    _probe_writable(base, _for or p, name)
    return p


def check_output_file(path: str | os.PathLike, name: str, suffixes: tuple[str, ...]) -> Path:
    """An output file path we can write: a known suffix, not a folder, its folder writable or creatable."""
    p = Path(path).expanduser()
    if p.suffix.lower() not in suffixes:
        raise UserError(f"{name}: '{path}' must end in {' or '.join(suffixes)}")
    _check_names(p, name)
    if p.is_dir():
        raise UserError(f"{name}: '{path}' is a folder; give a file name ending in {' or '.join(suffixes)}")
    if _exists(p, name) and not os.access(p, os.W_OK):
        raise UserError(f"{name}: cannot overwrite '{path}' (permission denied)")
    check_folder_target(p.parent if str(p.parent) else Path("."), name, _for=p)
    return p
