"""A value problem in a table file is located at its own cell: file, line and column.

A table read with ``file = 'atm.csv'`` whose values were wrong (a density <= 0, altitudes
out of order, a material's load falling) was reported at the deck's ``file =`` key; the
message said "value 3 of 4" but the user had to count data rows, skipping comments and
blank lines. Now the problem names the CSV, the line and the column of the bad value,
with that line echoed; an inline table still points at its deck key.
"""

from __future__ import annotations

import shutil

import pytest
from click.testing import CliRunner
from deck_helpers import DECKS, edit

from posttraj.cli import main
from posttraj.deck.errors import DeckError
from posttraj.deck.load import load_deck

CASE2 = (DECKS / "case2_equilibrium.deck").read_text()
CONSTANT = "$atmosphere  model = 'constant', density = 0.0135  $end"


def _deck(tmp_path, name, csv_text, old=CONSTANT, new=None):
    (tmp_path / name).write_text(csv_text)
    (tmp_path / "t.deck").write_text(edit(CASE2, old, new))
    return tmp_path / "t.deck"


def _one(path):
    with pytest.raises(DeckError) as err:
        load_deck(path)
    (p,) = err.value.problems
    return p


# a comment and a blank line before the bad row: its line is not its data row
ATM_HEAD = (
    "# altitude [m], density [kg/m^3], speed of sound [m/s]\naltitude, density, speed_of_sound\n"
)
TABLE = "$atmosphere  model = 'table', file = 'atm.csv'  $end"


@pytest.mark.parametrize(
    "rows, line, col, message",
    [
        ("0.0, 0.015, 240\n\n5000.0, 0.012, 240\n3000.0, 0.013, 240\n", 6, 1, "altitudes must"),
        ("0.0, 0.015, 240\n5000.0, -0.01, 240\n", 4, 9, "density must be > 0"),
        ("0.0, 0.015, 240\n5000.0, 0.012, 0.0\n", 4, 16, "speed_of_sound must be > 0"),
    ],
)
def test_an_atmosphere_table_value_is_located_at_its_cell(tmp_path, rows, line, col, message):
    p = _one(_deck(tmp_path, "atm.csv", ATM_HEAD + rows, new=TABLE))
    assert message in p.message
    assert (p.file.endswith("atm.csv"), p.line, p.col) == (True, line, col), p.format()
    assert p.source_line.rstrip("\n") == (ATM_HEAD + rows).splitlines()[line - 1]


def test_a_wind_and_a_material_table_value_are_located_at_their_cells(tmp_path):
    wind = "altitude,east\n0.0,1.0\n5000.0,2.0\n4000.0,3.0\n"
    path = _deck(tmp_path, "wind.csv", wind, new=f"{CONSTANT}\n$wind  file = 'wind.csv'  $end")
    p = _one(path)
    assert "wind altitudes must be strictly increasing" in p.message
    assert (p.file.endswith("wind.csv"), p.line, p.col) == (True, 4, 1), p.format()
    curve = "strain,load\n0.0,0.0\n0.02,400.0\n0.05,300.0\n"
    (tmp_path / "t.deck").write_text(
        edit(CASE2, "l0 = 1.832,   k = 60000.0", "l0 = 1.832, material_file = 'nylon.csv'")
    )
    (tmp_path / "nylon.csv").write_text(curve)
    p = _one(tmp_path / "t.deck")
    assert "loads must not decrease" in p.message
    assert (p.file.endswith("nylon.csv"), p.line, p.col) == (True, 4, 6), p.format()


def test_a_cd_table_value_is_located_at_its_cell_through_check(tmp_path, monkeypatch):
    # messages name a file relative to the working folder: run from the deck's, so the
    # expected name does not depend on where the suite runs (it passed from a checkout
    # three folders below /, as a substring of '../../../tmp/...', and failed from one
    # folder below /tmp)
    monkeypatch.chdir(tmp_path)
    cd = "mach,cd\n0.0,0.46\n0.8,-0.5\n"
    path = _deck(
        tmp_path,
        "cd.csv",
        cd,
        old="cd = 0.46, sref = 178.47",
        new="sref = 178.47, aero_file = 'cd.csv'",
    )
    text = path.read_text().replace("density = 0.0135", "density = 0.0135, speed_of_sound = 240")
    path.write_text(text)
    result = CliRunner().invoke(main, ["check", str(path)])
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert result.stderr.startswith("cd.csv:3:5: CD values of 'parachute' must be >= 0")
    assert "    0.8,-0.5\n        ^" in result.stderr, result.stderr


