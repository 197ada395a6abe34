"""Events whose condition holds or flips the other way: against closed forms.

* A phase ending on a line's 'slack' (or 'taut') watches a line-length g, which the
  loop logs in both directions; the other direction is no phase end.  Two point
  masses in vacuum joined by a linear line: taut at gap / v0, slack half a period
  pi sqrt(mu / K) later (mu the reduced mass), exactly one 'phase_end', there.
* A canopy trigger whose condition already holds when it is armed fires at once, as
  a timer already past does (docs/PHYSICS.md, Canopies): a stretch line taut at the
  start gives line stretch at t = 0; a disreef 'altitude' falling through a height the
  canopy is already below when the stage ahead of it starts fires with that stage.
  Before, neither ever came and the runs ended OK with the canopy never opened.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from posttraj.deck.load import loads_deck
from posttraj.executive.run import simulate

VACUUM = """
$run  t_max = 2.0, dt = 1.0d-3, output_dt = 1.0d-2 $end
$planet  mu = 1.0d-20, r_equator = 1.0 $end
$atmosphere  model = 'constant', density = 0.0 $end
"""


def test_slack_phase_end_is_logged_once_at_the_slack():
    deck = (
        VACUUM
        + """
$body  name = 'a', dof = 3, mass = 100.0, attach = 'p', 0.0, 0.0, 0.0 $end
$body  name = 'b', dof = 3, mass = 100.0, attach = 'p', 0.0, 0.0, 0.0 $end
$line name = 'l', from = 'a.p', to = 'b.p', l0 = 10.0, k = 2.0d4 $end
$initial body = 'a', altitude = 1000.0 $end
$initial body = 'b', relative_to = 'a', offset_enu = 9.5, 0.0, 0.0, velocity_enu = 5.0, 0.0, 0.0 $end
$phase name = 'd', end = 'slack', target = 'l' $end
"""
    )
    traj = simulate(loads_deck(deck).run)
    assert traj.status.ok, traj.reason
    t_taut = 0.5 / 5.0
    t_slack = t_taut + math.pi * math.sqrt(50.0 / 2.0e4)
    ends = [e.time for e in traj.events if e.event == "phase_end"]
    assert len(ends) == 1, [(e.time, e.event) for e in traj.events]
    assert abs(ends[0] - t_slack) < 1e-6
    taut = [e.time for e in traj.events if e.event == "l.taut"]
    assert abs(taut[0] - t_taut) < 1e-9


CANOPY = """
$run  t_max = 3.0, dt = 1.0d-3, output_dt = 1.0d-2 $end
$planet  mu = 3.986004418e14, r_equator = 6378137.0 $end
$atmosphere  model = 'constant', density = 1.0 $end
$body  name = 'chute', dof = 3, mass = 10.0, shape = 'canopy', cd = 0.8, sref = 10.0,
       attach = 'r', 0.0, 0.0, 0.0 $end
"""


def test_stretch_line_taut_at_the_start_is_line_stretch_at_once():
    deck = (
        CANOPY
        + """
$body  name = 'pay', dof = 3, mass = 100.0, attach = 'p', 0.0, 0.0, 0.0 $end
$line name = 'riser', from = 'chute.r', to = 'pay.p', l0 = 5.0, k = 1.0d4, c = 100.0 $end
$canopy body = 'chute', stretch_line = 'riser', cds_initial = 0.5 $end
$stage canopy = 'chute', name = 'open', law = 'exponent', n = 2, fill_time = 0.5 $end
$initial body = 'pay', altitude = 1000.0, velocity_enu = 0.0, 0.0, -30.0 $end
$initial body = 'chute', relative_to = 'pay', offset_enu = 0.0, 0.0, 5.01,
         velocity_enu = 0.0, 0.0, -30.0 $end
$phase name = 'd', end = 'time', value = 1.0 $end
"""
    )
    traj = simulate(loads_deck(deck).run)
    assert traj.status.ok, traj.reason
    stretch = [e.time for e in traj.events if e.event == "chute.line_stretch"]
    assert stretch == [0.0]
    t, cds = traj.time, traj["chute.cds"]
    tau = np.clip(t / 0.5, 0.0, 1.0)
    np.testing.assert_allclose(cds, 0.5 + (8.0 - 0.5) * tau**2, rtol=0, atol=1e-9)


def test_disreef_altitude_already_passed_fires_with_the_stage_ahead():
    deck = (
        CANOPY
        + """
