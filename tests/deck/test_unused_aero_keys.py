"""Aerodynamic values a body's model would ignore are located errors, not silently kept.

A CD vs Mach table replaces ``cd`` on a body without a $canopy group (its drag area is
CD(Mach) * sref, core.rhs.drag_area), yet ``cd = 1.2`` beside ``aero_file`` loaded and
did nothing (a trade of it changed nothing; ``--set lander.cd`` was already refused).
Coefficient tables replace the CD model; ``lref`` and ``aero_axis`` act only with them.
A canopy's stages do read ``cd`` beside a table (each stage's area times CD(M) / cd).
"""

from __future__ import annotations

import pytest
from deck_helpers import DECKS, edit, line_of

from posttraj.deck.errors import DeckError
from posttraj.deck.load import loads_deck

CASE2 = DECKS / "case2_equilibrium.deck"
DROP = DECKS / "earth_droptest.deck"
LANDER = "name = 'lander', dof = 6, mass = 761.0, shape = 'capsule'"
SOUND = ("density = 0.0135", "density = 0.0135, speed_of_sound = 240.0")


def _case2(extra: str) -> str:
    text = edit(CASE2.read_text(), *SOUND)
    return edit(text, LANDER, f"{LANDER}, {extra}")


@pytest.mark.parametrize(
    "extra, marker, message",
    [
        (
            "cd = 1.2, sref = 2.0, aero_file = 'tables/dgb_cd_mach.csv'",
            "cd = 1.2",
            "'lander' has a CD vs Mach table, which replaces cd (its drag area is "
            "CD(Mach) * sref): cd = 1.2 would not be used",
        ),
        (
            "cd = 1.2, sref = 2.0, cd_mach = 0.0, 2.0, cd_values = 1.0, 1.1",
            "cd = 1.2",
            "cd = 1.2 would not be used",
        ),
        (
            "cd = 1.0, sref = 2.0, lref = 1.5, aero_table = 'tables/dgb_aero.csv'",
            "cd = 1.0",
            "'lander' has coefficient tables (ca, cn, cm), which replace the CD model: "
            "cd = 1.0 would not be used",
        ),
        ("lref = 2.0", "lref = 2.0", "'lander' has no coefficient tables: lref would not be used"),
        (
            "aero_axis = -1",
            "aero_axis = -1",
            "'lander' has no coefficient tables: aero_axis would not be used",
        ),
    ],
)
def test_ignored_aero_values_are_located_errors(extra, marker, message):
    text = _case2(extra)
    with pytest.raises(DeckError) as exc:
        loads_deck(text, source="bad.deck", base_dir=DECKS)
    got = str(exc.value)
    assert message in got, got
    line = line_of(text, marker)
    col = text.splitlines()[line - 1].index(marker) + 1
    assert f"bad.deck:{line}:{col}:" in got, got


def test_the_values_each_model_uses_still_load():
    loads_deck(_case2("sref = 2.0, aero_file = 'tables/dgb_cd_mach.csv'"), base_dir=DECKS)
    loads_deck(_case2("cd = 1.2, sref = 2.0"), base_dir=DECKS)
    # a canopy reads cd beside its table (its stages' drag areas scale by CD(M) / cd)
    text = edit(
        DROP.read_text(),
        "cd = 0.795, sref = 490.87 ",
        "cd = 0.795, aero_file = 'tables/dgb_cd_mach.csv', sref = 490.87 ",
    )
    loads_deck(text, base_dir=DECKS)
