"""The one error of the NC core: a program that cannot be run, with file, line and column."""

from __future__ import annotations

from mc_sim_core.errors import ConfigError


class ProgramError(ConfigError):
    """An NC program that is not accepted.

    Args:
        source: the program's file name (or another origin such as ``<string>``).
        line: 1-based line number of the offending text (0 when no line applies).
        column: 1-based column of the offending character or word.
        message: what is wrong and what is allowed.
    """

    def __init__(self, source: str, line: int, column: int, message: str) -> None:
        self.line = int(line)
        self.column = int(column)
        super().__init__(source, f"line {self.line}, column {self.column}", message)

    def __reduce__(self):  # picklable across worker processes
        return (type(self), (self.source, self.line, self.column, self.message))
