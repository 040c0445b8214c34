"""User-facing errors.

Every problem with a user's input is raised as :class:`LookaroundError` with a one-line message
that names the file, topic or field and says what to do. The CLI prints it without a traceback
(unless ``--debug``) and exits non-zero.
"""

from __future__ import annotations


class LookaroundError(Exception):
    """A problem the user can fix (bad input, missing file, wrong option).

    Args:
        message: One line naming the file/topic/field at fault and what to do about it.
        exit_code: Process exit code the CLI uses (default 2).
    """

    def __init__(self, message: str, exit_code: int = 2) -> None:
        super().__init__(message)
        self.exit_code = exit_code


class InputError(LookaroundError):
    """The input file, folder or log cannot be used as it is."""


class OutputExistsError(LookaroundError):
    """The output exists and ``--overwrite`` was not given."""
