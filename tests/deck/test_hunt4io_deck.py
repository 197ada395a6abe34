"""Deck inputs a new user brings that the bundled decks do not: line endings of other
systems, and values the deck accepted but the model could not use as written. Each case
is the minimal deck edit that passed check (or misread the deck) before."""

from __future__ import annotations

import pytest
from deck_helpers import DECKS, edit, line_of

from posttraj.deck.errors import DeckError
from posttraj.deck.load import load_deck, loads_deck

CASE2 = (DECKS / "case2_equilibrium.deck").read_text()


def load(text):
    return loads_deck(text, source="x.deck")


def problems(text):
    with pytest.raises(DeckError) as err:
        load(text)
    return err.value.problems


# -- line endings ---------------------------------------------------------------------
def test_a_deck_with_classic_mac_line_endings_reads_like_the_lf_one():
    """Lone CR line endings: the deck was one line, its first '!' comment hid the rest
    ('the deck has no $planet group' x 4)."""
    lf = load(CASE2).run
    cr = load(CASE2.replace("\n", "\r")).run
    assert cr == lf
    assert load(CASE2.replace("\n", "\r\n")).run == lf


def test_errors_in_a_cr_deck_point_at_the_right_line():
    text = edit(CASE2, "mass = 16.0", "mas = 16.0").replace("\n", "\r")
    (p,) = problems(text)
    assert p.line == line_of(CASE2, "mass = 16.0") and "did you mean 'mass'" in p.message
    assert p.source_line == "  name = 'parachute', dof = 6, mas = 16.0, shape = 'canopy'"


def test_a_table_with_cr_line_endings_reads_and_locates(tmp_path):
    (tmp_path / "atm.csv").write_bytes(b"altitude_km,density\r0,0.015\r10,0.008\r20,x\r")
    deck = tmp_path / "t.deck"
    deck.write_text(
        edit(
            CASE2,
            "$atmosphere  model = 'constant', density = 0.0135  $end",
            "$atmosphere  model = 'table', file = 'atm.csv'  $end",
        )
    )
    with pytest.raises(DeckError) as err:
        load_deck(deck)
    (p,) = err.value.problems
    assert p.file.endswith("atm.csv") and (p.line, p.col) == (4, 4) and "'x'" in p.message
    (tmp_path / "atm.csv").write_bytes(b"altitude_km,density\r0,0.015\r10,0.008\r")
    atm = load_deck(deck).run.system.atmosphere
    assert tuple(atm.altitude) == (0.0, 10000.0) and tuple(atm.density) == (0.015, 0.008)
