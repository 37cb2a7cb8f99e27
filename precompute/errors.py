"""User-facing errors of the precompute.

A :class:`UserError` is bad input (a file, an option, a parameter): the command
line prints its message on one line and exits with status 2, the add-on shows it
as a report.  Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

__all__ = ["UserError"]


class UserError(ValueError):
    """Bad input, described in one line that names the file or parameter."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))
