"""Crash-safe writes: one file (temporary sibling, fsync, rename) and one folder (locked swap with recovery).

Every writer of the project goes through :func:`atomic_file` (or
:func:`atomic_write`) for a file and :func:`replace_folder` for a folder, so
a kill at any point leaves the old content or the new one, never a half one.

Folder protocol for ``out`` (all under an exclusive lock, :func:`folder_lock`)::

    0  recover: a leftover ``.out.old`` with no ``out`` is moved back (a kill
       between the two renames); with ``out`` present it is deleted; every
       ``.out.tmp-*`` is deleted (a kill while filling it); the older
       protocol's ``.out.old-<pid>`` counts as ``.out.old``
    1  fill ``.out.tmp-<pid>-<token>`` and fsync each file
    2  rename ``out`` -> ``.out.old``            (only when replacing)
    3  rename ``.out.tmp-…`` -> ``out``
    4  delete ``.out.old``

Readers call :func:`recover_folder` when ``out`` is missing, so a kill between
2 and 3 costs nothing but the interrupted build.  Temporary names are made
with :func:`os.mkdir` / ``O_CREAT`` at mode 0o777 / 0o666, so folders and
files get the user's umask (``mkdtemp``/``mkstemp`` would force 0o700/0o600).

Fault injection (tests): ``STRUCTCOLOR_KILL_AT=<step>`` makes the process
``os._exit(137)`` when it reaches that step (see :data:`FOLDER_STEPS`).
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path

__all__ = [
    "atomic_file",
    "atomic_write",
    "folder_lock",
    "recover_folder",
    "replace_folder",
    "fault_point",
    "FOLDER_STEPS",
    "KILL_ENV",
]

KILL_ENV = "STRUCTCOLOR_KILL_AT"
#: Named points of :func:`replace_folder` where a test can kill the process.
#: ``file:<name>`` points (after each file the filler writes) come between
#: ``filling`` and ``filled``.
FOLDER_STEPS = ("locked", "recovered", "filling", "filled", "old-moved", "new-moved", "old-removed")


def fault_point(step: str) -> None:
    """Die here, as ``kill -9`` would, when the environment asks for it (tests only)."""
    if os.environ.get(KILL_ENV) == step:
        os._exit(137)


def _fsync_dir(path: Path) -> None:
    """Make a rename in ``path`` durable (no-op where directories cannot be opened, e.g. Windows)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_file(path: Path) -> None:
    try:
        with open(path, "rb") as f:
            os.fsync(f.fileno())
    except OSError:  # Windows cannot fsync a read-only handle; the rename still orders the write
        pass


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary sibling of ``path`` to write; on success fsync and rename it over ``path``.

    ``suffix`` ends the temporary name (writers such as PIL pick the format
    from it).  On an exception the temporary file is removed and ``path`` is
    untouched.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}{suffix}")
    os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))  # umask applies
    try:
        yield tmp
        _fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def atomic_write(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write ``data`` (text is UTF-8) to ``path`` atomically; returns ``path``."""
    path = Path(path)
    blob = data.encode("utf-8") if isinstance(data, str) else data
    with atomic_file(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(blob)
    return path


@contextlib.contextmanager
def folder_lock(out: str | os.PathLike, shared: bool = False) -> Iterator[None]:
    """Lock for replacing the folder ``out`` (exclusive) or reading it (``shared``); waits for the holder.

    POSIX: ``flock`` on the parent folder itself (nothing is left behind; the
    writes of other folders in the same parent wait too, a matter of
    milliseconds); readers share the lock, so a reader never sees a folder
    half-way through a swap.  Windows: ``msvcrt.locking`` on ``.out.lock``
    beside it, for writers only.  The lock dies with its process, so a killed
    build never blocks the next.  ``flock`` locks are per open file: a
    process holding the shared lock must not ask for the exclusive one.
    """
    out = Path(out)
    if shared:
        try:
            import fcntl
        except ImportError:  # Windows: readers do not lock
            yield
            return
        try:
            fd = os.open(out.parent, os.O_RDONLY)
        except OSError:  # no parent folder (nothing to read) or not ours to open
            yield
            return
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_SH)
            except OSError:  # no flock on folders here: read unlocked (writers use a lock file)
                pass
            yield
        finally:
            os.close(fd)
        return
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # Windows: directories cannot be opened; a lock file
        import msvcrt

        fd = os.open(out.with_name(f".{out.name}.lock"), os.O_CREAT | os.O_RDWR, 0o666)
        try:
            while True:
                try:
                    msvcrt.locking(fd, msvcrt.LK_LOCK, 1)
                    break
                except OSError:  # LK_LOCK gives up after ~10 s: keep waiting
                    continue
            yield
        finally:
            os.close(fd)
        return
    fd = os.open(out.parent, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:  # a file system without flock on folders (some network mounts): a lock file
            os.close(fd)
            fd = os.open(out.with_name(f".{out.name}.lock"), os.O_CREAT | os.O_RDWR, 0o666)
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def _old(out: Path) -> Path:
    return out.with_name(f".{out.name}.old")


def _recover_locked(out: Path) -> None:
    old = _old(out)
    # Before this protocol a build named its old copy ``.out.old-<pid>``: treat the newest as ours.
    legacy = sorted(out.parent.glob(f".{out.name}.old-*"), key=lambda p: p.stat().st_mtime)
    for stale in legacy[:-1]:
        shutil.rmtree(stale, ignore_errors=True)
    if legacy and not old.exists():
        os.replace(legacy[-1], old)
    elif legacy:
        shutil.rmtree(legacy[-1], ignore_errors=True)
    if old.exists():
        if out.exists():
            shutil.rmtree(old, ignore_errors=True)  # killed after the new folder was in place
        else:
            os.replace(old, out)  # killed between the renames: the old tables come back
            _fsync_dir(out.parent)
    for stale in out.parent.glob(f".{out.name}.tmp-*"):
        shutil.rmtree(stale, ignore_errors=True)  # a dead build's half-filled folder


def recover_folder(out: str | os.PathLike) -> None:
    """Finish or undo a replacement a killed process left (see the module docstring)."""
    out = Path(out)
    if not out.parent.is_dir():
        return
    leftovers = (f".{out.name}.tmp-*", f".{out.name}.old-*")
    if not _old(out).exists() and not any(p for pat in leftovers for p in out.parent.glob(pat)):
        return
    with folder_lock(out):
        _recover_locked(out)


def replace_folder(
    out: str | os.PathLike,
    fill: Callable[[Path], None],
    check_existing: Callable[[Path], None] | None = None,
) -> Path:
    """Create or replace the folder ``out`` with what ``fill(tmp)`` writes into an empty folder.

    ``fill`` writes files into ``tmp`` (it may call :func:`fault_point` with
    ``"file:<name>"`` after each).  Concurrent callers for the same ``out``
    take turns; the last one's folder wins, complete.  ``check_existing(out)``
    runs under the lock when ``out`` exists and may raise to refuse replacing
    it (e.g. a folder that is not ours).  Returns ``out`` resolved.
    """
    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    with folder_lock(out):
        fault_point("locked")
        _recover_locked(out)
        fault_point("recovered")
        if check_existing is not None and (out.exists() or out.is_symlink()):
            check_existing(out)
        tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}")
        os.mkdir(tmp, 0o777)  # umask applies
        try:
            fault_point("filling")
            fill(tmp)
            for f in tmp.iterdir():
                _fsync_file(f)
            _fsync_dir(tmp)
            fault_point("filled")
            if out.exists() or out.is_symlink():
                os.replace(out, _old(out))
                _fsync_dir(out.parent)
                fault_point("old-moved")
            os.replace(tmp, out)
            _fsync_dir(out.parent)
            fault_point("new-moved")
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            if not out.exists() and _old(out).exists():
                os.replace(_old(out), out)
            raise
        shutil.rmtree(_old(out), ignore_errors=True)
        fault_point("old-removed")
    return out
