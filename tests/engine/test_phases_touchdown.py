"""Phase boundaries in the record, release events, touchdown (issue 10 items 5 and 8,
issue 9 item 2).

References
----------
* Touchdown of a drag-free drop from rest in uniform gravity: v = g t, h = h0 - g t^2 / 2,
  so it lands at t = sqrt(2 h0 / g) with vertical speed sqrt(2 g h0) (Galileo).
* A ground-relative horizontal velocity u with no forces across it drifts u t.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from posttraj.cases import paper_run
from posttraj.executive.result import RunStatus
from posttraj.executive.run import simulate
from posttraj.io.results import summarize
from posttraj.model.spec import Body, BodyInitial, ConstantAtmosphere, Event, Phase, Planet, System

from .helpers import time_run

G = 3.7
FLAT = Planet(mu=G * 1e10**2, r_equator=1e10, r_polar=1e10)  # uniform g to 1e-6 over 5 km


def _drop(h0=100.0, u=0.0, **run_fields):
    body = Body("b", mass=10.0, dof=3)
    system = System(FLAT, ConstantAtmosphere(0.0), (body,))
    init = [BodyInitial("b", altitude=h0, velocity_enu=(u, 0.0, 0.0))]
    run = time_run(system, init, 60.0, 0.01)
    return dataclasses.replace(run, **run_fields)


def test_touchdown_is_landed_with_its_conditions():
    h0, u = 100.0, 2.0
    traj = simulate(_drop(h0, u))
    assert traj.status is RunStatus.LANDED and traj.status.ok, traj.reason
    td = traj.touchdown
    t_land = math.sqrt(2 * h0 / G)
    assert td.body == "b"
    assert td.time == pytest.approx(t_land, abs=1e-6)
    assert td.vertical_speed == pytest.approx(math.sqrt(2 * G * h0), rel=1e-6)
    assert td.horizontal_speed == pytest.approx(u, rel=1e-7)  # local up turns by u t / R
    assert td.altitude == pytest.approx(0.0, abs=1e-6)
    assert td.drift_east == pytest.approx(u * t_land, rel=1e-6)
    assert abs(td.drift_north) < 1e-6 and td.drift == pytest.approx(u * t_land, rel=1e-6)
    assert td.tilt_deg is None  # a 3DOF body has no attitude
    summary = summarize(traj)
    assert summary["status"] == "LANDED"
    assert summary["touchdown"]["time"] == td.time
    assert summary["touchdown"]["vertical_speed"] == td.vertical_speed


def test_ground_altitude_and_touchdown_failure():
    traj = simulate(_drop(100.0, ground_altitude=40.0))
    assert traj.status is RunStatus.LANDED
    assert traj.touchdown.time == pytest.approx(math.sqrt(2 * 60.0 / G), abs=1e-6)
    assert traj.touchdown.altitude == pytest.approx(40.0, abs=1e-6)
    bad = simulate(_drop(100.0, touchdown="failure"))
    assert bad.status is RunStatus.GROUND_IMPACT and not bad.status.ok
    assert "ground" in bad.reason


def test_body_starting_at_the_ground_is_seen_there():
    """Issue 9 item 2: a body starting at altitude 0 moving down ends at once, not 2.5 s
    later below the ground."""
    body = Body("b", mass=10.0, dof=3)
    system = System(FLAT, ConstantAtmosphere(0.0), (body,))
    init = [BodyInitial("b", altitude=0.0, velocity_enu=(0.0, 0.0, -1.0))]
    traj = simulate(time_run(system, init, 3.0, 0.01))
    assert traj.status is RunStatus.LANDED, traj.reason
    assert traj.touchdown.time < 1e-6
    assert np.min(traj["b.altitude"]) > -1e-5


def test_body_starting_below_the_ground_is_refused():
    """A ground level above a body's start (a dispersed or --set ground_altitude) used to
    run on underground and end OK: the ground event only fires on the way down."""
    with pytest.raises(ValueError, match="below the ground"):
        simulate(_drop(100.0, ground_altitude=150.0))
    traj = simulate(_drop(100.0, ground_altitude=100.0))  # starting at the ground: seen
    assert traj.status is RunStatus.LANDED and traj.touchdown.time < 1e-6, traj.reason


def test_a_row_on_both_sides_of_each_phase_boundary_and_release_events():
    run = paper_run(3, t_end=3.0)
    phases = (
        Phase("a", end=Event("time", 1.0)),
        Phase("b", end=Event("time", 2.0), release=("riser_2",), set=(("parachute.sref", 150.0),)),
        Phase("c", end=Event("time", 3.0)),
    )
    traj = simulate(dataclasses.replace(run, phases=phases))
    assert traj.status.ok, traj.reason
    t, phase = traj["time"], traj["phase"]
    for t_b, before, after in ((1.0, "a", "b"), (2.0, "b", "c")):
        rows = np.flatnonzero(np.abs(t - t_b) < 1e-12)
        assert [phase[i] for i in rows] == [before, after]
    # the row after the release shows the released line at zero tension
    i_b = np.flatnonzero((np.abs(t - 1.0) < 1e-12) & (phase == "b"))[0]
    assert traj["riser_2.tension"][i_b] == 0.0 and traj["riser_2.tension"][i_b - 1] > 0.0
    releases = [e for e in traj.events if e.event == "riser_2.release"]
    assert [(e.time, e.phase, e.target) for e in releases] == [(1.0, "b", "riser_2")]


def test_no_duplicate_taut_event_at_a_confluence_model_switch():
    """Case 3: the phase ends when riser_1 comes taut and the next phase switches the
    confluence to a point mass: one riser_1.taut event at that time, not one per phase
    (the switch moves the riser's length by rounding only)."""
    run = paper_run(3, t_end=3.0)
    phases = (
        Phase("ep", end=Event("taut", 0.0, "riser_1")),
        Phase("pm", end=Event("time", 0.5), set=(("confluence.model", "point_mass"),), dt=1e-4),
    )
    system = run.system
    confs = tuple(dataclasses.replace(c, mass=1.0) for c in system.confluences)
    system = dataclasses.replace(system, confluences=confs)
    traj = simulate(dataclasses.replace(run, phases=phases, system=system))
    assert traj.status.ok, traj.reason
    t_switch = next(e.time for e in traj.events if e.event == "phase_end")
    at_switch = [e for e in traj.events if e.time == t_switch and e.event.startswith("riser_1.")]
    assert [e.event for e in at_switch] == ["riser_1.taut"], at_switch


def test_an_absolute_end_time_already_past_is_refused_not_integrated_backwards():
    """A phase `end = 'time'` that a preceding event-ended phase has already overtaken
    (the deck check cannot know when an altitude phase ends) once made the run step
    backwards to the end time and say COMPLETED with a time column going back 2 s.
    Galileo: the drag-free drop from 100 m passes 80 m at t = sqrt(2 * 20 / g)."""
    run = _drop(100.0)
    t_80 = math.sqrt(2 * 20.0 / G)  # 3.29 s
    run = dataclasses.replace(
        run,
        phases=(
            Phase("fall", end=Event("altitude", 80.0, "b", -1)),
            Phase("late", end=Event("time", 1.0)),  # 1 s: long past at 3.29 s
        ),
    )
    traj = simulate(run)
    assert traj.status is RunStatus.ERROR and not traj.status.ok
    assert "'late'" in traj.reason and "phase_time" in traj.reason
    assert np.all(np.diff(traj.time) >= 0.0)
    assert traj.time[-1] == pytest.approx(t_80, abs=1e-6)
