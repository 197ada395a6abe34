"""`posttraj check` warns of a step that is stable but does not resolve a line mode's
loads (|lambda| dt > 1 for an underdamped mode): such a run ended COMPLETED with its
snatch peak several % low and no word (two masses on an undamped line, RK4 at dt 0.01 s:
-4.7 % at omega dt = 1.5, -33 % at 2.35, inside the stability region that check enforces).

Reference: the closed-form snatch of two free masses on a linear spring, peak
T = mu v omega (mu the reduced mass, v the relative speed): 273 kN here.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from posttraj.deck.load import load_deck
from posttraj.executive.run import simulate
from posttraj.model.stability import resolution_warnings

DECKS = Path(__file__).resolve().parents[2] / "decks"
DECK = """
$run  title = 'two masses, one undamped line', t_max = 0.05, dt = 0.01 $end
$planet name = 'earth', mu = 3.986004418e14, r_equator = 6378137.0 $end
$atmosphere model = 'constant', density = 0.0 $end
$body name = 'anchor', dof = 3, mass = 1000.0, attach = 'p', 0.0, 0.0, 0.0 $end
$body name = 'puller', dof = 3, mass = 100.0, attach = 'p', 0.0, 0.0, 0.0 $end
$line name = 'tether', from = 'anchor.p', to = 'puller.p', l0 = 10.0, k = 2.05e6 $end
$initial body = 'anchor', altitude = 100000.0 $end
$initial body = 'puller', relative_to = 'anchor', offset_enu = 9.99, 0.0, 0.0,
         velocity_enu = 20.0, 0.0, 0.0 $end
$phase name = 'coast', end = 'time', value = 0.05 $end
"""
MU = 1000.0 * 100.0 / 1100.0


@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    path = tmp_path_factory.mktemp("resolution") / "tether.deck"
    path.write_text(DECK)
    return load_deck(path).run  # passes check: stable to dt 0.0198 s


def test_a_stable_but_coarse_step_is_warned_of(coarse):
    (warning,) = resolution_warnings(coarse)
    assert "phase 'coast': dt = 0.01 s is stable but coarse for line 'tether'" in warning
    assert "|lambda| dt = 1.5" in warning and "dt <= 0.00333 s" in warning
    # the figure the warning gives: the peak ~5 % low (mu v omega = 273 kN)
    peak = simulate(coarse).peaks.tension["tether"].value
    exact = MU * 20.0 * (2.05e6 / MU) ** 0.5
    assert peak / exact - 1 == pytest.approx(-0.047, abs=0.01)
    fine = dataclasses.replace(coarse, dt=0.0033, output_dt=0.0033)
    assert resolution_warnings(fine) == []
    assert simulate(fine).peaks.tension["tether"].value == pytest.approx(exact, rel=2e-3)


def test_no_bundled_deck_is_warned_of():
    """The bundled decks resolve their modes (the paper's riser at omega dt 0.73; the
    showcase's overdamped 1 kg swivel at |lambda| dt 1.09, a decay RK4 follows)."""
    for path in sorted(DECKS.glob("*.deck")):
        assert resolution_warnings(load_deck(path).run) == [], path.name
