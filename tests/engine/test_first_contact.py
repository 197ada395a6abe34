"""An equilibrium point's first contact (docs/PHYSICS.md, "First contact at an
equilibrium point"): the first nanometres of the chain's stretch move between the lines in
series while its load rises, so a line's taut/slack events need a hysteresis (taut above
1 nm, slack below 0.1 nm: ``core.params.TAUT_STRETCH``, ``SLACK_STRETCH``).

Without it paper case 3 logged ``single_riser`` taut at 0.1908647047 s, slack 3.4 ns later
and taut again at 0.19106 s, at millinewtons, and a phase or disreef on that line's slack
fired there, not at the chain's rebound (~0.27 s, when every line has held more than 20 N
and goes slack); the cluster's legs and the showcase's bridle did the same.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from posttraj.deck.load import load_deck, loads_deck
from posttraj.executive.run import simulate
from posttraj.model.spec import Event, Phase

DECKS = Path(__file__).resolve().parents[2] / "decks"
CASE3 = DECKS / "case3_equilibrium.deck"
T_END = 0.35  # s: past the first rebound (the chain goes slack at ~0.27 s)


def _line_events(traj, line=None):
    return [
        (e.time, e.event)
        for e in traj.events
        if e.event.endswith((".taut", ".slack")) and (line is None or e.target == line)
    ]


def _case3_run():
    return load_deck(CASE3, overrides=(f"run.t_max={T_END}", f"phase.descent.value={T_END}")).run


@pytest.fixture(scope="module")
def case3_contact():
    return simulate(_case3_run())


def test_case3_first_contact_logs_each_line_taut_once(case3_contact):
    ev = _line_events(case3_contact)
    t_first = ev[0][0]
    assert t_first == pytest.approx(0.190865, abs=1e-6)
    near = sorted(name for t, name in ev if t <= t_first + 1e-3)
    assert near == ["riser_1.taut", "riser_2.taut", "riser_3.taut", "single_riser.taut"]
    # single_riser: taut once, slack at the rebound, when the risers go slack (0.27 s)
    sr = _line_events(case3_contact, "single_riser")
    assert [name for _, name in sr[:2]] == ["single_riser.taut", "single_riser.slack"]
    assert sr[1][0] > 0.26
    loaded = (case3_contact.time > t_first) & (case3_contact.time < sr[1][0])
    for ln in ("single_riser", "riser_1", "riser_2", "riser_3"):
        assert np.max(case3_contact[f"{ln}.tension"][loaded]) > 20.0


def test_a_phase_ending_on_the_single_riser_slack_ends_at_the_rebound():
    """An event-triggered action on the line's slack (here a phase end) must fire at the
    physical rebound, not 3.4 ns after the first contact."""
    phases = (
        Phase("contact", end=Event("slack", target="single_riser")),
        Phase("after", end=Event("time", T_END)),
    )
    traj = simulate(dataclasses.replace(_case3_run(), phases=phases))
    ends = [e.time for e in traj.events if e.event == "phase_end"]
    assert ends[0] > 0.26


def _first_contact(traj, window=1e-3):
    """{line: [event names]} within ``window`` [s] of the run's first line event."""
    ev = _line_events(traj)
    t0 = ev[0][0]
    out = {}
    for e in traj.events:
        if e.event.endswith((".taut", ".slack")) and e.time <= t0 + window:
            out.setdefault(e.target, []).append(e.event.rsplit(".", 1)[1])
    return t0, out


def test_disreef_on_the_single_riser_slack_fires_at_the_rebound():
    """A canopy trigger on the line's slack reads the line's threshold as its logged event
    does (the trigger's event is armed at line stretch, while the line is taut)."""
    canopy = """
$canopy body = 'parachute', stretch_line = 'single_riser' $end
$stage canopy = 'parachute', name = 'reefed', cds = 30.0, law = 'instant' $end
$stage canopy = 'parachute', name = 'full', disreef = 'slack', target = 'single_riser',
       law = 'exponent', n = 1, fill_time = 0.5 $end
"""
    overrides = (f"run.t_max={T_END}", f"phase.descent.value={T_END}")
    run = loads_deck(CASE3.read_text() + canopy, source="case3+canopy", overrides=overrides).run
    traj = simulate(run)
    assert traj.status.ok, traj.reason
    stretch = [e.time for e in traj.events if e.event == "parachute.line_stretch"]
    disreef = [e.time for e in traj.events if e.event == "parachute.disreef"]
    assert len(stretch) == 1 and len(disreef) == 1
    assert disreef[0] > stretch[0] + 0.05  # the rebound, not nanoseconds after the stretch
    sr = np.asarray(traj["single_riser.tension"])[traj.time < disreef[0]]
    assert sr.max() > 20.0


