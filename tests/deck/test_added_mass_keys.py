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


REEFED = """$run  t_max = 100.0, dt = 0.002, output_dt = 0.01  $end
$planet  mu = 3.986004418e14, r_equator = 6378137.0  $end
$atmosphere  model = 'constant', density = 1.0  $end
$wind  altitude = 0.0, 1.0e4, east = 10.0, 10.0, north = 0.0, 0.0, up = 0.0, 0.0  $end
$body  name = 'main', dof = 3, mass = 20.0, shape = 'canopy', cd = 0.8, sref = 100.0,
       inflated_diameter = 8.0, attach = 'riser', 0, 0, 0  $end
$body  name = 'veh', dof = 3, mass = 200.0, cd = 0.0, attach = 'a', 0, 0, 0  $end
$line  name = 'riser', from = 'main.riser', to = 'veh.a', l0 = 10.0, k = 5.0e4, c = 500.0  $end
$canopy  body = 'main', cds_initial = 1.0  $end
$stage  canopy = 'main', name = 'reefed', cds = 20.0, n = 2, fill_time = 0.5  $end
$stage  canopy = 'main', name = 'full', disreef_delay = 2.0, n = 2, fill_time = 1.0  $end
$initial  body = 'veh', altitude = 3000.0, velocity_enu = 0, 0, -40  $end
$initial  body = 'main', relative_to = 'veh', offset_enu = 0, 0, 9.99, velocity_enu = 0, 0, -40  $end
$phase  name = 'p1', end = 'time', value = 1.0  $end
$phase  name = 'p2', SET, end = 'time', value = 3.0  $end
"""


@pytest.mark.parametrize(
    "setting, why",
    [
        # m_a = k rho (pi/6) D^3: 170.7 -> 85.3 kg at the phase start, no impulse
        ("set = 'atmosphere.density', 0.5", "follows the density"),
        ("set = 'atmosphere.density_kg_per_m3', 0.5", "follows the density"),
        # the reefed stage's fill fraction 20 / (cd sref): 0.25 -> 0.5, m_a 21.3 -> 60.3 kg
        ("set = 'main.sref', 50.0", "follows its fill fraction"),
        ("set = 'main.cd', 0.4", "follows its fill fraction"),
        # the air speed jumped 22.0 -> 26.2 m/s with the body's velocity unchanged
        ("set = 'wind.scale', 2.0", "would change at once the velocity of the air"),
        ("set = 'planet.omega', 1.0e-4", "would change at once the velocity of the air"),
    ],
)
def test_a_later_phase_set_that_makes_the_added_mass_jump_is_a_located_error(setting, why):
    """A phase set of the density (a canopy with inflated_diameter), of a reefed canopy's
    cd or sref, or of the wind, made the added mass (or the air velocity it moves in) jump
    at the phase start without the impulse that goes with it, and the run said OK."""
    text = REEFED.replace("SET", setting)
    with pytest.raises(DeckError) as exc:
        loads_deck(text, source="bad.deck")
    got = str(exc.value)
    assert why in got and "an impulse the equations do not carry" in got, got
    row = text.splitlines()[-1]
    col = row.index("'", row.index("set")) + 1
    assert f"bad.deck:{line_of(text, 'p2')}:{col}:" in got, got
    # the first phase's set acts before the run starts: no jump, no error
    first = REEFED.replace(", SET", "").replace(
        "name = 'p1',", "name = 'p1', " + setting.replace("_kg_per_m3", "") + ","
    )
    loads_deck(first, source="ok.deck")


def test_a_later_phase_fill_of_a_body_with_added_mass_is_refused():
    """A phase fill after the first sets the body's inflated fraction to
    fill_initial_fraction at once (1 -> 0.1 here), and its added mass with it."""
    text = GUSTY.replace(", set = 'ball.added_mass', 0.0", ", fill = 'ball', fill_time = 1.0")
    text = text.replace("fill_time = 1.0", "fill_time = 1.0, fill_initial_fraction = 0.1")
    with pytest.raises(DeckError) as exc:
        loads_deck(text, source="bad.deck")
    assert "a fill of 'ball' starting at phase 'p2' (not the first)" in str(exc.value)
    assert f"bad.deck:{line_of(text, 'p2')}:" in str(exc.value)


def test_a_later_phase_set_of_the_density_is_refused_in_the_api():
    import dataclasses as dc

    from posttraj.executive.run import simulate

    run = loads_deck(REEFED.replace(", SET", "")).run
    ph = dc.replace(run.phases[1], set=(("atmosphere.density", 0.5),))
    with pytest.raises(ValueError, match="follows the density"):
        simulate(dc.replace(run, phases=(run.phases[0], ph)))


def test_a_later_phase_set_of_sref_is_fine_when_every_stage_gives_its_drag_area():
    """The fill fraction CdS / CdS_full reads cd * sref only through a stage without a
    cds: with every stage's drag area given, the set changes no added mass."""
    text = REEFED.replace("SET", "set = 'main.sref', 50.0").replace(
        "name = 'full', disreef_delay", "name = 'full', cds = 80.0, disreef_delay"
    )
    loads_deck(text, source="ok.deck")


# REEFED with a 1-cosine gust over t = 5 .. 7 s (p2 starts at t = 1 s)
GUST = REEFED.replace(
    "$wind  altitude", "$gust  start_time = 5.0, duration = 2.0, east = 6.0  $end\n$wind  altitude"
)
CALM = GUST.replace("east = 10.0, 10.0", "east = 0.0, 0.0")


@pytest.mark.parametrize(
    "text, setting",
    [
        (GUST, "set = 'gust.start_time', 8.0"),  # before and after: no gust at t = 1 s
        (GUST, "set = 'gust.amplitude_enu[0]', 9.0"),
        (GUST, "set = 'gust.duration', 3.0"),
        (CALM, "set = 'wind.scale', 2.0"),  # a calm table: no wind to scale
    ],
)
def test_a_later_phase_set_of_a_still_gust_or_a_calm_wind_is_accepted(text, setting):
    """A phase set of gust.* was refused as 'would change at once the velocity of the
    air' even when the gust blows neither before nor after the set at the phase's start
    (its 1-cosine wind is 0 outside its window), and a set of wind.* with a calm table."""
    run = loads_deck(text.replace("SET", setting), source="ok.deck").run
    assert run.phases[1].set


@pytest.mark.parametrize(
    "p1_end, setting, why",
    [
        # the new window holds p2's start (t = 1 s): the air jumps by 6 * 0.5 m/s east
        ("end = 'time', value = 1.0", "set = 'gust.start_time', 0.0", "would jump from (0, 0, 0)"),
        # p2 starts while the gust blows (t = 6 s): the gust would vanish at once
        ("end = 'time', value = 6.0", "set = 'gust.start_time', 20.0", "to (0, 0, 0) m/s"),
        # p1 ends at an event: p2 may start while the gust blows
        (
            "end = 'altitude', target = 'veh', value = 2900.0",
            "set = 'gust.start_time', 20.0",
            "the phase may start at any t in 0 .. 100 s",
        ),
    ],
)
def test_a_later_phase_set_of_a_blowing_gust_is_refused(p1_end, setting, why):
    text = GUST.replace("SET", setting).replace("end = 'time', value = 1.0", p1_end, 1)
    text = text.replace("end = 'time', value = 3.0", "end = 'time', value = 30.0")
    with pytest.raises(DeckError) as exc:
        loads_deck(text, source="bad.deck")
    got = str(exc.value)
    assert "would change at once the velocity of the air" in got and why in got, got
    assert f"bad.deck:{line_of(text, 'p2')}:" in got, got