@pytest.mark.parametrize(
    "header, rows, line, col, message",
    [
        (
            "altitude, density, temperature\n",
            "0.0, 0.015, 210.0\n20000.0, 0.001, -50.0\n",
            3,
            17,
            "table temperature must be > 0 K",
        ),
        (
            "altitude, density, speed_of_sound, pressure\n",
            "0.0, 0.015, 240, 0.0\n20000.0, 0.001, 230, 50.0\n",
            2,
            18,
            "table pressure must be > 0 Pa",
        ),
    ],
)
def test_an_atmosphere_tables_temperature_and_pressure_are_absolute(
    tmp_path, header, rows, line, col, message
):
    """A table's temperature and pressure columns were read and kept, never checked: a
    temperature of -50 (degrees C, not K) passed check."""
    p = _one(_deck(tmp_path, "atm.csv", header + rows, new=TABLE))
    assert message in p.message, p.format()
    assert (p.file.endswith("atm.csv"), p.line, p.col) == (True, line, col), p.format()


def _aero_deck(tmp_path, edit_csv):
    """mars_dgb_aero.deck in ``tmp_path`` with its long-form aero_table edited."""
    shutil.copytree(DECKS / "tables", tmp_path / "tables")
    csv = tmp_path / "tables" / "dgb_aero.csv"
    csv.write_text(edit_csv(csv.read_text()))
    (tmp_path / "m.deck").write_text((DECKS / "mars_dgb_aero.deck").read_text())
    return tmp_path / "m.deck", csv.read_text().splitlines()


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("\n180, ", "\n200, ", "must lie within 0..180 deg (the total angle of attack)"),
        ("\n0, 0.9,", "\n0, 0.6,", "two rows for alpha = 0 deg, mach = 0.6 (data rows 3 and 4)"),
        (", 2.0, ", ", -2.0, ", "Mach grid of 'parachute' must be >= 0"),
    ],
    ids=["alpha-range", "row-twice", "negative-mach"],
)
def test_a_long_form_aero_table_value_is_located_at_its_cell(tmp_path, old, new, message):
    """The long form's values were located at the deck's aero_table key (the other tables
    at their cells since 84b46c4): its grid values are mapped back to the rows they came
    from (a grid value at the first row holding it; a row given twice at the second)."""
    path, lines = _aero_deck(tmp_path, lambda text: text.replace(old, new))
    p = _one(path)
    assert message in p.message, p.format()
    cut = new.strip("\n")
    line = next(
        i
        for i, s in enumerate(lines, start=1)
        if s.startswith(cut) or (cut.startswith(",") and cut in s and not s.startswith("#"))
    )
    if "two rows" in message:
        line += 1  # the second of the two rows
    col = lines[line - 1].index("-2.0") + 1 if "Mach" in message else 1  # else: the alpha cell
    assert (p.file.endswith("dgb_aero.csv"), p.line, p.col) == (True, line, col), p.format()
    assert p.source_line.rstrip("\n") == lines[line - 1]


def test_an_inline_coefficient_grid_value_is_located_at_the_value(tmp_path):
    inline = "aero_alpha_deg = 0, 10, 200, ca = 1, 2, 3"
    text = edit(CASE2, "cd = 0.46, sref = 178.47", f"sref = 178.47, {inline}")
    (tmp_path / "t.deck").write_text(text)
    p = _one(tmp_path / "t.deck")
    assert "found 200 deg (value 3 of 3)" in p.message
    assert p.source_line[p.col - 1 :].startswith("200, ca"), p.format()
