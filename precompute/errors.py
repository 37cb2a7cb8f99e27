"""User-facing errors of the precompute.

A :class:`UserError` is bad input (a file, an option, a parameter): the command
line prints its message on one line and exits with status 2, the add-on shows it
as a report.  Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import threading
from collections.abc import Iterator

__all__ = ["UserError", "native_output_captured", "library_logs_captured"]


class UserError(ValueError):
    """Bad input, described in one line that names the file or parameter."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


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
