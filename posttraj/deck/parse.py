"""Tokenizer and recursive-descent parser for the namelist-like deck language.

``parse_deck(text, source) -> RawDeck`` is pure: it reads no files.  Grammar::

    deck    := { group }
    group   := ('$' | '&') NAME { entry } ( '$end' | '&end' | '/' )
    entry   := KEY [ '(' INT ')' ] '=' values   (``v(3) = x``: element 3, from 1)
    values  := item { [','] item }            (commas and newlines separate)
    item    := value | INT '*' value          (``3*0.0`` repeats)
    value   := NUMBER | STRING | LOGICAL

Numbers take Fortran forms (``1.5d3``, ``1.e3``, ``.5``); strings are single- or
double-quoted (a doubled quote inside is one quote); logicals are ``.true.``,
``.false.``, ``T``, ``F``, ``true``, ``false``; ``!`` starts a comment outside
strings.  Names and keys are case-insensitive (kept lower case).  A value list runs
on across newlines while the next token is a value, so long arrays may wrap.  Every
value keeps its file, line and column.  All syntax problems found in one pass are
raised together as one :class:`DeckError`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from posttraj.deck.errors import DeckError, Loc, Problem

MAX_REPEAT = 100_000  # n*value: a mutated deck must not allocate without bound
MAX_VALUES = 2_000_000  # values in a whole deck once n*value repeats are expanded

_NOT_FINITE = (
    "'{}' is not a number a deck takes: every value must be finite "
    "(give the value, or leave the key out for its default)"
)


def is_non_finite_word(text: str) -> bool:
    """True for 'inf', 'infinity' or 'nan' in any case, signed or not: the words for
    numbers a deck refuses (every value must be finite)."""
    return text.lstrip("+-").lower() in ("inf", "infinity", "nan")


_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eEdD][+-]?\d+)?", re.ASCII)
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*", re.ASCII)
_JUNK = re.compile(r"[A-Za-z0-9_.+\-]*", re.ASCII)
_DIGITS = frozenset("0123456789")
_LETTERS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ_")
_LOGICAL_DOT = re.compile(r"\.(true|false|t|f)\.", re.IGNORECASE)
_BARE_LOGICALS = {"t": True, "f": False, "true": True, "false": False}


def split_lines(text: str) -> list[str]:
    """The lines of ``text``: split on LF (a CRLF line keeps its CR, read as blank
    space), or on CR in a file with no LF at all (classic Mac OS line endings; split on LF
    alone, such a file was one line, and its first ``!`` comment hid every later line).
    A lone CR inside an LF file stays what it was (blank space in a deck, an error in a
    table row)."""
    return text.split("\n") if "\n" in text or "\r" not in text else text.split("\r")


Value = int | float | str | bool


@dataclass(frozen=True)
class RawValue:
    value: Value
    loc: Loc


@dataclass(frozen=True)
class RawEntry:
    """``key = values``; ``index`` is the 1-based element of ``key(index) = values``."""

    key: str
    values: tuple[RawValue, ...]
    loc: Loc
    index: int | None = None


@dataclass(frozen=True)
class RawGroup:
    name: str
    entries: tuple[RawEntry, ...]
    loc: Loc


@dataclass(frozen=True)
class RawDeck:
    groups: tuple[RawGroup, ...]
    source: str
    lines: tuple[str, ...]

    def plain(self) -> list:
        """The values without locations: ``[(group, [(key, [values])])]`` (for tests)."""
        return [
            (g.name, [(e.key, [v.value for v in e.values]) for e in g.entries]) for g in self.groups
        ]


@dataclass(frozen=True)
class Token:
    kind: str  # GROUP END KEY EQ COMMA STAR VALUE BAD NEWLINE EOF
    text: str
    value: Any  # the parsed value (str, float, int, bool) or None
    line: int
    col: int


class _Problems:
    def __init__(self, source: str, lines: list[str]):
        self.source = source
        self.lines = lines
        self.items: list[Problem] = []

    def add(self, line: int, col: int, message: str) -> None:
        text = self.lines[line - 1] if 0 < line <= len(self.lines) else ""
        self.items.append(Problem(self.source, line, col, message, text))


def _number(text: str):
    """Fortran number text -> int or float (None if out of range)."""
    if re.fullmatch(r"[+-]?[0-9]+", text):
        if len(text.lstrip("+-")) > 18:
            return None
        return int(text)
    value = float(text.replace("d", "e").replace("D", "e"))
    if value != value or value in (float("inf"), float("-inf")):
        return None
    return value


def tokenize(text: str, source: str = "<deck>") -> tuple[list[Token], list[Problem]]:
    """Split deck text into tokens; problems (bad numbers, strings, characters) are listed."""
    lines = split_lines(text)
    probs = _Problems(source, lines)
    toks: list[Token] = []
    for ln, line in enumerate(lines, start=1):
        i, n = 0, len(line)
        while i < n:
            ch = line[i]
            col = i + 1
            if ch in " \t\r\f\v":
                i += 1
            elif ch == "!":
                break
            elif ch in "$&":
                m = _NAME.match(line, i + 1)
                if not m:
                    probs.add(
                        ln, col, f"'{ch}' must be followed by a group name, such as '{ch}body'"
                    )
                    i += 1
                    continue
                name = m.group().lower()
                kind = "END" if name == "end" else "GROUP"
                toks.append(Token(kind, line[i : m.end()], name, ln, col))
                i = m.end()
            elif ch == "/":
                toks.append(Token("END", "/", "end", ln, col))
                i += 1
            elif ch == "=":
                toks.append(Token("EQ", "=", None, ln, col))
                i += 1
            elif ch == ",":
                toks.append(Token("COMMA", ",", None, ln, col))
                i += 1
            elif ch == "*":
                toks.append(Token("STAR", "*", None, ln, col))
                i += 1
            elif ch in "()":
                toks.append(Token("LPAREN" if ch == "(" else "RPAREN", ch, None, ln, col))
                i += 1
            elif ch in "'\"":
                j, chars = i + 1, []
                while True:
                    if j >= n:
                        probs.add(
                            ln, col, "unterminated string: no closing " + ch + " on this line"
                        )
                        toks.append(Token("BAD", line[i:], None, ln, col))
                        j = n
                        break
                    if line[j] == ch:
                        if j + 1 < n and line[j + 1] == ch:
                            chars.append(ch)
                            j += 2
                            continue
                        j += 1
                        toks.append(Token("VALUE", line[i:j], "".join(chars), ln, col))
                        break
                    chars.append(line[j])
                    j += 1
                i = j
            elif ch == "." and (m := _LOGICAL_DOT.match(line, i)):
                word = m.group(1).lower()
                toks.append(Token("VALUE", m.group(), word.startswith("t"), ln, col))
                i = m.end()
            elif ch in _DIGITS or ch in "+-.":
                m = _NUMBER.match(line, i)
                end = m.end() if m else i
                j_m = _JUNK.match(line, end)  # always matches (possibly empty)
                junk = j_m.end() if j_m else end
                if m is None or junk != end:
                    bad = line[i : max(junk, i + 1)]
                    if is_non_finite_word(bad):
                        probs.add(ln, col, _NOT_FINITE.format(bad))
                    else:
                        probs.add(ln, col, f"bad number '{bad}'")
                    toks.append(Token("BAD", bad, None, ln, col))
                    i = max(junk, i + 1)
                    continue
                value = _number(m.group())
                if value is None:
                    probs.add(ln, col, f"number '{m.group()}' is out of range")
                    toks.append(Token("BAD", m.group(), None, ln, col))
                else:
                    toks.append(Token("VALUE", m.group(), value, ln, col))
                i = end
            elif ch in _LETTERS and (m := _NAME.match(line, i)):
                toks.append(Token("KEY", m.group(), m.group().lower(), ln, col))
                i = m.end()
            else:
                probs.add(ln, col, f"unexpected character {ch!r}")
                i += 1
        toks.append(Token("NEWLINE", "\n", None, ln, len(line) + 1))
    toks.append(Token("EOF", "", None, len(lines), len(lines[-1]) + 1 if lines else 1))
    return toks, probs.items


class _Parser:
    def __init__(self, text: str, source: str):
        self.source = source
        self.lines = split_lines(text)
        self.toks, first = tokenize(text, source)
        self.probs = _Problems(source, self.lines)
        self.probs.items.extend(first)
        self.i = 0
        self.n_values = 0  # values so far, repeats expanded (MAX_VALUES)
        self.too_many = False

    # -- helpers ---------------------------------------------------------
    def peek(self, k: int = 0) -> Token:
        return self.toks[min(self.i + k, len(self.toks) - 1)]

    def loc(self, tok: Token) -> Loc:
        return Loc(self.source, tok.line, tok.col)

    def error(self, tok: Token, message: str) -> None:
        self.probs.add(tok.line, tok.col, message)

    def _is_bare_logical(self, k: int = 0) -> bool:
        tok = self.peek(k)
        return tok.kind == "KEY" and tok.value in _BARE_LOGICALS

    def _starts_value(self, after_newline: bool) -> bool:
        tok = self.peek()
        if tok.kind in ("VALUE", "BAD"):
            return True
        if tok.kind == "KEY":
            nxt = self.peek(1)
            if nxt.kind in ("EQ", "LPAREN"):  # the next key
                return False
            if self._is_bare_logical():
                return True
            return not after_newline  # an unquoted word right after '=' or ','
        return False

    # -- grammar ---------------------------------------------------------
    def deck(self) -> RawDeck:
        groups = []
        while self.peek().kind != "EOF":
            tok = self.peek()
            if tok.kind in ("NEWLINE", "COMMA"):
                self.i += 1
            elif tok.kind == "GROUP":
                groups.append(self.group())
            elif tok.kind == "END":
                self.error(tok, f"'{tok.text}' without an open group")
                self.i += 1
            else:
                self.error(tok, f"'{tok.text}' outside a group: open one first, such as '$body'")
                while self.peek().kind not in ("NEWLINE", "GROUP", "EOF"):
                    self.i += 1
        return RawDeck(tuple(groups), self.source, tuple(self.lines))

    def group(self) -> RawGroup:
        start = self.peek()
        self.i += 1
        entries: list[RawEntry] = []
        while True:
            tok = self.peek()
            if tok.kind in ("NEWLINE", "COMMA"):
                self.i += 1
            elif tok.kind == "END":
                self.i += 1
                break
            elif tok.kind in ("GROUP", "EOF"):
                self.error(
                    start,
                    f"group '{start.text}' is not closed: add '$end' or '/' before "
                    + (
                        "the end of the file"
                        if tok.kind == "EOF"
                        else f"'{tok.text}' on line {tok.line}"
                    ),
                )
                break
            elif tok.kind == "KEY":
                entries.append(self.entry())
            else:
                what = "'='" if tok.kind == "EQ" else f"'{tok.text}'"
                self.error(tok, f"expected a key name before {what}")
                self.i += 1
                if tok.kind == "EQ":
                    self.values()
                while self.peek().kind not in ("KEY", "END", "GROUP", "EOF", "NEWLINE"):
                    self.i += 1  # one error for one stray stretch, not one per token
        return RawGroup(start.value, tuple(entries), self.loc(start))

    def entry(self) -> RawEntry:
        key = self.peek()
        self.i += 1
        index = None
        if self.peek().kind == "LPAREN":
            index = self.index(key)
        if self.peek().kind == "EQ":
            self.i += 1
            values = self.values(eq=self.toks[self.i - 1])
        else:
            self.error(key, f"missing '=' after key '{key.text}'")
            values = self.values() if self._starts_value(after_newline=False) else []
        return RawEntry(key.value, tuple(values), self.loc(key), index)

    def index(self, key: Token) -> int | None:
        """``(INT)`` after a key: a 1-based element number (Fortran namelist style)."""
        open_ = self.peek()
        self.i += 1
        tok, close = self.peek(), self.peek(1)
        if tok.kind == "VALUE" and type(tok.value) is int and close.kind == "RPAREN":
            self.i += 2
            if tok.value < 1:
                self.error(
                    tok, f"element numbers count from 1, as in {key.text}(1); not {tok.value}"
                )
                return None
            return tok.value
        self.error(
            open_, f"'{key.text}(' takes a whole element number and ')', as in {key.text}(3)"
        )
        while self.peek().kind not in ("EQ", "NEWLINE", "EOF", "END", "GROUP"):
            self.i += 1
        return None

    def _count(self, tok: Token, n: int) -> bool:
        """Count ``n`` more values; False (one error per deck) past MAX_VALUES."""
        self.n_values += n
        if self.n_values <= MAX_VALUES:
            return True
        if not self.too_many:
            self.too_many = True
            self.error(
                tok,
                f"the deck holds more than {MAX_VALUES:,} values once n*value repeats are "
                "expanded: put large tables in a CSV file",
            )
        return False

    def values(self, eq: Token | None = None) -> list[RawValue]:
        out: list[RawValue] = []
        after_newline = False
        expect = True  # a value is due (start, or after a comma)
        while True:
            tok = self.peek()
            if tok.kind == "NEWLINE":
                self.i += 1
                after_newline = True
                continue
            if tok.kind == "COMMA":
                if expect and out:
                    self.error(tok, "empty value between commas")
                self.i += 1
                expect = True
                continue
            if not self._starts_value(after_newline and not (expect and out)):
                if tok.kind == "STAR":
                    self.error(tok, "'*' must follow a repeat count, as in 3*0.0")
                    self.i += 1
                    continue
                break
            out.extend(self.item())
            expect = False
            after_newline = False
        if not out and eq is not None:
            self.error(eq, "no value after '='")
        return out

    def item(self) -> list[RawValue]:
        tok = self.peek()
        if tok.kind == "VALUE" and isinstance(tok.value, int) and not isinstance(tok.value, bool):
            if self.peek(1).kind == "STAR":
                self.i += 2
                if not self._starts_value(after_newline=False):
                    self.error(tok, f"'{tok.text}*' needs a value to repeat, as in {tok.text}*0.0")
                    return []
                (rep,) = self.item_single()
                if not 0 < tok.value <= MAX_REPEAT:
                    self.error(tok, f"repeat count must be between 1 and {MAX_REPEAT}")
                    return [rep]
                if not self._count(tok, tok.value - 1):
                    return [rep]
                return [rep] * tok.value
        return self.item_single()

    def item_single(self) -> list[RawValue]:
        tok = self.peek()
        self.i += 1
        self._count(tok, 1)
        if tok.kind == "KEY":
            if tok.value in _BARE_LOGICALS:
                return [RawValue(_BARE_LOGICALS[tok.value], self.loc(tok))]
            if is_non_finite_word(tok.text):
                self.error(tok, _NOT_FINITE.format(tok.text))
                return [RawValue("", self.loc(tok))]
            self.error(
                tok, f"unquoted text '{tok.text}': put strings in quotes, as in '{tok.text}'"
            )
            return [RawValue(tok.text, self.loc(tok))]
        if tok.kind == "BAD":
            return [RawValue("", self.loc(tok))]
        return [RawValue(tok.value, self.loc(tok))]


def parse_deck(text: str, source: str = "<deck>") -> RawDeck:
    """Parse deck text into groups of key/value entries; raise DeckError listing every syntax problem."""
    parser = _Parser(text, source)
    deck = parser.deck()
    if parser.probs.items:
        raise DeckError(parser.probs.items)
    return deck


def parse_values(text: str, source: str = "<--set>") -> tuple[Value, ...]:
    """Parse the right-hand side of ``--set key=value`` with the deck's value syntax."""
    parser = _Parser("$x v = " + text + " $end", source)
    deck = parser.deck()
    if parser.probs.items or len(deck.groups) != 1 or len(deck.groups[0].entries) != 1:
        raise ValueError(text)
    return tuple(v.value for v in deck.groups[0].entries[0].values)
