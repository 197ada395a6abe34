"""Deck language gaps a namelist user hits (issue 8 item 8) and echoed-line hygiene
(issue 9 item 19).  Each case is the minimal deck edit that failed before."""

from __future__ import annotations

import pytest
from deck_helpers import DECKS, edit, line_of

from posttraj.deck.errors import DeckError, Problem
from posttraj.deck.load import loads_deck
from posttraj.deck.parse import MAX_VALUES, parse_deck

CASE2 = (DECKS / "case2_equilibrium.deck").read_text()
VEL = "  velocity_enu = 0.0, 0.0, 0.0\n  euler_deg"


def load(text, overrides=()):
    return loads_deck(text, source="x.deck", overrides=overrides)


def _vel(run):
    return next(b for b in run.initial.bodies if b.name == "lander").velocity_enu


def problems(text, overrides=()):
    with pytest.raises(DeckError) as err:
        load(text, overrides)
    return err.value.problems


@pytest.mark.parametrize(
    ("old", "new", "path", "value"),
    [
        ("mass = 16.0", "mass_kg = 16.0", "parachute", 16.0),
        ("altitude = 8400.0", "altitude_m = 8400.0", "altitude", 8400.0),
        ("k = 60000.0", "k_N_per_m = 60000.0", "k", 60000.0),
        ("c = 600.0", "c_N_s_per_m = 600.0", "c", 600.0),
        ("l0 = 1.832", "l0_m = 1.832", "l0", 1.832),
        ("t_max = 60.0", "t_max_s = 60.0", "t_max", 60.0),
        ("density = 0.0135", "density_kg_per_m3 = 0.0135", "density", 0.0135),
    ],
)
def test_si_suffix_restating_the_unit_is_accepted(old, new, path, value):
    assert load(edit(CASE2, old, new)).run == load(CASE2).run


@pytest.mark.parametrize(
    ("new", "message"),
    [
        ("altitude_furlong = 8400.0", "unknown unit 'furlong' in 'altitude_furlong'"),
        ("altitude_deg = 8400.0", "unit 'deg' does not fit 'altitude', which is a length"),
    ],
)
def test_bad_suffix_lists_the_valid_ones_and_nothing_else(new, message):
    (p,) = problems(edit(CASE2, "altitude = 8400.0", new))  # no "missing 'altitude'"
    assert message in p.message
    assert (
        "altitude_km" in p.message and "altitude_ft" in p.message and "'altitude' (SI)" in p.message
    )
    assert p.line == line_of(CASE2, "altitude = 8400.0")


def test_dimensionless_key_with_a_suffix():
    (p,) = problems(edit(CASE2, "cd = 0.46", "cd_deg = 0.46"))
    assert "'cd' is dimensionless" in p.message


def test_misspelt_key_is_not_read_as_a_unit():
    (p,) = problems(edit(CASE2, "l0 = 1.832", "l0_mm_ = 1.832"))
    assert "l0" in p.message


def test_fortran_element_assignment_is_one_based():
    run = load(edit(CASE2, VEL, "  velocity_enu(3) = -50.0\n  euler_deg")).run
    assert _vel(run) == (0.0, 0.0, -50.0)
    both = load(
        edit(CASE2, VEL, "  velocity_enu = 1.0, 2.0, 3.0, velocity_enu(2) = 7.0\n  euler_deg")
    )
    assert _vel(both.run) == (1.0, 7.0, 3.0)
    run = load(edit(CASE2, VEL, "  velocity_enu(2) = 4.0, 5.0\n  euler_deg")).run  # fills on
    assert _vel(run) == (0.0, 4.0, 5.0)
    run = load(edit(CASE2, VEL, "  velocity_enu_km_per_h(1) = 36.0\n  euler_deg")).run
    assert _vel(run) == pytest.approx((10.0, 0.0, 0.0))
    run = load(
        edit(
            CASE2,
            "inertia = 253.7, 1126.5, 1126.5",
            "inertia = 253.7, 1126.5, 1126.5\n inertia(1) = 300.0",
        )
    ).run
    assert run.system.bodies[0].inertia[0] == 300.0


@pytest.mark.parametrize(
    ("new", "message"),
    [
        (
            "velocity_enu(4) = -50.0",
            "element 4 of 'velocity_enu' is out of range: 'velocity_enu' has 3 elements, numbered 1 to 3",
        ),
        ("velocity_enu(3) = -50.0, 1.0", "element 4 of 'velocity_enu' is out of range"),
        ("velocity_enu(0) = -50.0", "element numbers count from 1"),
        ("velocity_enu(x) = -50.0", "takes a whole element number"),
        ("velocity_enu(2) = -5.0, velocity_enu(2) = 3.0", "'velocity_enu(2)' is given twice"),
        ("altitude(1) = 5.0", "'altitude' is a single value, not a list"),
    ],
)
def test_element_assignment_errors_are_one_and_located(new, message):
    text = edit(CASE2, VEL, f"  {new}\n  euler_deg")
    if new.startswith("altitude"):
        text = edit(CASE2, "altitude = 8400.0,", "altitude = 8400.0, altitude(1) = 5.0,")
    (p,) = problems(text)
    assert message in p.message
    assert p.line == line_of(text, new.split(" ")[0])


def test_misspelt_group_gives_one_error():
    (p,) = problems(edit(CASE2, "$atmosphere ", "$atmosphre "))
    assert "unknown group '$atmosphre'; did you mean 'atmosphere'?" in p.message


def test_missing_attach_point_lists_existing_ones():
    (p,) = problems(edit(CASE2, "to = 'lander.riser_1'", "to = 'lander.riser_9'"))
    assert "its attach points are 'lander.riser_1', 'lander.riser_2', 'lander.riser_3'" in p.message


