"""The one exception type somgen raises for bad input, formatted for the CLI's one-line errors.

Library messages speak Python: they name parameters (``pass overwrite=True``, ``give e.g. jobs=2``,
``raise `max_memory```), never CLI flags. An error lists the parameters its message names in
``params``; the CLI renders those spellings as its flags (``--overwrite``, ``--jobs 2``,
``--max-memory``: :func:`somgen.translate.cli_line`).
"""
from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

#: How many items (failures, missing things) a message names before ``and N more``.
SHOWN = 5


def first_of(items: Sequence[str], limit: int = SHOWN, sep: str = "; ") -> str:
    """The first ``limit`` of ``items`` joined by ``sep``, then ``and N more`` for the rest (one message
    format for every list of failures or missing things)."""
    shown = sep.join(items[:limit])
    return shown + (f" and {len(items) - limit} more" if len(items) > limit else "")


class SomgenError(Exception):
    """A problem with an input the user can fix.

    The CLI prints it as ``somgen: error: <file>: <what>; <what to do>`` and exits with status 1.
    """

    def __init__(self, path: str | os.PathLike | None, what: str, todo: str | None = None,
                 params: tuple[str, ...] = ()) -> None:
        self.path = None if path is None else os.fspath(path)
        self.what = what
        self.todo = todo
        #: The parameters the message names (``name=value``, ``name=True`` or `` `name` ``), for the CLI's flags.
        self.params = tuple(params)
        super().__init__(self.line())

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle by the fields, so an error raised in a worker process reaches the parent intact."""
        return (type(self), (self.path, self.what, self.todo, self.params))

    def line(self) -> str:
        """The message without the ``somgen: error:`` prefix."""
        parts = f"{self.path}: {self.what}" if self.path else self.what
        return f"{parts}; {self.todo}" if self.todo else parts


class SomgenValueError(SomgenError, ValueError):
    """A bad parameter or file content (``except ValueError`` catches it too)."""


class SomgenFileNotFoundError(SomgenError, FileNotFoundError):
    """An input file or folder that is not there (``except FileNotFoundError`` catches it too)."""


class SomgenOSError(SomgenError, OSError):
    """A file that cannot be read or written as asked (``except OSError`` catches it too)."""


class OutputExistsError(SomgenError, FileExistsError):
    """An existing output made from other inputs or settings than the run asked for (see somgen.fingerprint)."""


def failure_line(error: SomgenError | str) -> str:
    """The one-line text of a failed task's error (a worker may have sent only its text)."""
    return error.line() if isinstance(error, SomgenError) else error
