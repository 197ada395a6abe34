"""Deck and table files (issue 9 items 8, 9, 10): regular files only, bounded reads,
CSV cells in the deck's number grammar with located errors, large tables linear."""

from __future__ import annotations

import os

import pytest
from deck_helpers import DECKS

from posttraj.deck.errors import DeckError
from posttraj.deck.load import load_deck, read_regular_file
from posttraj.model import paths

CASE2 = (DECKS / "case2_equilibrium.deck").read_text()
TABLE_ATM = "$atmosphere model = 'table', file = 'atm.csv' $end"


def table_deck(tmp_path, csv_text: str, mode="w"):
    (tmp_path / "t.deck").write_text(
        CASE2.replace("$atmosphere  model = 'constant', density = 0.0135  $end", TABLE_ATM)
    )
    if isinstance(csv_text, bytes):
        (tmp_path / "atm.csv").write_bytes(csv_text)
    else:
        (tmp_path / "atm.csv").write_text(csv_text, newline="")
    return tmp_path / "t.deck"


def problems(path, **kw):
    with pytest.raises(DeckError) as err:
        load_deck(path, **kw)
    return err.value.problems


GOOD = "altitude,density\n0.0,0.015\n10000.0,0.01\n"


def test_good_table_and_crlf(tmp_path):
    atm = load_deck(table_deck(tmp_path, GOOD)).run.system.atmosphere
    assert atm.altitude == (0.0, 10000.0) and atm.density == (0.015, 0.01)
    crlf = load_deck(table_deck(tmp_path, GOOD.replace("\n", "\r\n"))).run.system.atmosphere
    assert crlf == atm
    quoted = '"altitude_km", "density"\n0.0, 1.5d-2\n10.0, 1.0D-2\n'
    assert load_deck(table_deck(tmp_path, quoted)).run.system.atmosphere == atm


@pytest.mark.parametrize(
    ("row", "message", "col"),
    [
        ("1_000.0,0.01", "'_' is not allowed in numbers", 1),
        ("\u0661\u0662,0.01", "digits must be ASCII 0-9", 1),
        ("10000.0,nan", "bad number 'nan'", 9),
        ("10000.0,inf", "bad number 'inf'", 9),
        ("10000.0,1e999", "out of range", 1),
        ("10000.0,0.01\r5.0", "carriage return inside a row", 9),
        ("10000.0," + "7x" * 100_000, "(200000 characters)", 9),
        ("10000.0,'0.01'", "bad number", 9),
        ("10000.0,", "empty cell", 9),
        ("10000.0,0.01,3.0", "row has 3 values, the header has 2", 1),
    ],
)
def test_bad_cells_are_located_errors(tmp_path, row, message, col):
    path = table_deck(tmp_path, "altitude,density\n0.0,0.015\n" + row + "\n")
    (p,) = problems(path)
    assert message in p.message
    assert p.line == 3 and p.file.endswith("atm.csv")
    if message != "out of range" and "characters" not in message:
        assert p.col == col
    assert len(p.format()) < 600  # a huge cell is not echoed whole


def test_many_bad_rows_are_summarised(tmp_path):
    rows = "".join(f"{i}.0,x\n" for i in range(1000))
    probs = problems(table_deck(tmp_path, "altitude,density\n" + rows))
    assert len(probs) == 21 and "980 more problems" in probs[0].message + probs[-1].message


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_fifo_table_is_refused_without_reading(tmp_path):
    """A FIFO table hung `check` forever (it read st_size, then blocked on open)."""
    path = table_deck(tmp_path, GOOD)
    os.remove(tmp_path / "atm.csv")
    os.mkfifo(tmp_path / "atm.csv")
    (p,) = problems(path)
    assert "it is a FIFO, not a regular file" in p.message


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="needs /dev/zero")
def test_devices_are_refused(tmp_path):
    (p,) = problems("/dev/zero")  # read until memory ran out
    assert "it is a device" in p.message
    path = table_deck(tmp_path, GOOD)
    path.write_text(path.read_text().replace("file = 'atm.csv'", "file = '/dev/zero'"))
    (p,) = problems(path, allow_outside_paths=["/dev/zero"])
    assert "it is a device" in p.message


