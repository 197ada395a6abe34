"""Deck problems and the one exception type the deck layer raises."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Loc:
    """A place in a deck (or table) file; line and column count from 1."""

    file: str
    line: int
    col: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a deck, with the text of its line for the caret display."""

    file: str
    line: int
    col: int
    message: str
    source_line: str = ""

    def format(self) -> str:
        head = f"{self.file}:{self.line}:{self.col}: {self.message}"
        if not self.source_line:
            return head
        text = self.source_line.rstrip("\r\n").expandtabs(1)
        caret = " " * max(self.col - 1, 0) + "^"
        return f"{head}\n    {text}\n    {caret}"


class DeckError(Exception):
    """Raised by the deck layer, with every problem found (not only the first)."""

    def __init__(self, problems):
        self.problems = tuple(sorted(problems, key=lambda p: (p.file, p.line, p.col)))
        super().__init__(self.format())

    def format(self) -> str:
        lines = [p.format() for p in self.problems]
        n = len(self.problems)
        lines.append(f"{n} problem{'s' if n != 1 else ''} found")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.format()
