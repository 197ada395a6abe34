"""Check errors for runs that were accepted and went wrong (issue 9 items 1, 3, 4).

Each case is the minimal one from the issue; before, each was accepted by ``check``
and then reported OK with a wrong answer, ran out of memory, or failed with
"EP solve failed (MAX_ITER)" instead of the cause."""

from __future__ import annotations

import pytest
from deck_helpers import DECKS, edit

from posttraj.deck.errors import DeckError
from posttraj.deck.load import loads_deck

CASE2 = (DECKS / "case2_equilibrium.deck").read_text()
LINES = ("single_riser", "riser_1", "riser_2", "riser_3")


def only_problem(text=CASE2, overrides=()):
    with pytest.raises(DeckError) as err:
        loads_deck(text, source="x.deck", overrides=overrides)
    (p,) = err.value.problems
    return p


def test_phase_ending_before_it_starts():
    """It printed 'OK ... t=-60.000 s peak ... 2.1e14 N' after one step backwards."""
    text = edit(CASE2, "value = 60.0", "value = -60.0")
    p = only_problem(text)
    assert "phase 'descent' ends at t = -60.0 s, before it starts" in p.message
    assert p.line == len(CASE2[: CASE2.index("$phase")].split("\n"))
    two = edit(
        CASE2,
        "$phase  name = 'descent', end = 'time', value = 60.0  $end",
        "$phase name = 'a', end = 'time', value = 10.0 $end\n"
        "$phase name = 'b', end = 'time', value = 5.0 $end",
    )
    assert "phase 'b' ends at t = 5.0 s, before it starts" in only_problem(two).message


def test_t_start_after_t_max():
    text = edit(CASE2, "t_max = 60.0,", "t_max = 60.0, t_start = 100.0,")
    p = only_problem(text)
    assert "t_start = 100.0 s is not before t_max = 60.0 s" in p.message
    assert "t_start" in p.source_line


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("run.dt=1e-300", "dt = 1e-300 s is below 1e-09 s"),
        ("run.output_dt=1e-300", "output_dt = 1e-300 s is below 1e-09 s"),
        ("run.output_dt=5e-324", "output_dt = 5e-324 s is below"),
        ("run.output_dt=1e-6", "output_dt would write up to 6e+07 rows (limit 5,000,000)"),
        ("run.dt=100.0", "dt = 100.0 s is longer than the whole run"),
    ],
)
def test_step_and_row_bounds(override, message):
    p = only_problem(overrides=[override])
    assert message in p.message and p.file == "--set#1"


def test_row_bound_counts_phases():
    """A fine output over a short timed phase is fine; the bound is on the whole run."""
    text = edit(
        CASE2,
        "$phase  name = 'descent', end = 'time', value = 60.0  $end",
        "$phase name = 'a', end = 'phase_time', value = 1.0, output_dt = 1e-6 $end\n"
        "$phase name = 'b', end = 'time', value = 60.0, output_dt = 0.01 $end",
    )
    loads_deck(text)  # 1e6 + 5900 rows
    fine = edit(text, "value = 1.0, output_dt = 1e-6", "value = 10.0, output_dt = 1e-6")
    assert "1e+07 rows" in only_problem(fine).message


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("planet.omega=1.0", "at that rate the equator is not bound"),
        ("parachute.cp[0]=1e15", "centre of pressure of 'parachute' is 1e+15 m from its CG"),
    ],
)
def test_impossible_magnitudes(override, message):
    assert message in only_problem(overrides=[override]).message


def test_wind_faster_than_any_planet_has():
    text = edit(
        CASE2,
        "$atmosphere",
        "$wind altitude = 0.0, 10000.0, east = 10.0, 20.0, scale = 1e5 $end\n$atmosphere",
    )
    p = only_problem(text)
    assert "wind speed 2e+06 m/s" in p.message and "exceeds 1000 m/s" in p.message
    assert "scale" in p.source_line
    gust = edit(
        CASE2, "$atmosphere", "$gust start_time = 1.0, duration = 1.0, east = 5e4 $end\n$atmosphere"
    )
    assert "gust amplitude 50000 m/s" in only_problem(gust).message


def test_lines_with_no_stiffness_and_no_damping():
    with pytest.raises(DeckError) as err:
        loads_deck(CASE2, overrides=[f"{ln}.{k}=0" for ln in LINES for k in "kc"])
    msgs = [p.message for p in err.value.problems]
    assert len(msgs) == 4
    assert all("has k = 0 and c = 0: it carries no force" in m for m in msgs)


