"""One error type for bad input, so the command line can print it without a traceback."""

from __future__ import annotations


class DeckmarkError(Exception):
    """Bad input or an unmet requirement, said in words a user can act on.

    Parameters
    ----------
    message : str
        What is wrong and what was expected.
    source : str, optional
        The file (or command-line argument) the bad input came from.
    field : str, optional
        The field inside that source, dotted for nesting (``camera.fx``).
    """

    def __init__(self, message: str, *, source: str | None = None, field: str | None = None):
        self.message = message
        self.source = None if source is None else str(source)
        self.field = field
        super().__init__(str(self))

    def __str__(self) -> str:
        where = []
        if self.source:
            where.append(self.source)
        if self.field:
            where.append(f"field '{self.field}'")
        return (": ".join([", ".join(where), self.message])) if where else self.message


class MissingToolError(DeckmarkError):
    """A program or library the step needs is not installed; the message says what to install."""
