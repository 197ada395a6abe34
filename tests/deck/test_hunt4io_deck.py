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


# -- values the model could not use as written ----------------------------------------
@pytest.mark.parametrize(
    ("old", "new", "key_line"),
    [
        ("cd = 0.46, sref = 178.47", "cd = 0.46, sref = 0.0", "sref = 0.0"),
        ("cd = 0.46, sref = 178.47", "cd = 0.46", "$body"),  # sref left out: 0
    ],
)
def test_a_drag_coefficient_without_a_reference_area_is_refused(old, new, key_line):
    """cd 0.46 with sref 0 (given or left out) passed check and flew without drag."""
    text = edit(CASE2, old, new)
    (p,) = problems(text)
    assert p.line == line_of(text, key_line)
    assert "sref of 'parachute' is 0 m^2 with cd = 0.46" in p.message
    assert "its drag CD*S would be 0" in p.message
    load(edit(CASE2, old, "cd = 0.0, sref = 0.0"))  # no drag, said so: fine


# -- $phase set ---------------------------------------------------------------------
DESCENT = "$phase  name = 'descent', end = 'time', value = 60.0  $end"
FIRST = "$phase name = 'a', end = 'time', value = 0.2 $end\n"


def _phases(second: str) -> str:
    return edit(CASE2, DESCENT, FIRST + second).replace("t_max = 60.0", "t_max = 0.4")


def test_a_phase_sets_a_vector_path_with_all_its_values():
    """'parachute.cp', 1.0, 0.5, 0.0 was refused with "'parachute.cp' takes a number
    here, not 1.0"; decks/README.md says a vector path without an index takes all its
    values. The vector set acts as the three element sets do, bit for bit, and the
    effective deck writes it back."""
    from posttraj.deck.writer import runspec_to_deck
    from posttraj.executive.run import simulate

    end = ", end = 'time', value = 0.4 $end"
    whole = load(_phases("$phase name = 'b', set = 'parachute.cp', 1.0, 0.5, 0.0" + end)).run
    each = load(
        _phases(
            "$phase name = 'b', set = 'parachute.cp[0]', 1.0, 'parachute.cp[1]', 0.5,\n"
            "  set = 'parachute.cp[2]', 0.0" + end
        )
    ).run
    assert whole.phases[1].set == (("parachute.cp", (1.0, 0.5, 0.0)),)
    assert load(runspec_to_deck(whole)).run == whole
    a, b = simulate(whole), simulate(each)
    after = a["time"] > 0.2 + 1e-9
    assert after.any()
    for name in ("parachute.aero_moment_B[1]", "parachute.aero_moment_B[2]", "lander.altitude"):
        assert a[name].tobytes() == b[name].tobytes(), name
    nominal = simulate(load(_phases("$phase name = 'b'" + end)).run)
    moment = "parachute.aero_moment_B[2]"  # cp off the axis: a yawing moment
    assert (nominal[moment][after] == 0.0).all()
    assert (abs(a[moment][after]) > 0.1).all()  # q Sref CD x 0.5 m at ~2-3 m/s


@pytest.mark.parametrize(
    ("sets", "message"),
    [
        (
            "set = 'parachute.cd', 0.5, set = 'parachute.cd', 0.6",
            "this phase sets 'parachute.cd' twice (first on line",
        ),
        (
            "set = 'parachute.ixx', 300.0, set = 'parachute.inertia[0]', 310.0",
            "this phase sets 'parachute.inertia[0]' and 'parachute.ixx'",
        ),
        (
            "set = 'parachute.cp', 1.0, 0.0, 0.0, 'parachute.cp[1]', 0.2",
            "this phase sets 'parachute.cp[1]' and 'parachute.cp'",
        ),
        ("set = 'parachute.cp', 1.0, 0.0", "'set' path 'parachute.cp' takes 3 values, got 2"),
        ("set = 'parachute.cd', 0.5, 0.6", "'set' path 'parachute.cd' takes one value, got 2"),
        ("set = 'parachute.cd', 'x'", "'parachute.cd' takes a number here, not 'x'"),
        ("set = 0.5", "'set' takes a quoted path and its value"),
    ],
)
def test_phase_set_mistakes_are_one_located_error(sets, message):
    """The same value set twice in one phase passed check (the later silently won)."""
    text = _phases(f"$phase name = 'b', {sets}, end = 'time', value = 0.4 $end")
    (p,) = problems(text)
    assert message in p.message
    assert p.line == line_of(text, "name = 'b'")


# -- $initial of an equilibrium point --------------------------------------------------
CONF_INITIAL = (
    "$initial confluence = 'confluence', relative_to = 'lander', offset_enu = 0.0, 0.0, 1.5 $end\n"
)


