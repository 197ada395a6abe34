"""Helpers shared by the deck tests (imported as a plain module: tests/ is not a package)."""

from __future__ import annotations

from pathlib import Path

DECKS = Path(__file__).resolve().parents[2] / "decks"


def edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def line_of(text: str, needle: str) -> int:
    for i, line in enumerate(text.split("\n"), start=1):
        if needle in line:
            return i
    raise AssertionError(needle)
