"""User-facing errors of the precompute.

A :class:`UserError` is bad input (a file, an option, a parameter): the command
line prints its message on one line and exits with status 2, the add-on shows it
as a report.  Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import contextlib
import errno
import os
import sys
import tempfile
import threading
from collections.abc import Iterator

__all__ = ["UserError", "native_output_captured", "library_logs_captured", "os_error_cause", "os_error_line", "errno_from_text",
           "os_errors_named"]


class UserError(ValueError):
    """Bad input, described in one line that names the file or parameter."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


#: What the system said, in the words a user acts on (errno -> cause).
_CAUSES = {
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.ENOENT: "no such file or folder",
    errno.ENOTDIR: "a part of the path is not a folder",
    errno.EISDIR: "it is a folder",
    errno.ENAMETOOLONG: "name too long",
    errno.ENOSPC: "disk full",
    errno.EDQUOT: "disk quota exceeded",
    errno.EFBIG: "file too large: the file-size limit (ulimit -f) or the file system's",
    errno.EIO: "I/O error",
    errno.EROFS: "read-only file system",
    errno.ELOOP: "too many levels of symbolic links",
    errno.EXDEV: "it is on another file system",
    errno.EMFILE: "too many open files",
    errno.ENXIO: "no such device",
    errno.EINVAL: "invalid argument (not a path this file system accepts)",
}


def os_error_cause(exc: OSError) -> str:
    """The cause of an OS error in words (``disk full``, ``permission denied``, ``name too long`` …)."""
    cause = _CAUSES.get(exc.errno or -1)
    if cause is None:
        cause = exc.strerror or " ".join(str(exc).split()) or type(exc).__name__
    return cause


def errno_from_text(text: str) -> int:
    """The errno whose standard message a library put in its own error text (0 if none)."""
    low = text.lower()
    for code in _CAUSES:
        if os.strerror(code).lower() in low:
            return code
    return errno.EIO if "write" in low or "read" in low else 0


def os_error_line(exc: OSError, path: object = None, action: str = "") -> str:
    """One line for an OS error: the path (the error's own, else ``path``), what failed and the cause.

    ``action`` is what was tried (``"write"``, ``"read"``); the error's own file name wins
    over ``path`` since it names the exact file the system refused.
    """
    where = exc.filename if exc.filename not in (None, "") else path
    what = f"cannot {action} ({os_error_cause(exc)})" if action else os_error_cause(exc)
    return f"{where}: {what}" if where not in (None, "") else what


@contextlib.contextmanager
def os_errors_named(path: object, action: str) -> Iterator[None]:
    """Turn an :class:`OSError` inside the block into a :class:`UserError` naming ``path`` and the cause.

    For writers that lose the file name (an image library, ``os.write``): ``slice`` under a full
    disk said only "File too large".
    """
    try:
        yield
    except OSError as exc:
        if isinstance(exc, (BrokenPipeError, InterruptedError)):
            raise
        where = path if exc.filename in (None, "") or action == "write" else exc.filename
        raise UserError(f"{where}: cannot {action} ({os_error_cause(exc)})") from exc


#: fds 1 and 2 are process-wide: one capture at a time (the add-on reads tables from a worker thread too),
#: or a second capture would save the first one's sink as "the terminal" and never give it back.
_CAPTURE_LOCK = threading.RLock()


class CapturedOutput:
    """Text a native library printed while :func:`native_output_captured` was active."""

    text: str = ""


def _flush() -> None:
    for stream in (sys.stdout, sys.stderr):  # None in some embedded interpreters
        try:
            if stream is not None:
                stream.flush()
        except (OSError, ValueError):
            pass


@contextlib.contextmanager
def native_output_captured() -> Iterator[CapturedOutput]:
    """Route what C/C++ libraries print on fds 1 and 2 (e.g. OpenEXR's warnings) into ``.text``.

    Python-level ``sys.stdout``/``sys.stderr`` are captured too (some bindings
    print through them).  The text is for the one-line error that follows a
    failure; on success it is dropped.  Streams are flushed first so nothing
    printed before is swallowed.
    """
    import io

    out = CapturedOutput()
    py = io.StringIO()  # bindings that print through Python's sys.stdout (pybind11's py::print)
    with _CAPTURE_LOCK, tempfile.TemporaryFile() as sink:
        _flush()
        saved = [os.dup(1), os.dup(2)]
        try:
            os.dup2(sink.fileno(), 1)
            os.dup2(sink.fileno(), 2)
            with contextlib.redirect_stdout(py), contextlib.redirect_stderr(py):
                yield out
        finally:
            _flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            sink.seek(0)
            out.text = (py.getvalue() + sink.read().decode("utf-8", "replace")).strip()


@contextlib.contextmanager
def library_logs_captured(*loggers: str) -> Iterator[list[str]]:
    """Collect what third-party ``logging`` loggers (e.g. ``tifffile``) emit, instead of printing it.

    Yields the list of messages; the one-line error that follows a failure
    may quote them.  The loggers' handlers and propagation are restored after.
    """
    import logging

    messages: list[str] = []

    class _Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            messages.append(record.getMessage())

    handler = _Collect(logging.WARNING)
    saved = []
    for name in loggers:
        log = logging.getLogger(name)
        saved.append((log, log.propagate))
        log.addHandler(handler)
        log.propagate = False
    try:
        yield messages
    finally:
        for log, propagate in saved:
            log.removeHandler(handler)
            log.propagate = propagate