@pytest.mark.parametrize(
    ("override", "message"),
    [
        (
            "initial.lander.altitude_deg=3",
            "unit 'deg' does not fit 'initial.lander.altitude', which is a length",
        ),
        ("initial.lander.altitude_furlong=3", "unknown unit 'furlong'"),
        ("parachute.cd_deg=3", "'parachute.cd' is dimensionless"),
    ],
)
def test_set_with_a_unit_suffix_gets_the_deck_message(override, message):
    (p,) = problems(CASE2, [override])
    assert message in p.message
    assert p.file == "--set#1"
    assert (
        next(
            b
            for b in load(CASE2, ["initial.lander.altitude_km=9"]).run.initial.bodies
            if b.name == "lander"
        ).altitude
        == 9000.0
    )


@pytest.mark.parametrize(
    ("override", "message"),
    [
        # an unknown confluence model was a KeyError traceback (the load estimate)
        ("confluence.model=banana", "must be one of equilibrium, point_mass, not 'banana'"),
        # an unknown integrator ran as dp54, an unknown touchdown as a failure
        ("run.integrator=banana", "integrator must be one of rk4, dp54, not 'banana'"),
        ("run.touchdown=banana", "touchdown must be one of expected, failure, not 'banana'"),
    ],
)
def test_set_of_a_text_value_outside_its_choices_is_refused(override, message):
    (p,) = problems(CASE2, [override])
    assert message in p.message and p.file == "--set#1"


@pytest.mark.parametrize(
    ("target", "bad"), [("confluence.model", "banana"), ("run.touchdown", "nah")]
)
def test_a_text_choice_outside_its_choices_is_a_located_check_error(target, bad):
    """A campaign's 'choice' dispersion of a text value is checked choice by choice (it
    was accepted, then every run drawing it failed)."""
    text = CASE2 + (
        f"\n$montecarlo n = 4 $end\n$dispersion target = '{target}', distribution = 'choice',"
        f" choices = '{bad}' $end\n"
    )
    (p,) = problems(text)
    assert f"choice '{bad}':" in p.message and "must be one of" in p.message
    assert p.line == text.count("\n", 0, text.index(f"'{bad}'")) + 1


def test_a_point_mass_choice_without_an_initial_state_is_a_located_check_error():
    """`choices = 'equilibrium', 'point_mass'` for a confluence with no $initial was
    accepted: every run drawing 'point_mass' failed ('needs an initial state')."""
    text = CASE2 + (
        "\n$montecarlo n = 4 $end\n$dispersion target = 'confluence.model', "
        "distribution = 'choice', choices = 'equilibrium', 'point_mass' $end\n"
    )
    text = text.replace("model = 'equilibrium'  $end", "model = 'equilibrium', mass = 1.0  $end")
    (p,) = problems(text)
    assert "choice 'point_mass': it makes 'confluence' a point mass, which needs an $initial" in (
        p.message
    )
    assert p.line == text.count("\n", 0, text.index("'point_mass' $end")) + 1
    given = text + (
        "$initial confluence = 'confluence', relative_to = 'lander', "
        "offset_enu = 0.0, 0.0, 1.511415 $end\n"
    )
    load(given)  # with its initial state it is fine


def test_simulate_refuses_text_values_outside_their_choices():
    """The Python API (and a campaign's dispersed run) gets the same refusal."""
    import dataclasses

    from posttraj.executive.run import simulate

    run = load(CASE2).run
    for bad in (
        dataclasses.replace(run, integrator="rk5"),
        dataclasses.replace(run, touchdown="x"),
    ):
        with pytest.raises(ValueError, match="must be one of"):
            simulate(bad)


def test_phase_set_with_a_unit_suffix():
    text = edit(CASE2, "value = 60.0  $end", "value = 60.0, set = 'parachute.sref_deg', 1.0 $end")
    (p,) = problems(text)
    assert (
        "'set' path: unit 'deg' does not fit 'parachute.sref', which is an area" in p.message
    )  # not 'a area'


# -- issue 9 item 19: control characters in echoed lines ---------------------------
@pytest.mark.parametrize("evil", ["\x1b[2J\x1b[31m", "\u202e", "\x07", "\x9b"])
def test_echoed_line_escapes_control_characters(evil):
    text = edit(CASE2, "mass = 16.0", f"mas = 16.0 ! {evil}")
    (p,) = problems(text)
    shown = p.format()
    assert evil not in shown and all(c.isprintable() or c == "\n" for c in shown)
    assert "\\x" in shown or "\\u" in shown
    caret_line = shown.split("\n")[2]
    echoed = shown.split("\n")[1]
    assert echoed[caret_line.index("^") :].startswith("mas")


def test_echoed_long_line_is_cut_around_the_column():
    p = Problem("f", 1, 50_001, "m", "x" * 50_000 + "BAD" + "y" * 50_000)
    echoed, caret = p.format().split("\n")[1:]
    assert len(echoed) < 200 and echoed[caret.index("^") :].startswith("BAD")


# -- issue 9 item 7: the expanded size of a deck is bounded -------------------------
def test_repeats_add_up_to_a_bounded_deck():
    """1.5 KB of 'cd_mach = 100000*0.5' lines took 18 s and 1.6 GB; now one located error."""
    line = "  cd_mach = 100000*0.5\n"
    text = "$body name = 'b'\n" + line * 100 + "$end\n"
    assert len(text) < 2500
    with pytest.raises(DeckError) as err:
        parse_deck(text, "big.deck")
    (p,) = err.value.problems
    assert f"more than {MAX_VALUES:,} values" in p.message
    assert p.line == 1 + MAX_VALUES // 100_000  # 'b' is one value too
