"""Loose lines at an equilibrium point (docs/PHYSICS.md, taut threshold): where the point
could sit with none of its lines stretched, the lines read as slack for their taut/slack
events and ``taut`` column, whatever nanometre stretch the solve's warm start left.

References: the feasibility of the slack region (balls of radius L0 about the lines' other
ends meet) from scipy's Nelder-Mead on the minimax problem min_p max_i |p - a_i| - L0_i, an
independent formulation; the events against the tensions they announce.
"""

from __future__ import annotations

import dataclasses
from collections import namedtuple
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from posttraj.cases import paper_run
from posttraj.core.rhs import slack_reachable
from posttraj.deck.load import load_deck
from posttraj.executive.run import simulate

DATA = Path(__file__).resolve().parent / "data"
DECKS = Path(__file__).resolve().parents[2] / "decks"

# the fields slack_reachable reads
_Lines = namedtuple("_Lines", "line_topo line_f")


def _star(anchors, radii):
    """Point 0 an equilibrium point (slot 0) tied by line i to anchor point i + 1."""
    n = len(radii)
    topo = np.array([[i + 1, 0, -1, 0, 1] for i in range(n)], dtype=np.int64)
    line_f = np.zeros((n, 4))
    line_f[:, 0] = radii
    line_f[:, 1] = 1e5
    pos = np.vstack([np.zeros(3), anchors])
    return _Lines(topo, line_f), pos


def _minimax(anchors, radii):
    """min over p of max_i (|p - a_i| - r_i) [m], a convex function: Nelder-Mead, restarted
    from its own result until it stops improving."""

    def worst(p):
        return np.max(np.linalg.norm(p - anchors, axis=1) - radii)

    p = anchors.mean(axis=0)
    best = worst(p)
    for _ in range(10):
        res = minimize(
            worst,
            p,
            method="Nelder-Mead",
            options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 20000},
        )
        if res.fun >= best - 1e-12:
            break
        p, best = res.x, res.fun
    return best


def test_slack_region_reachability_matches_an_independent_minimax():
    rng = np.random.default_rng(7)
    seen = {True: 0, False: 0}
    for _ in range(300):
        n = int(rng.integers(1, 5))
        anchors = rng.normal(scale=2.0, size=(n, 3))
        radii = rng.uniform(0.5, 3.0, size=n)
        t_star = _minimax(anchors, radii)
        if abs(t_star) < 1e-3:
            continue  # too near the boundary for the reference's tolerance
        P, pos = _star(anchors, radii)
        start = rng.normal(scale=4.0, size=3)
        got = slack_reachable(0, P, pos, *start)
        assert got == (t_star < 0.0), (anchors, radii, t_star)
        seen[got] += 1
    assert seen[True] > 50 and seen[False] > 50


def test_one_stretched_line_at_a_point_is_reachable_slack_two_opposed_are_not():
    # a single line 1 nm beyond L0: the point just moves back
    P, pos = _star(np.array([[0.0, 0.0, 0.0]]), np.array([5.0]))
    assert slack_reachable(0, P, pos, 0.0, 0.0, 5.0 + 2e-9)
    # two anchors 10.1 m apart, lines of 5 m: no point leaves both slack
    P, pos = _star(np.array([[0.0, 0.0, 0.0], [10.1, 0.0, 0.0]]), np.array([5.0, 5.0]))
    assert not slack_reachable(0, P, pos, 5.05, 0.0, 0.0)


def _line_events(traj):
    return [(e.time, e.event) for e in traj.events if e.event.endswith((".taut", ".slack"))]


def test_slack_lines_at_a_confluence_log_no_taut_before_the_snatch():
    """A lander falling away from its backshell: risers and bridle slack until the snatch
    at 0.1628 s, when all four come taut together.  The bridle was logged 'taut' at
    0.1120 s and 'slack' at 0.1140 s at zero tension (the confluence's warm start 1 nm
    beyond its free length while every riser was metres slack)."""
    run = load_deck(DATA / "backshell_lander.deck", overrides=("run.t_max=0.3",)).run
    traj = simulate(run)
    ev = _line_events(traj)
    first = [e for e in ev if e[1].endswith(".taut")][:4]
    assert {name for _, name in first} == {"r1.taut", "r2.taut", "r3.taut", "bridle.taut"}
    t_snatch = first[0][0]
    assert t_snatch == pytest.approx(0.162788, abs=2e-6)
    assert all(t == pytest.approx(t_snatch, abs=1e-6) for t, _ in first)
    assert ev[0][0] == pytest.approx(t_snatch, abs=1e-6)  # nothing before it
    # the snatch loads every line within 2 ms; the taut column agrees with the events
    after = (traj.time > t_snatch) & (traj.time < t_snatch + 2e-3)
    for ln in ("r1", "r2", "r3", "bridle"):
        assert np.max(traj[f"{ln}.tension"][after]) > 1e3
        assert not np.any(traj[f"{ln}.taut"][traj.time < t_snatch - 1e-6])


def test_paper_case_2_risers_do_not_flicker_while_the_single_riser_is_slack():
    """Paper case 2: after the first snatch the single riser goes slack at 0.7901 s and the
    lower risers with it; the next events are the second snatch at 0.9347 s, all four
    lines together (the three risers were logged taut at 0.8659 s and slack at 0.8700 s,
    at zero tension, while the single riser stayed slack)."""
    traj = simulate(paper_run(2, "equilibrium", t_end=1.2))
    ev = _line_events(traj)
    names = [n for _, n in ev]
    assert names[:4] == ["single_riser.taut", "riser_1.taut", "riser_2.taut", "riser_3.taut"]
    assert names[4] == "single_riser.slack"
    assert sorted(names[5:8]) == ["riser_1.slack", "riser_2.slack", "riser_3.slack"]
    assert sorted(names[8:12]) == sorted(names[:4])
    assert len(ev) == 12
    assert ev[4][0] == pytest.approx(0.790123, abs=1e-6)
    assert ev[8][0] == pytest.approx(0.934739, abs=1e-6)


def test_drop_test_line_stretch_waits_for_the_snatch():
    """Earth drop test: the canopy's inflation starts at line stretch, when the riser comes
    taut.  Its riser and legs chattered taut/slack some 40 times in the 7 ms before the
    snatch at zero tension, and the first of them started the inflation 7.4 ms early.
    Now every taut event of the first second is followed within 2 ms by a real load, and
    line stretch is the riser's first taut event."""
    run = load_deck(
        DECKS / "earth_droptest.deck", overrides=("phase.deployment.value=1.2", "run.t_max=1.2")
    ).run
    run = dataclasses.replace(run, output_dt=run.dt)
    traj = simulate(run)
    taut = [(t, n) for t, n in _line_events(traj) if n.endswith(".taut")]
    assert taut
    for t, name in taut:
        line = name.removesuffix(".taut")
        after = (traj.time >= t) & (traj.time <= t + 2e-3)
        assert np.max(traj[f"{line}.tension"][after]) > 100.0, (t, name)
    stretch = [e.time for e in traj.events if e.event == "main.line_stretch"]
    riser = [t for t, n in taut if n == "riser.taut"]
    assert stretch == [riser[0]]
