"""The errors a URScript program meets: refused at compile time, or stopped while running.

Both carry the line, column and text the controller reports on the primary interface.
"""

from __future__ import annotations


class CompileError(Exception):
    """A script the controller refuses to start."""

    def __init__(self, text: str, line: int, column: int) -> None:
        super().__init__(text)
        self.text = text
        self.line = line
        self.column = column


class ScriptRuntimeError(Exception):
    """A runtime exception: the program stops and the controller reports line, column, text."""

    def __init__(self, text: str, line: int = 0, column: int = 0) -> None:
        super().__init__(text)
        self.text = text
        self.line = line
        self.column = column