def test_an_initial_state_for_an_equilibrium_point_is_refused():
    """It was accepted and never read (the point is solved from its lines)."""
    text = CASE2 + CONF_INITIAL
    (p,) = problems(text)
    assert p.line == line_of(text, "$initial confluence")
    assert "confluence 'confluence' starts as an equilibrium point" in p.message


def test_an_initial_state_a_run_can_read_is_kept():
    from posttraj.deck.writer import runspec_to_deck

    # the first phase makes the point a point mass: its $initial is its state
    pm = edit(
        CASE2,
        "$phase  name = 'descent', end",
        "$phase  name = 'descent', dt = 0.001, output_dt = 0.01,\n"
        "  set = 'confluence.model', 'point_mass', 'confluence.mass', 1.0, end",
    )
    run = load(pm + CONF_INITIAL).run
    assert [c.name for c in run.initial.confluences] == ["confluence"]
    assert load(runspec_to_deck(run)).run == run
    # a dispersion may choose the point mass: kept, and written back with it
    disp = (
        CASE2 + CONF_INITIAL + "$dispersion target = 'confluence.model', distribution = 'choice',\n"
        "  choices = 'equilibrium', 'point_mass' $end\n"
    )
    deck = load(disp)
    text = runspec_to_deck(deck.run, deck.dispersions)
    assert "confluence = 'confluence'" in text
    assert "confluence = 'confluence'" not in runspec_to_deck(deck.run)  # a drawn run
    load(runspec_to_deck(deck.run))  # which a replay's --write-deck writes: loads


@pytest.mark.parametrize(
    ("first", "second"),
    [
        ("parachute.mass=3", "parachute.mass=4"),
        ("parachute.ixx=300", "parachute.inertia[0]=310"),
        ("initial.lander.velocity_enu=1,0,0", "initial.lander.velocity_enu[1]=2"),
        ("initial.lander.altitude_km=8", "initial.lander.altitude=8100"),
    ],
)
def test_two_overrides_of_one_value_are_refused(first, second):
    """--set X=3 --set X=4 was accepted and the later silently won."""
    with pytest.raises(DeckError) as err:
        loads_deck(CASE2, source="x.deck", overrides=(first, second))
    (p,) = err.value.problems
    assert p.file == "--set#2" and "write the same value" in p.message


def test_speed_and_heading_overrides_are_independent():
    run = loads_deck(
        CASE2,
        overrides=(
            "initial.lander.horizontal_speed=2",
            "initial.lander.heading=1.5707963267948966",
        ),
    ).run
    v = next(b for b in run.initial.bodies if b.name == "lander").velocity_enu
    assert v[0] == pytest.approx(2.0) and v[1] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    ("name", "shown"), [("", "body name is empty"), ("para.chute", "body name 'para.chute'")]
)
def test_a_bad_body_name_is_one_error_not_a_cascade(name, shown):
    """name = '' said only "body '' has no $initial group" at 1:1; 'para.chute' added
    "did you mean 'para.chute.riser'?" for the very line end the deck wrote."""
    text = CASE2.replace("'parachute", f"'{name}")
    found = problems(text)
    assert shown + ": a name must be letters, digits and _" in found[0].message
    assert found[0].line == line_of(text, "$body")
    assert not any("has no $initial group" in p.message for p in found)
    if name:
        assert len(found) == 1


def test_an_initial_naming_an_empty_body_is_located_not_a_traceback():
    """$initial body = '' raised TypeError from difflib (the name was read as None)."""
    text = edit(CASE2, "body = 'parachute', relative_to", "body = '', relative_to")
    found = problems(text)
    assert any(
        p.line == line_of(text, "body = '', relative_to")
        and "$initial names body '', which does not exist" in p.message
        for p in found
    )


