"""Typed access to one raw group's entries, with units, provenance and problems."""

from __future__ import annotations

import difflib
import numbers

from posttraj.deck.errors import Loc, Problem
from posttraj.deck.parse import RawEntry, RawGroup
from posttraj.units import UNIT_TO_SI, split_unit, units_for

_DIM_NAMES = {
    None: "dimensionless",
    "area": "an area",
    "inertia": "an inertia",
    "gm": "a gravitational parameter",
}


class Context:
    """Problems and provenance collected while validating one deck."""

    def __init__(self, source: str, lines):
        self.source = source
        self.lines = {source: tuple(lines)}
        self.problems: list[Problem] = []
        self.prov: dict[str, Loc] = {}
        self.broken: set[str] = set()  # names whose group failed: no follow-on errors about them
        # value path of a table column read from a CSV file -> (file, column position,
        # file line of each data row): value i of it is located at its own cell
        self.cells: dict[str, tuple[str, int, tuple[int, ...]]] = {}
        # value path of a one-value key -> where its value is written (``prov`` has the
        # key's place): warnings about a value point at the value
        self.values: dict[str, Loc] = {}

    def cell(self, path: str, index: int) -> Loc | None:
        """Where value ``index`` of the CSV column ``path`` is written (None: not a CSV
        column, or no such row)."""
        got = self.cells.get(path)
        if got is None:
            return None
        label, k, rows = got
        if not 0 <= index < len(rows):
            return None
        return self.cell_at(label, k, rows[index])

    def cell_at(self, label: str, k: int, line: int) -> Loc:
        """Where cell ``k`` (from 0) of line ``line`` of the CSV file ``label`` starts."""
        text = self.lines.get(label, ())[line - 1].rstrip("\r")
        cells = text.split(",")
        col = 1 + sum(len(c) + 1 for c in cells[:k])
        col += len(cells[k]) - len(cells[k].lstrip(" \t")) if k < len(cells) else 0
        return Loc(label, line, col)

    def problem(self, loc: Loc | None, message: str) -> Problem:
        """``message`` at ``loc`` (the deck's start if None), with its line's text."""
        if loc is None:
            loc = Loc(self.source, 1, 1)
        lines = self.lines.get(loc.file, ())
        text = lines[loc.line - 1] if 0 < loc.line <= len(lines) else ""
        return Problem(loc.file, loc.line, loc.col, message, text)

    def error(self, loc: Loc | None, message: str) -> None:
        self.problems.append(self.problem(loc, message))


def suggest(word: str, options) -> str:
    close = difflib.get_close_matches(word, list(options), n=3, cutoff=0.6)
    if not close:
        return ""
    return "; did you mean " + " or ".join(f"'{c}'" for c in close) + "?"