def test_cluster_legs_come_taut_once_at_first_contact():
    """Three mains on legs to one equilibrium point (decks/cluster_3mains.deck): each leg
    and riser logs taut once at the chain's first contact (leg_2 and leg_3 logged taut,
    slack 1.3 ns later and taut again)."""
    run = load_deck(DECKS / "cluster_3mains.deck", overrides=("phase.inflation.value=0.1",)).run
    traj = simulate(run)
    assert traj.status.ok, traj.reason
    t0, first = _first_contact(traj)
    assert t0 == pytest.approx(0.05197, abs=1e-4)
    assert first and all(names == ["taut"] for names in first.values()), first


def test_showcase_bridle_second_contact_logs_taut_once():
    """A point-mass swivel and a bridle to an equilibrium point (decks/showcase.deck): at
    the chain's second contact (0.9746 s) the bridle logged taut, slack 13 ns later and taut
    again at the step's end."""
    run = load_deck(DECKS / "showcase.deck", overrides=("phase.inflation.value=1.0",)).run
    traj = simulate(run)
    assert traj.status.ok, traj.reason
    bridle = [(e.time, e.event) for e in traj.events if e.target == "bridle"]
    second = [name for t, name in bridle if 0.97 < t < 0.98]
    assert second == ["bridle.taut"]


def test_taut_column_follows_the_event_log(case3_contact):
    """The ``taut`` column reads each line's state as its events do: 1 from its taut event
    to its slack event (the hysteresis band included), 0 elsewhere; and the events fire at
    their thresholds (taut above 1 nm of stretch, slack at or below 0.1 nm)."""
    from posttraj.core.params import SLACK_STRETCH, TAUT_STRETCH
    from posttraj.core.rhs import LOOSE_TENSION

    traj = case3_contact
    run = _case3_run()
    l0 = {ln.name: ln.l0 for ln in run.system.lines}
    for name in l0:
        ev = [(e.time, e.event.rsplit(".", 1)[1]) for e in traj.events if e.target == name]
        ev = [x for x in ev if x[1] in ("taut", "slack")]
        assert ev, name
        col = np.asarray(traj[f"{name}.taut"], dtype=bool)
        stretch = np.asarray(traj[f"{name}.length"]) - l0[name]
        tension = np.asarray(traj[f"{name}.tension"])
        expect = np.zeros(len(traj.time), dtype=bool)
        state, k = False, 0
        for i, t in enumerate(traj.time):
            while k < len(ev) and ev[k][0] <= t:
                state = ev[k][1] == "taut"
                k += 1
            expect[i] = state
        np.testing.assert_array_equal(col, expect, err_msg=name)
        for t, kind in ev:
            i = int(np.flatnonzero(traj.time == t)[-1])  # the row logged at the event
            if kind == "taut":
                assert stretch[i] > TAUT_STRETCH, (name, t)
            else:
                # below 0.1 nm, or loose (its event reads 0: core.integrate.taut_stretch)
                loose = tension[i] <= LOOSE_TENSION * run.system.solver.f_tol
                assert stretch[i] <= SLACK_STRETCH or loose, (name, t, stretch[i])


def test_taut_trigger_armed_while_the_line_is_taut_below_1_nm_fires_at_once():
    """A 'taut' trigger armed while its line is taut as the events see it fires at once,
    also when the line's stretch is between SLACK_STRETCH and TAUT_STRETCH (the first
    nanoseconds after contact): read from the stretch alone, with the 1 nm of a slack
    line, it was not holding, and the loop, which sees the line taut, waited for the
    slack fall and the next contact (0.43 s, 0.24 s late)."""
    canopy = """
$canopy body = 'parachute' $end
$stage canopy = 'parachute', name = 's1', cds = 82.0962, law = 'instant' $end
$stage canopy = 'parachute', name = 's2', cds = 82.0962, law = 'instant',
       disreef_delay = {delay} $end
$stage canopy = 'parachute', name = 'full', disreef = 'taut', target = 'single_riser',
       law = 'instant' $end
"""
    overrides = (f"run.t_max={T_END}", f"phase.descent.value={T_END}")
    in_band = 0
    for delay in (0.190864706, 0.190864708):  # s: just after the contact at ~0.1908647 s
        deck = CASE3.read_text() + canopy.format(delay=delay)
        traj = simulate(loads_deck(deck, source="case3+stages", overrides=overrides).run)
        assert traj.status.ok, traj.reason
        disreef = {e.target: e.time for e in traj.events if e.event == "parachute.disreef"}
        at = np.flatnonzero(traj.time == delay)
        assert at.size, "a row at the stage's start"
        k = at[-1]
        assert traj["single_riser.taut"][k]  # taut as the events see it
        stretch = traj["single_riser.length"][k] - 1.832
        in_band += 1e-10 < stretch < 1e-9
        assert disreef["s2"] == delay
        assert disreef["full"] == delay
    assert in_band >= 1, "no arming in the 0.1-1 nm band: the test no longer tests it"