$canopy body = 'chute', stretch_time = 0.5, cds_initial = 0.5 $end
$stage canopy = 'chute', name = 'reef', cds = 2.0, law = 'instant' $end
$stage canopy = 'chute', name = 'full', disreef = 'altitude', target = 'chute',
       value = 2990.0, direction = 'falling', law = 'exponent', n = 1, fill_time = 0.4 $end
$initial body = 'chute', altitude = 3000.0, velocity_enu = 0.0, 0.0, -60.0 $end
$phase name = 'd', end = 'time', value = 1.5 $end
"""
    )
    traj = simulate(loads_deck(deck).run)
    assert traj.status.ok, traj.reason
    h = np.interp(0.5, traj.time, traj["chute.altitude"])
    assert h < 2990.0 - 10.0  # already below the disreef height at line stretch
    disreef = [(e.time, e.target) for e in traj.events if e.event == "chute.disreef"]
    assert disreef == [(0.5, "full")]
    t, cds = traj.time, traj["chute.cds"]
    k = t > 0.5
    ref = 2.0 + (8.0 - 2.0) * np.clip((t[k] - 0.5) / 0.4, 0.0, 1.0)
    np.testing.assert_allclose(cds[k], ref, rtol=0, atol=1e-9)


@pytest.mark.parametrize("height", [2950.0, 3500.0])
def test_disreef_altitude_event_fires_at_its_crossing_or_at_once(height):
    """A disreef 'altitude' falling through a height still below the canopy when the
    stage ahead starts (line stretch, 0.2 s) waits for the crossing; through a height
    it is already below (3500 m, started at 3000 m) it fires with line stretch."""
    deck = (
        CANOPY.replace("t_max = 3.0", "t_max = 9.0")
        + f"""
$canopy body = 'chute', stretch_time = 0.2, cds_initial = 0.5 $end
$stage canopy = 'chute', name = 'reef', cds = 2.0, law = 'instant' $end
$stage canopy = 'chute', name = 'full', disreef = 'altitude', target = 'chute',
       value = {height}, direction = 'falling', law = 'instant' $end
$initial body = 'chute', altitude = 3000.0, velocity_enu = 0.0, 0.0, -60.0 $end
$phase name = 'd', end = 'time', value = 8.0 $end
"""
    )
    traj = simulate(loads_deck(deck).run)
    assert traj.status.ok, traj.reason
    disreef = [e.time for e in traj.events if e.event == "chute.disreef"]
    assert len(disreef) == 1
    if height < 3000.0:
        assert disreef[0] > 1.0
        h = np.interp(disreef[0], traj.time, traj["chute.altitude"])
        assert abs(h - height) < 1e-6
    else:
        assert disreef[0] == 0.2


def test_disreef_on_a_falling_line_load_waits_for_the_load_to_come_and_go():
    """'tension' falling below 1000 N, armed at line stretch (the riser then carries
    nothing, below 1000 N already): the disreef waits for the snatch to load the riser
    and comes when its tension falls through 1000 N, not at once."""
    deck = (
        CANOPY
        + """
$body  name = 'pay', dof = 3, mass = 100.0, attach = 'p', 0.0, 0.0, 0.0 $end
$line name = 'riser', from = 'chute.r', to = 'pay.p', l0 = 5.0, k = 1.0d4, c = 100.0 $end
$canopy body = 'chute', stretch_line = 'riser', cds_initial = 0.5 $end
$stage canopy = 'chute', name = 'reef', cds = 2.0, law = 'instant' $end
$stage canopy = 'chute', name = 'full', disreef = 'tension', target = 'riser', value = 1000.0,
       direction = 'falling', law = 'instant' $end
$initial body = 'pay', altitude = 1000.0, velocity_enu = 0.0, 0.0, -30.0 $end
$initial body = 'chute', relative_to = 'pay', offset_enu = 0.0, 0.0, 4.9,
         velocity_enu = 0.0, 0.0, -30.0 $end
$phase name = 'd', end = 'time', value = 2.0 $end
"""
    )
    traj = simulate(loads_deck(deck).run)
    assert traj.status.ok, traj.reason
    stretch = [e.time for e in traj.events if e.event == "chute.line_stretch"]
    disreef = [e.time for e in traj.events if e.event == "chute.disreef" and e.target == "full"]
    assert len(stretch) == 1 and len(disreef) == 1 and disreef[0] > stretch[0]
    t, tension = traj.time, traj["riser.tension"]
    assert tension[t < disreef[0]].max() > 1000.0  # the snatch came first
    assert abs(np.interp(disreef[0], t, tension) - 1000.0) < 1e-3