def test_a_line_without_any_stiffness_names_every_way_to_give_one():
    """It said "$line is missing 'k'" although ea or a load-strain table would do."""
    text = edit(CASE2, "l0 = 1.832,   k = 60000.0,", "l0 = 1.832,")
    p = only_problem(text)
    assert p.line == 36
    assert "line 'single_riser' has no stiffness: give k [N/m], ea [N]" in p.message
    assert "load-strain table" in p.message
    # a misspelt stiffness is reported once, with its suggestion, not also as missing
    p = only_problem(edit(CASE2, "k = 60000.0", "kk = 60000.0"))
    assert "unknown key 'kk' in $line; did you mean 'k'?" in p.message


def test_line_shorter_than_a_micrometre():
    """Found by the fuzz: l0 = 5e-324 passed check, then the strain column overflowed."""
    p = only_problem(overrides=["riser_1.l0=5e-324"])
    assert "l0 of line 'riser_1' is 5e-324 m, shorter than 1e-06 m" in p.message


def test_gust_shorter_than_the_steps_resolve_is_refused_where_it_is_given():
    """A 5 ms gust at dt = 0.01 s was accepted and stepped over (the stages sampled the
    wind before and after it): the run said OK and never felt it."""
    text = edit(
        CASE2,
        "$atmosphere",
        "$gust start_time = 1.0,\n  duration = 0.005, east = 8.0 $end\n$atmosphere",
    )
    p = only_problem(text)
    assert "the gust lasts 0.005 s, but the finest step is 0.01 s" in p.message
    assert "use dt <= 0.0005 s" in p.message
    assert "duration" in p.source_line and p.line == text[: text.index("duration")].count("\n") + 1
    # ten steps a gust is accepted
    loads_deck(edit(text, "duration = 0.005", "duration = 0.1"), source="x.deck")


def test_a_gust_over_before_the_run_starts_is_refused_where_it_is_given():
    """start_time is absolute (the formula's t): with t_start = 100 s a gust at 1-3 s was
    accepted and never felt, the run saying OK (a deck value the model ignores)."""
    text = edit(
        CASE2,
        "$atmosphere",
        "$gust start_time = 1.0, duration = 2.0, east = 8.0 $end\n$atmosphere",
    )
    loads_deck(text, source="x.deck")  # from t = 0 it is felt
    late = edit(text, "t_max = 60.0,", "t_max = 160.0, t_start = 100.0,")
    late = edit(late, "value = 60.0", "value = 160.0")
    p = only_problem(late)
    assert "the gust (t = 1.0 to 3.0 s) is over before the run starts" in p.message
    assert "write 101.0 for 1.0 s after the start" in p.message
    assert "start_time" in p.source_line
    loads_deck(edit(late, "start_time = 1.0", "start_time = 99.0"), source="x.deck")  # 99-101 s


@pytest.mark.parametrize(
    ("end", "message"),
    [
        ("end = 'tension', target = 'riser_1', value = -5.0", "its tension is never below 0 N"),
        ("end = 'speed', target = 'lander', value = -1.0", "its speed is never below 0 m/s"),
        ("end = 'dynamic_pressure', target = 'lander', value = -1.0", "dynamic pressure is never"),
    ],
)
def test_a_phase_end_no_run_can_reach_is_refused(end, message):
    """A tension, speed or dynamic pressure end below zero was accepted: the run went on to
    t_max and only then said MAX_TIME."""
    text = edit(CASE2, "end = 'time', value = 60.0", end)
    p = only_problem(text)
    assert "phase 'descent' would never end" in p.message and message in p.message
    assert "value" in p.source_line[p.col - 1 :]
    loads_deck(edit(text, "= -", "= "), source="x.deck")  # the same end above 0 is fine


def test_a_phase_ending_on_a_line_it_releases_is_refused():
    """`release = 'riser_2'` with `end = 'tension', target = 'riser_2'` in the same phase was
    accepted (a line released in an earlier phase was refused): the end never happens."""
    text = edit(
        CASE2,
        "$phase  name = 'descent', end = 'time', value = 60.0  $end",
        "$phase  name = 'a', end = 'time', value = 1.0  $end\n"
        "$phase  name = 'descent', release = 'riser_2',\n"
        "        end = 'tension', target = 'riser_2', value = 100.0  $end",
    )
    p = only_problem(text)
    assert "line 'riser_2' is released when this phase starts" in p.message
    assert p.line == text[: text.index("target = 'riser_2'")].count("\n") + 1
    loads_deck(edit(text, "target = 'riser_2'", "target = 'riser_1'"), source="x.deck")


def test_a_step_below_the_time_resolution_of_a_large_t_max_names_it():
    """With t_max = 1e11 s the smallest resolvable step is 2^-40 of it: 'dt = 0.01 s is
    below 0.0909 s' named no cause and pointed at dt; the message now names t_max."""
    with pytest.raises(DeckError) as err:
        loads_deck(CASE2, source="x.deck", overrides=["run.t_max=1e11"])
    p = next(q for q in err.value.problems if q.message.startswith("dt = 0.01 s is below 0.0909"))
    assert "cannot be resolved at times up to t_max = 1e+11 s" in p.message, p.message
