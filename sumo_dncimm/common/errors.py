"""The one error a user's bad input raises, and the exit codes of the command line.

Every check that rejects input raises :class:`InputError` naming the file, the row
and/or column, and what was expected. The command line prints it as one line and
exits with code 2; nothing half-written is left behind.
"""
from __future__ import annotations

from pathlib import Path

# Exit codes of the command line.
EXIT_OK = 0
EXIT_RUNS_FAILED = 1  # a batch finished, but some of its runs failed after their retries
EXIT_BAD_INPUT = 2  # a user's mistake: one line on stderr, nothing half-written
EXIT_NO_SPACE = 3  # the disk (or quota) filled up while writing: free space, run the same command again
EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT, as shells report it)


class InputError(Exception):
    """Bad input from the user: a file, argument or value that is not what was expected.

    ``row`` is the 1-based line number in the file, counting the header as line 1,
    so it matches what an editor shows.
    """

    def __init__(self, message: str, *, file: str | Path | None = None,
                 row: int | None = None, column: str | None = None,
                 expected: str | None = None):
        self.file = str(file) if file is not None else None
        self.row = row
        self.column = column
        self.expected = expected
        self.detail = message
        super().__init__(self.format())

    def format(self) -> str:
        where = []
        if self.file:
            where.append(self.file)
        if self.row is not None:
            where.append(f"line {self.row}")
        if self.column:
            where.append(f"column '{self.column}'")
        text = ": ".join([", ".join(where), self.detail]) if where else self.detail
        if self.expected:
            text += f" (expected {self.expected})"
        return text
