"""``model.paths.set_values`` makes commuting writes together (one ``replace`` per object
they change): the run it builds must be the one that the writes made one at a time
build, and anything that might not commute must still go one at a time."""

from __future__ import annotations

import glob
import math
import random

import pytest

from posttraj.deck.load import load_deck
from posttraj.model import paths
from posttraj.montecarlo import dispersions as mcd
from posttraj.montecarlo.campaign import Campaign

DECKS = sorted(glob.glob("decks/*.deck"))


def _in_order(run, items):
    return paths._set_in_order(run, paths._joint_polar(list(items)))


def _together(run, items):
    return paths._set_together(run, paths._joint_polar(list(items)))


def test_monte_carlo_draws_are_made_together_and_build_the_same_run():
    plan = Campaign.prepare("decks/case3_montecarlo.deck", 40, 11, "unused").plan
    for draws in mcd.sample_inputs(plan.dispersions, plan.n, plan.seed, ids=list(range(40))):
        items = list(draws.items())
        together = _together(plan.base, items)
        assert together is not None  # the campaign's draws take the joint path
        assert together == _in_order(plan.base, items)
        assert paths.set_values(plan.base, items) == together


def _number_paths(run):
    """Every settable plain number of ``run`` (vectors and tables by element)."""
    out = []
    for p in paths.list_paths(run):
        ref = paths.resolve(run, p)
        if ref.virtual or ref.kind == "str" or ref.kind == "int":
            continue
        if paths._get(run, ref.steps) is None:
            continue
        if ref.kind in ("vector", "table"):
            out.extend(f"{p}[{i}]" for i in range(ref.size))
        else:
            out.append(p)
    return out


@pytest.mark.parametrize("deck", DECKS)
def test_random_writes_of_any_deck_build_the_same_run_together_as_in_order(deck):
    """Random sets of writes (numbers, and whole vectors beside their elements, so some
    clash) over every number path of the deck: whichever way set_values takes, the run
    is the one the writes make one at a time."""
    run = load_deck(deck).run
    numbers = _number_paths(run)
    rng = random.Random(deck)
    joint = 0
    for _ in range(30):
        chosen = rng.sample(numbers, min(len(numbers), rng.randint(1, 14)))
        items = [(p, paths.get_value(run, p) * rng.uniform(0.5, 1.5) + 0.25) for p in chosen]
        if rng.random() < 0.3:  # a whole vector beside (perhaps) one of its elements
            p = rng.choice(chosen).partition("[")[0]
            old = paths.get_value(run, p)
            if isinstance(old, tuple):
                items.insert(rng.randrange(len(items) + 1), (p, tuple(v + 1.0 for v in old)))
        try:
            expected = _in_order(run, items)
        except paths.PathError as exc:  # (a switch made a later write's field unused)
            assert _together(run, items) is None
            with pytest.raises(paths.PathError) as got:
                paths.set_values(run, items)
            assert str(got.value) == str(exc)
            continue
        together = _together(run, items)
        if together is not None:
            joint += 1
            assert together == expected
        assert paths.set_values(run, items) == expected
    assert joint > 0


@pytest.mark.parametrize(
    "items",
    [
        [("parachute.cd", 0.4), ("parachute.cd", 0.5)],  # the same place twice: last wins
        [
            ("lander.inertia[0]", 300.0),
            ("lander.inertia", (1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 3.0)),
        ],  # around
        [
            ("lander.inertia", (1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 3.0)),
            ("lander.inertia[0]", 300.0),
        ],  # inside
        [("lander.ixx", 300.0), ("parachute.cd", 0.5)],  # virtual: reads the tensor
        [
            ("initial.lander.velocity_enu[2]", -3.0),  # read by the polar pair's write
            ("initial.lander.horizontal_speed", 2.0),
            ("initial.lander.heading", 1.0),
        ],
        [("initial.lander.heading", 1.0), ("parachute.cd", 0.5)],  # polar alone
        [("parachute.added_mass", 5.0), ("parachute.cd", 0.5)],  # a switch
    ],
)
def test_writes_that_may_not_commute_go_one_at_a_time(items):
    run = load_deck("decks/case3_montecarlo.deck").run
    assert _together(run, items) is None
    assert paths.set_values(run, items) == _in_order(run, items)


def test_a_pair_read_with_the_vertical_velocity_written_before_it():
    """One at a time, the polar pair's velocity keeps the vertical component an earlier
    write gave it."""
    run = load_deck("decks/case3_montecarlo.deck").run
    out = paths.set_values(
        run,
        [
            ("initial.lander.velocity_enu[2]", -3.0),
            ("initial.lander.horizontal_speed", 2.0),
            ("initial.lander.heading", 0.5 * math.pi),
        ],
    )
    e, n, u = paths.get_value(out, "initial.lander.velocity_enu")
    assert (e, u) == (2.0, -3.0) and abs(n) < 1e-15


def test_an_error_is_the_one_of_the_first_bad_write():
    run = load_deck("decks/case3_montecarlo.deck").run
    with pytest.raises(paths.PathError, match="parachute.cdd"):
        paths.set_values(run, [("parachute.cd", 0.5), ("parachute.cdd", 1.0), ("x.y", 2.0)])
    with pytest.raises(paths.PathError, match="takes a number"):
        paths.set_values(run, [("parachute.cd", "big"), ("parachute.mass", 2.0)])


@pytest.mark.parametrize("deck", DECKS)
def test_only_the_switches_change_which_paths_act(deck):
    """Writing any other number (to 0, or away from its value) leaves every path
    resolving as it did: so writes of non-switches cannot change what a later write
    resolves to, which makes them commute."""
    run = load_deck(deck).run
    before = paths.list_paths(run)
    seen = set()
    for p in _number_paths(run):
        ref = paths.resolve(run, p)
        field = next(s for s in reversed(ref.steps) if isinstance(s, str))
        old = paths.get_value(run, p)
        for value in (0.0, 2.0 * old + 1.0):
            changed = paths.list_paths(paths.set_value(run, p, value)) != before
            if changed:
                seen.add(field)
                assert field in paths.SWITCHES, f"{p} = {value} changes which paths act"
    assert seen <= paths.SWITCHES