def test_reads_at_most_limit_plus_one(tmp_path):
    f = tmp_path / "x"
    f.write_bytes(b"a" * 1000)
    assert read_regular_file(f, 1000) == b"a" * 1000
    with pytest.raises(OSError, match="larger than 999 bytes"):
        read_regular_file(f, 999)


def test_large_table_is_one_value(tmp_path):
    """200,000 rows: linear to load; one path for a column, rows addressed by index."""
    n = 200_000
    rows = "".join(f"{0.1 * i:.1f},{0.015 - 1e-8 * i:.8e}\n" for i in range(n))
    path = table_deck(tmp_path, "altitude,density\n" + rows)
    run = load_deck(path).run  # speed: benchmarks/deck_paths.py
    listed = paths.list_paths(run)
    assert "atmosphere.density" in listed and not any("density[" in p for p in listed)
    assert paths.path_kind(run, "atmosphere.density") == "table"
    new = paths.set_value(run, f"atmosphere.density[{n - 1}]", 0.001)
    assert new.system.atmosphere.density[n - 1] == 0.001
    assert len(listed) < 200


def test_relative_base_dir(monkeypatch):
    """loads_deck(base_dir='decks') refused every table as leaving the folder."""
    from posttraj.deck.load import loads_deck

    monkeypatch.chdir(DECKS.parent)
    deck = loads_deck((DECKS / "showcase.deck").read_text(), base_dir="decks")
    assert len(deck.run.system.atmosphere.altitude) > 2


@pytest.mark.parametrize(
    ("head", "message"),
    [  # "unknown column" with no suggestion, and a unit of the wrong dimension as unknown
        ("altitude,densty", "unknown column 'densty'; columns are "),
        ("altitude,densty", "; did you mean 'density'?"),
        ("altitude_deg,density", "unit 'deg' does not fit 'altitude', which is a length"),
    ],
)
def test_a_bad_column_name_gets_a_suggestion(tmp_path, head, message):
    path = table_deck(tmp_path, head + "\n0.0,0.015\n10000.0,0.01\n")
    got = problems(path)
    assert any(message in p.message and p.line == 1 for p in got), [p.message for p in got]


def test_a_table_out_of_order_names_the_value(tmp_path):
    """Non-increasing altitudes (or a density <= 0) in a table file were reported at the
    deck's file key with no word of where in the file: the message now gives the value's
    place and the two values (value 3 of 4: its data row)."""
    bad = "altitude,density\n0.0,0.015\n5000.0,0.012\n3000.0,0.013\n9000.0,0.01\n"
    (p,) = problems(table_deck(tmp_path, bad))
    assert "table altitudes must be strictly increasing" in p.message
    assert "(value 3 of 4, 3000.0 m after 5000.0 m)" in p.message
    (p,) = problems(table_deck(tmp_path, "altitude,density\n0.0,0.015\n5000.0,0.0\n"))
    assert "found 0.0 (value 2 of 2)" in p.message


@pytest.mark.parametrize(
    ("head", "message"),
    [
        ("altitude_deg,density", "unit 'deg' does not fit 'altitude', which is a length"),
        ("altitude,densty", "unknown column 'densty'; columns are "),
    ],
)
def test_a_bad_required_column_is_one_problem(tmp_path, head, message):
    """A header cell naming a required column with a misfitting unit (or misspelt) gave a
    second, follow-on problem "table needs a column 'altitude'" for the same mistake."""
    (p,) = problems(table_deck(tmp_path, head + "\n0.0,0.015\n10000.0,0.01\n"))
    assert message in p.message and p.line == 1, p.message


def test_a_material_table_with_load_deg_is_one_problem(tmp_path):
    (tmp_path / "t.deck").write_text(
        CASE2.replace("l0 = 1.832,   k = 60000.0", "l0 = 1.832, material_file = 'nylon.csv'")
    )
    (tmp_path / "nylon.csv").write_text("strain,load_deg\n0.0,0.0\n0.02,400.0\n0.05,1500.0\n")
    (p,) = problems(tmp_path / "t.deck")
    assert "unit 'deg' does not fit 'load', which is a force" in p.message
    assert (p.line, p.col) == (1, 8)
