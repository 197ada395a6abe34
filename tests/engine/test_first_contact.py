"""An equilibrium point's first contact (docs/PHYSICS.md, "Known artifact: a taut, slack,
taut triple at an equilibrium point's first contact"): not fixed; these tests state what a
fix must give and are strict xfails until then.

Paper case 3 logs ``single_riser`` taut at 0.1908647047 s, slack 3.4 ns later and taut
again at 0.19106 s, at millinewtons; a phase ending on that line's slack ends there, not at
the chain's rebound (~0.27 s, when every line has held more than 20 N and goes slack).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from posttraj.deck.load import load_deck
from posttraj.executive.run import simulate
from posttraj.model.spec import Event, Phase

DECKS = Path(__file__).resolve().parents[2] / "decks"
CASE3 = DECKS / "case3_equilibrium.deck"
T_END = 0.35  # s: past the first rebound (the chain goes slack at ~0.27 s)
ARTIFACT = "first-contact taut/slack/taut triple (docs/PHYSICS.md known artifact)"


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


@pytest.mark.xfail(strict=True, reason=ARTIFACT)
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


@pytest.mark.xfail(strict=True, reason=ARTIFACT)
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
