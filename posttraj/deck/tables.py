"""CSV tables named by a deck (atmosphere, wind, CD vs Mach): parsed from text, never opened here.

The grammar is the deck's own, not Python's ``float()``: a cell is a number in Fortran
form (``1.5``, ``-2e3``, ``1.5d3``, ``.5``; ASCII digits only, no ``_``, no ``nan`` or
``inf``), cells are separated by commas, a header row names the columns (optionally in
double quotes, with unit suffixes: ``altitude_km``).  Lines end with ``\\n`` or
``\\r\\n``; a bare ``\\r`` inside a row is an error.  Blank lines and lines starting with
``#`` are skipped.  Every problem is located at the table's own line and column.

Linear and cheap: one regular-expression match and one ``split`` per row, values kept
as one tuple per column (a table is one value, not one object per cell).
"""

from __future__ import annotations

import difflib
import math
import re

from posttraj.deck.errors import Problem
from posttraj.deck.parse import split_lines
from posttraj.deck.reader import Context, suggest, unit_mismatch
from posttraj.units import UNIT_TO_SI, split_unit

MAX_TABLE_PROBLEMS = 20  # then one line says how many more there are
_NUM = r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eEdD][+-]?[0-9]+)?"
_CELL = rf"[ \t]*{_NUM}[ \t]*"
_ROW = re.compile(rf"{_CELL}(?:,{_CELL})*\Z", re.ASCII)
_NUM_RE = re.compile(rf"[ \t]*{_NUM}[ \t]*\Z", re.ASCII)
_SHOW = 40  # characters of a bad cell shown in a message


class _Report:
    def __init__(self, ctx: Context, label: str):
        self.ctx, self.label, self.n = ctx, label, 0

    def __call__(self, line_no: int, col: int, message: str, text: str = "") -> None:
        self.n += 1
        if self.n <= MAX_TABLE_PROBLEMS:
            self.ctx.problems.append(Problem(self.label, line_no, col, message, text))

    def close(self) -> None:
        if self.n > MAX_TABLE_PROBLEMS:
            self.ctx.problems.append(
                Problem(
                    self.label,
                    1,
                    1,
                    f"... and {self.n - MAX_TABLE_PROBLEMS} more problems in this table",
                )
            )


def _shown(cell: str) -> str:
    cell = cell.strip(" \t")
    return cell if len(cell) <= _SHOW else cell[:_SHOW] + f"... ({len(cell)} characters)"


def _cell_problem(cell: str) -> str:
    text = cell.strip(" \t")
    if not text:
        return "empty cell: every cell needs a number"
    if "\r" in text:
        return "carriage return inside a row (mixed line endings?)"
    if "_" in text and _NUM_RE.match(text.replace("_", "")):
        return f"bad number '{_shown(cell)}': '_' is not allowed in numbers"
    if any(ch.isdigit() and not ("0" <= ch <= "9") for ch in text):
        return f"bad number '{_shown(cell)}': digits must be ASCII 0-9"
    return f"bad number '{_shown(cell)}'"


def _header(report, head_no, head, columns):
    """The columns of header row ``head`` (None for one reported) and their SI factors,
    and the columns a reported header cell stands for (a known column with a misfitting
    unit, or one a misspelling is offered as): not "missing" as well."""
    factors, order = [], []
    meant: set[str] = set()
    col = 1
    for raw in head.split(","):
        name = raw.strip(" \t")
        if len(name) >= 2 and name[0] == name[-1] == '"':
            name = name[1:-1].strip(" \t")
        name = name.lower()
        base, unit = split_unit(name)
        if name in columns:
            base, factor = name, 1.0
        elif unit is not None and base in columns and UNIT_TO_SI[unit][1] == columns[base]:
            factor = UNIT_TO_SI[unit][0]
        elif unit is not None and base in columns:
            report(head_no, col, unit_mismatch(base, unit, columns[base]), head)
            meant.add(base)
            base, factor = None, 1.0
        else:
            meant.update(difflib.get_close_matches(name, list(columns), n=3, cutoff=0.6))
            shown = _shown(raw)
            report(
                head_no,
                col,
                f"unknown column '{shown}'; columns are {', '.join(columns)}"
                f"{suggest(name, list(columns))}",
                head,
            )
            base, factor = None, 1.0
        if base is not None and base in order:
            report(head_no, col, f"column '{base}' appears twice", head)
        order.append(base)
        factors.append(factor)
        col += len(raw) + 1
    return order, factors, meant


def parse_table(
    ctx: Context, label: str, text: str, columns: dict, required, where: dict | None = None
) -> dict | None:
    """Parse CSV ``text`` (file ``label``) into SI columns.

    ``columns`` maps a column name to its dimension; a header may carry a unit suffix
    (``altitude_km``).  Returns ``{name: tuple}`` or None after reporting problems at
    the CSV's own lines.  ``where``, if given, receives ``{name: (k, row_lines)}``: the
    column's position k in each row and the file line of each data row, so that a later
    problem with value i of a column is located at its own cell (:meth:`Context.cell`).
    """
    report = _Report(ctx, label)
    lines = split_lines(text)
    ctx.lines.setdefault(label, tuple(lines))
    head_no = 0
    for i, line in enumerate(lines):
        s = line.strip(" \t\r")
        if s and not s.startswith("#"):
            head_no = i + 1
            break
    if not head_no:
        report(1, 1, "table is empty: it needs a header row and data rows")
        report.close()
        return None
    head = lines[head_no - 1]
    if head.endswith("\r"):
        head = head[:-1]
    order, factors, meant = _header(report, head_no, head, columns)
    for name in required:
        if name not in order and name not in meant:
            report(head_no, 1, f"table needs a column '{name}'", head)
    ncol = len(order)
    data: list[list[float]] = [[] for _ in order]
    row_lines: list[int] = []  # the file line of each data row
    row = _ROW.match
    for line_no in range(head_no + 1, len(lines) + 1):
        line = lines[line_no - 1]
        if line.endswith("\r"):
            line = line[:-1]
        if row(line):
            cells = line.split(",")
            if len(cells) != ncol:
                report(line_no, 1, f"row has {len(cells)} values, the header has {ncol}", line)
                continue
            if "d" in line or "D" in line:
                cells = [c.replace("d", "e").replace("D", "e") for c in cells]
            for k, cell in enumerate(cells):
                data[k].append(float(cell))
            row_lines.append(line_no)
            continue
        s = line.strip(" \t\r")
        if not s or s.startswith("#"):
            continue
        cells = line.split(",")
        col = 1
        for cell in cells:
            if not _NUM_RE.match(cell):
                report(
                    line_no, col + len(cell) - len(cell.lstrip(" \t")), _cell_problem(cell), line
                )
                break
            col += len(cell) + 1
        else:
            report(line_no, 1, "bad row", line)
    if not row_lines and not report.n:
        report(head_no, 1, "table has a header but no data rows", head)
    out = {}
    for name, factor, values in zip(order, factors, data, strict=True):
        if name is None:
            continue
        bad = next((i for i, v in enumerate(values) if math.isinf(v)), None)
        if bad is not None:
            line_no = row_lines[bad]
            report(line_no, 1, f"number in column '{name}' is out of range", lines[line_no - 1])
        out[name] = tuple(values) if factor == 1.0 else tuple(v * factor for v in values)
        if where is not None:
            where[name] = (order.index(name), tuple(row_lines))
    report.close()
    if report.n:
        return None
    return out