def is_number(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def describe(v) -> str:
    if isinstance(v, bool):
        return "a logical"
    if isinstance(v, str):
        return f"text '{v}'"
    return f"number {v!r}"


class GroupReader:
    """Reads keys of one group; every key not read by the end is reported as unknown.

    ``allowed`` maps each key to its dimension (for unit suffixes) and ``multi`` lists
    keys that may repeat (``attach``, ``set`` ...).  ``prefix`` is the value-path prefix
    under which provenance is recorded (``'parachute.'``).
    """

    def __init__(self, ctx: Context, group: RawGroup, allowed: dict, multi=(), prefix=""):
        self.ctx, self.group, self.allowed, self.prefix = ctx, group, allowed, prefix
        self.found: dict[str, list[tuple[RawEntry, float]]] = {}
        self.indexed: dict[str, list[tuple[RawEntry, float]]] = {}  # key(i) = ... entries
        self.suggested: set[str] = set()  # keys offered as "did you mean" (not reported missing)
        for entry in group.entries:
            base, factor = self._base(entry)
            if base is None:
                continue
            if entry.index is not None:
                same = [e for e, _ in self.indexed.get(base, []) if e.index == entry.index]
                if same:
                    ctx.error(
                        entry.loc,
                        f"'{base}({entry.index})' is given twice in ${group.name} "
                        f"(first on line {same[0].loc.line})",
                    )
                    continue
                self.indexed.setdefault(base, []).append((entry, factor))
                continue
            seen = self.found.setdefault(base, [])
            if seen and base not in multi:
                first = seen[0][0].loc
                ctx.error(
                    entry.loc,
                    f"'{base}' is given twice in ${group.name} (first on line {first.line})",
                )
                continue
            seen.append((entry, factor))

    def _base(self, entry: RawEntry):
        key = entry.key
        if key in self.allowed:
            return key, 1.0
        base, unit = split_unit(key)
        if unit is not None and base in self.allowed:
            dim = self.allowed[base]
            if UNIT_TO_SI[unit][1] == dim:
                return base, UNIT_TO_SI[unit][0]
            self.suggested.add(base)  # reported here: not "missing" as well
            self.ctx.error(entry.loc, unit_mismatch(base, unit, dim))
            return None, 1.0
        close = difflib.get_close_matches(key, list(self.allowed), n=1, cutoff=0.8)
        for base in _prefixes(key) if not close else ():
            if self.allowed.get(base) is not None:  # altitude_furlong: an unknown unit suffix
                self.suggested.add(base)
                unit = key[len(base) + 1 :]
                self.ctx.error(entry.loc, unknown_unit(base, unit, self.allowed[base]))
                return None, 1.0
        if unit is not None:
            options = [f"{k}_{unit}" for k, d in self.allowed.items() if d == UNIT_TO_SI[unit][1]]
            hint = suggest(key, options) or suggest(key, self.allowed)
        else:
            hint = suggest(key, self.allowed)
        self.suggested.update(difflib.get_close_matches(key, list(self.allowed), n=3, cutoff=0.6))
        self.suggested.update(difflib.get_close_matches(base, list(self.allowed), n=3, cutoff=0.6))
        self.ctx.error(entry.loc, f"unknown key '{key}' in ${self.group.name}{hint}")
        return None, 1.0

    # -- access ------------------------------------------------------------
    def has(self, key: str) -> bool:
        return key in self.found or key in self.indexed

    def loc(self, key: str) -> Loc:
        if key in self.found:
            return self.found[key][0][0].loc
        if key in self.indexed:
            return self.indexed[key][0][0].loc
        return self.group.loc

    def _no_index(self, key) -> bool:
        """Report ``key(i) = ...`` for a key that is not a list (True if there was one)."""
        items = self.indexed.pop(key, None)
        if not items:
            return False
        entry = items[0][0]
        self.ctx.error(
            entry.loc,
            f"'{key}' is a single value, not a list: write {key} = ..., without ({entry.index})",
        )
        return True

    def _one(self, key):
        if self._no_index(key):
            self.suggested.add(key)  # reported: not "missing" as well
        items = self.found.get(key)
        if not items:
            return None
        entry, factor = items[0]
        self.ctx.prov[self.prefix + key] = entry.loc
        if len(entry.values) == 1:
            self.ctx.values[self.prefix + key] = entry.values[0].loc
        return entry, factor

    def _missing(self, key):
        if key in self.suggested:
            return  # the misspelt key was already reported with this name as the hint
        self.ctx.error(self.group.loc, f"${self.group.name} is missing '{key}'")

    def number(self, key, default=None, required=False, integer=False):
        got = self._one(key)
        if got is None:
            if required:
                self._missing(key)
            return default
        entry, factor = got
        if len(entry.values) != 1:
            self.ctx.error(entry.loc, f"'{key}' takes one value, got {len(entry.values)}")
            return default
        v = entry.values[0]
        if not is_number(v.value):
            self.ctx.error(v.loc, f"'{key}' takes a number, got {describe(v.value)}")
            return default
        if integer:
            if factor != 1.0 or float(v.value) != int(v.value):
                self.ctx.error(v.loc, f"'{key}' takes a whole number, got {v.value!r}")
                return default
            return int(v.value)
        return float(v.value) * factor

    def numbers(self, key, counts=None, default=None, required=False):
        """A list of numbers; ``key(i) = ...`` entries set elements (from 1) of it, or of
        ``default`` when the list is not given in full."""
        if key not in self.indexed:
            return self._numbers(key, counts, default, required)
        full = self._numbers(key, counts, None, False) if key in self.found else default
        if key in self.found and full is None:
            self.indexed.pop(key)
            return default  # the full list was reported
        return self._elements(key, full, counts)

    def _numbers(self, key, counts=None, default=None, required=False):
        items = self.found.get(key)
        got = None
        if items:
            entry, factor = items[0]
            self.ctx.prov[self.prefix + key] = entry.loc
            got = entry, factor
        if got is None:
            if required:
                self._missing(key)
            return default
        entry, factor = got
        out = []
        for i, v in enumerate(entry.values):
            if not is_number(v.value):
                self.ctx.error(v.loc, f"'{key}' takes numbers, got {describe(v.value)}")
                return default
            out.append(float(v.value) * factor)
            self.ctx.prov[f"{self.prefix}{key}[{i}]"] = v.loc
        if counts is not None and len(out) not in counts:
            want = " or ".join(str(c) for c in counts)
            self.ctx.error(entry.loc, f"'{key}' takes {want} values, got {len(out)}")
            return default
        if not out:
            return default
        return tuple(out)

    def _elements(self, key, base, counts):
        """``base`` (a full vector or None) with the ``key(i) = ...`` entries applied."""
        items = self.indexed.pop(key)
        if base is None and counts is not None and len(counts) == 1:
            base = (0.0,) * counts[0]
        if base is None:
            self.ctx.error(
                items[0][0].loc,
                f"'{key}({items[0][0].index})': give '{key}' in full before setting one element",
            )
            return None
        out = list(base)
        for entry, factor in items:
            for k, v in enumerate(entry.values):
                i = entry.index - 1 + k
                if i >= len(out):
                    self.ctx.error(
                        v.loc,
                        f"element {i + 1} of '{key}' is out of range: '{key}' has "
                        f"{len(out)} elements, numbered 1 to {len(out)}",
                    )
                    return None
                if not is_number(v.value):
                    self.ctx.error(v.loc, f"'{key}' takes numbers, got {describe(v.value)}")
                    return None
                out[i] = float(v.value) * factor
                self.ctx.prov[f"{self.prefix}{key}[{i}]"] = v.loc
        self.ctx.prov.setdefault(self.prefix + key, items[0][0].loc)
        return tuple(out)

    def text(self, key, choices=None, default=None, required=False):
        got = self._one(key)
        if got is None:
            if required:
                self._missing(key)
            return default
        entry, _ = got
        if len(entry.values) != 1 or not isinstance(entry.values[0].value, str):
            shown = (
                describe(entry.values[0].value)
                if len(entry.values) == 1
                else f"{len(entry.values)} values"
            )
            self.ctx.error(entry.loc, f"'{key}' takes one quoted text value, got {shown}")
            return default
        v = entry.values[0]
        if choices is not None and v.value not in choices:
            folded = [c for c in choices if isinstance(c, str) and c.lower() == v.value.lower()]
            if len(folded) == 1:  # 'RK4', 'Constant': keywords are case-insensitive
                return folded[0]
            opts = ", ".join(f"'{c}'" for c in choices)
            self.ctx.error(
                v.loc, f"'{key}' must be one of {opts}, not '{v.value}'{suggest(v.value, choices)}"
            )
            return default
        return v.value

    def logical(self, key, default=None):
        got = self._one(key)
        if got is None:
            return default
        entry, _ = got
        if len(entry.values) != 1 or not isinstance(entry.values[0].value, bool):
            self.ctx.error(entry.loc, f"'{key}' takes a logical (.true. or .false.)")
            return default
        return entry.values[0].value

    def entries(self, key) -> list[tuple[RawEntry, float]]:
        self._no_index(key)
        items = self.found.get(key, [])
        if items:
            self.ctx.prov[self.prefix + key] = items[0][0].loc
        return items


def _prefixes(key: str):
    """``'a_b_c'`` -> ``'a_b'``, ``'a'``: the keys ``key`` may be with a unit suffix."""
    parts = key.split("_")
    for n in range(len(parts) - 1, 0, -1):
        yield "_".join(parts[:n])


def unit_mismatch(base: str, unit: str, dim) -> str:
    """The message for a unit suffix of the wrong dimension (``altitude_deg``)."""
    what = _DIM_NAMES.get(dim, f"a {dim}")
    return f"unit '{unit}' does not fit '{base}', which is {what}: " + _valid_forms(base, dim)


def unknown_unit(base: str, unit: str, dim) -> str:
    """The message for a suffix that is no unit (``altitude_furlong``)."""
    return f"unknown unit '{unit}' in '{base}_{unit}': " + _valid_forms(base, dim)


def _valid_forms(base: str, dim) -> str:
    units = units_for(dim)
    if dim is None or not units:
        return f"'{base}' is dimensionless: write '{base}' with no unit suffix"
    return f"write '{base}' (SI) or one of " + ", ".join(f"{base}_{u}" for u in units)


def peek_text(group: RawGroup, key: str):
    """The text value of ``key`` in a group before it is read (for keys that decide others)."""
    for entry in group.entries:
        if entry.key == key and len(entry.values) == 1 and isinstance(entry.values[0].value, str):
            return entry.values[0].value
    return None


# event ends and triggers: direction words and the dimension of an event value
DIRECTIONS = {"falling": -1, "rising": 1, "either": 0}
EVENT_DIMENSION = {
    "time": "time",
    "phase_time": "time",
    "altitude": "length",
    "speed": "speed",
    "dynamic_pressure": "pressure",
    "tension": "force",
    "taut": None,
    "slack": None,
}