def test_an_attach_point_far_outside_its_body_is_refused():
    """An attach point 800 m from the canopy's CG (mm typed as m, or a lost decimal
    point) with the canopy placed to match passed check: a rigid 800 m arm."""
    text = edit(CASE2, "attach = 'riser', -8.0", "attach = 'riser', -800.0")
    text = edit(text, "offset_enu = 0.0, 0.0, 11.333415", "offset_enu = 0.0, 0.0, 803.333415")
    (p,) = problems(text)
    assert p.line == line_of(text, "attach = 'riser'")
    assert "attach point 'riser' of 'parachute' is 800 m from its CG" in p.message
    assert "is the unit m?" in p.message


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ("distribution = 'normal', sigma = -0.01", "sigma must be >= 0"),
        ("distribution = 'normal', sigma_km = 1", "unit 'km' does not fit 'sigma'"),
        (
            "distribution = 'normal', sigma_percent = 10",  # of a nominal 0 below
            "'sigma_percent' is relative to a nominal of 0",
        ),
        ("distribution = 'uniform', low_km = 1, high = 20", "unit 'km' does not fit 'low'"),
    ],
)
def test_a_refused_dispersion_parameter_is_one_error(params, message):
    """Each also said "distribution 'normal' needs sigma" (or "needs low and high"),
    a cascade of the one mistake."""
    target = "initial.lander.velocity_enu[0]" if "percent" in params else "parachute.mass"
    text = CASE2 + f"$dispersion target = '{target}', {params} $end\n"
    (p,) = problems(text)
    assert message in p.message


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("integrator = 'rk4'", "integrator = 'RK4'"),
        ("model = 'constant'", "model = 'Constant'"),
        ("shape = 'canopy'", "shape = 'CANOPY'"),
        ("end = 'time'", "end = 'TIME'"),
    ],
)
def test_keyword_values_are_case_insensitive_like_keys(old, new):
    """'RK4' (a namelist user's habit) was refused with no suggestion, while the keys
    and group names around it are case-insensitive."""
    assert load(edit(CASE2, old, new)).run == load(CASE2).run


def test_direction_words_are_case_insensitive():
    text = edit(
        CASE2,
        "$phase  name = 'descent', end = 'time', value = 60.0  $end",
        "$phase name = 'descent', end = 'altitude', target = 'lander', value = 8000.0,"
        " direction = '{}' $end",
    )
    assert load(text.format("Falling")).run == load(text.format("falling")).run


def test_a_fill_of_a_body_without_drag_or_added_mass_is_refused():
    """fill = 'lander' (no drag area, no added mass) passed check and changed nothing."""
    text = edit(
        CASE2,
        "$phase  name = 'descent', end",
        "$phase  name = 'descent', fill = 'lander', fill_time = 2.0, end",
    )
    (p,) = problems(text)
    assert "fill names 'lander', which has no drag area" in p.message
    load(text.replace("fill = 'lander'", "fill = 'parachute'"))


@pytest.mark.parametrize("word", ["inf", "NaN", "Infinity", "-inf", "+Infinity", "-nan"])
def test_inf_and_nan_are_refused_as_numbers_not_as_unquoted_text(word):
    """'mass = inf' said "put strings in quotes, as in 'inf'", which only leads to
    "'mass' takes a number, got text 'inf'"; '-inf' said "bad number '-inf'"."""
    text = edit(CASE2, "mass = 16.0", f"mass = {word}")
    (p,) = problems(text)
    assert f"'{word}' is not a number a deck takes: every value must be finite" in p.message
    assert (p.line, p.col) == (line_of(text, f"mass = {word}"), 39)


def test_text_choices_are_case_insensitive_like_keyword_values():
    """A deck's keyword values fold case (model = 'Equilibrium'); a phase ``set`` of a
    confluence model, a dispersion's text choices and ``--set run.integrator=DP54`` did
    not ('must be one of equilibrium, point_mass' for 'Point_Mass')."""
    pm = "  set = 'confluence.model', 'point_mass', 'confluence.mass', 1.0, end"
    phase = "$phase  name = 'descent', dt = 0.001, output_dt = 0.01,\n"
    lower = load(edit(CASE2, "$phase  name = 'descent', end", phase + pm) + CONF_INITIAL).run
    upper = load(
        edit(CASE2, "$phase  name = 'descent', end", phase + pm.replace("point_mass", "Point_Mass"))
        + CONF_INITIAL
    ).run
    assert upper == lower and upper.phases[0].set[0] == ("confluence.model", "point_mass")
    disp = (
        CASE2 + CONF_INITIAL + "$dispersion target = 'confluence.model', distribution = 'choice',\n"
        "  choices = 'EQUILIBRIUM', 'Point_Mass' $end\n"
    )
    (spec,) = load(disp).dispersions
    assert spec.choices == ("equilibrium", "point_mass")
    run = loads_deck(CASE2, source="x.deck", overrides=("run.integrator=DP54",)).run
    assert run.integrator == "dp54"


@pytest.mark.parametrize("word", ["inf", "-inf", "NaN", "+Infinity"])
def test_set_of_inf_or_nan_says_values_must_be_finite(word):
    """'--set parachute.mass=-inf' said "bad value '-inf' in --set" and '=nan' "'parachute.mass'
    takes a number, not 'nan'": neither says why."""
    with pytest.raises(DeckError) as err:
        load_deck(DECKS / "case2_equilibrium.deck", overrides=(f"parachute.mass={word}",))
    (p,) = err.value.problems
    assert p.message == f"'{word}' is not a value --set takes: every value must be finite"
    assert (p.file, p.line, p.col) == ("--set#1", 1, len("parachute.mass") + 2)
