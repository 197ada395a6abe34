"""Added-mass values a body's model would ignore are located errors, not silently dropped.

With ``inflated_diameter`` the added mass comes from geometry, k rho (pi/6) D^3: a given
``added_mass = 5.0`` beside it was accepted and replaced (the run used 3-4 kg from the
diameter, docs/PHYSICS.md); the geometric coefficients without a diameter, and a lateral
added mass or an apparent inertia on a point mass, act on nothing either.
"""

from __future__ import annotations

import pytest
from deck_helpers import DECKS, edit, line_of

from posttraj.deck.errors import DeckError
from posttraj.deck.load import loads_deck

MARS = DECKS / "mars_dgb_aero.deck"
CLUSTER = DECKS / "cluster_3mains.deck"


@pytest.mark.parametrize(
    "deck, old, new, marker, message",
    [
        (
            MARS,
            "inflated_diameter = 10.55",
            "inflated_diameter = 10.55, added_mass = 5.0",
            "added_mass = 5.0",
            "'parachute' takes its added mass and inertia from inflated_diameter: "
            "added_mass would not be used",
        ),
        (
            MARS,
            "inflated_diameter = 10.55",
            "inflated_diameter = 10.55, added_inertia = 200.0",
            "added_inertia = 200.0",
            "added_inertia would not be used",
        ),
        (
            MARS,
            "inertia = 238.02, 179.13, 212.51",
            "inertia = 238.02, 179.13, 212.51, added_mass = 9.0, added_mass_coefficient = 0.4",
            "added_mass_coefficient = 0.4",
            "'lander' has no inflated_diameter: added_mass_coefficient would not be used",
        ),
        (
            CLUSTER,
            "$body  name = 'main_1', dof = 3, mass = 120.0,",
            "$body  name = 'main_1', dof = 3, mass = 120.0, added_mass = 50.0, "
            "added_mass_lateral = 20.0,",
            "added_mass_lateral = 20.0",
            "'main_1' is a point mass (dof = 3): it uses the axial added mass in every direction",
        ),
    ],
)
def test_ignored_added_mass_values_are_located_errors(deck, old, new, marker, message):
    text = edit(deck.read_text(), old, new)
    with pytest.raises(DeckError) as exc:
        loads_deck(text, source="bad.deck", base_dir=DECKS)
    got = str(exc.value)
    assert message in got, got
    assert f"bad.deck:{line_of(text, marker)}:" in got, got


def test_the_values_each_model_uses_still_load():
    text = edit(MARS.read_text(), "inflated_diameter = 10.55", "added_mass = 5.0")
    loads_deck(text, source="ok.deck", base_dir=DECKS)  # given: no error
    loads_deck(MARS.read_text(), source="ok.deck", base_dir=DECKS)  # geometry


GUSTY = """$run  title = 'a', t_max = 10, dt = 0.01  $end
$planet  name = 'flat', mu = 1e-20, r_equator = 1.0e6  $end
$atmosphere  model = 'constant', density = 1.2  $end
$body  name = 'ball', dof = 3, mass = 10.0, added_mass = 30.0  $end
$initial  body = 'ball', altitude = 1000.0, velocity_enu = 10, 0, 0  $end
$phase  name = 'p1', end = 'time', value = 1.0  $end
$phase  name = 'p2', end = 'time', value = 2.0, set = 'ball.added_mass', 0.0  $end
"""


@pytest.mark.parametrize("key", ["added_mass", "added_mass_kg", "inflated_diameter"])
def test_a_phase_set_of_an_added_mass_is_a_located_error(key):
    """A phase set of the added mass: 30 -> 0 kg raised a KeyError traceback (the added-mass
    columns of the two phases differ); any change at once is an impulse the equations do
    not carry (the rule of an 'instant' canopy stage)."""
    text = GUSTY.replace("'ball.added_mass', 0.0", f"'ball.{key}', 0.0")
    with pytest.raises(DeckError) as exc:
        loads_deck(text, source="bad.deck")
    got = str(exc.value)
    assert "is not a model value a phase can change (a body's added mass" in got, got
    assert f"bad.deck:{line_of(text, 'p2')}:" in got, got


def test_a_phase_set_of_an_added_mass_is_refused_in_the_api():
    import dataclasses as dc

    from posttraj.executive.run import simulate

    run = loads_deck(GUSTY.replace(", set = 'ball.added_mass', 0.0", "")).run
    ph = dc.replace(run.phases[1], set=(("ball.added_mass", 0.0),))
    with pytest.raises(ValueError, match="a body's added mass that changes at once"):
        simulate(dc.replace(run, phases=(run.phases[0], ph)))
