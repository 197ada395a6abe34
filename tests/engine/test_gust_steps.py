"""A gust the step cannot resolve stops the run instead of being stepped over.

Reference: the response of a drag body to a 1-cosine east gust integrated with steps of
1/2000 of the gust (converged), against the same run at the coarsest step the check
allows (10 steps a gust) and at a step longer than the gust (which never feels it).
"""

from __future__ import annotations

import dataclasses

import pytest

from posttraj.deck.load import loads_deck
from posttraj.executive.result import RunStatus
from posttraj.executive.run import simulate

DECK = """
$run  t_max = 1.5, dt = {dt}, output_dt = 0.01, integrator = 'rk4'  $end
$planet  name = 'mars', mu = 4.2828286853e13, r_equator = 3393940.0, r_polar = 3393940.0  $end
$atmosphere  model = 'constant', density = 0.02  $end
$gust  start_time = 0.5, duration = 0.2, east = 10.0  $end
$body  name = 'b', dof = 3, mass = 10.0, cd = 1.0, sref = 20.0  $end
$initial  body = 'b', altitude = 5000.0, latitude_deg = 0.0, longitude_deg = 0.0
  velocity_enu = 0.0, 0.0, -20.0  $end
{phases}
"""
ONE_PHASE = "$phase  name = 'fall', end = 'time', value = 1.5  $end"


def _run(dt, phases=ONE_PHASE):
    return loads_deck(DECK.format(dt=dt, phases=phases), source="gust.deck").run


def _east_speed(traj):
    """The body's final east speed [m/s] (N frame y at longitude 0)."""
    return float(traj["b.v_BN_N[1]"][-1])


def test_a_resolved_gust_matches_the_converged_response():
    ref = _east_speed(simulate(_run(1e-4)))
    assert ref > 0.2  # the gust pushed it east
    at_ten_steps = simulate(_run(0.02))
    assert at_ten_steps.status is RunStatus.COMPLETED
    assert _east_speed(at_ten_steps) == pytest.approx(ref, rel=1e-6)  # 2e-7


def test_a_step_longer_than_the_gust_never_feels_it_so_the_run_stops():
    """Unguarded, dt = 0.25 s gave a final east speed of 0.416 m/s against 0.287 m/s
    converged (its stages alias the gust; at 0.05 s, four steps a gust, 1.2e-4 off), and
    said COMPLETED.  Check refuses the deck; a run whose phase steps into the gust too
    coarsely (a finer phase first passes check) stops with ERROR at the gust's start."""
    with pytest.raises(Exception, match="the gust lasts 0.2 s"):
        _run(0.25)
    two = (
        "$phase  name = 'fine', end = 'time', value = 0.3  $end\n"
        "$phase  name = 'coarse', dt = 0.05, end = 'time', value = 1.5  $end"
    )
    run = _run(0.001, two)
    traj = simulate(run)
    assert traj.status is RunStatus.ERROR and not traj.status.ok
    assert "phase 'coarse' steps at dt = 0.05 s into the gust" in traj.reason
    assert "needs dt <= 0.02 s" in traj.reason
    assert traj.time[-1] == pytest.approx(0.5)
    assert traj.events[-1].event == "run_failed"
    # the same two phases with the coarse one at 10 steps a gust complete
    fine = dataclasses.replace(
        run, phases=(run.phases[0], dataclasses.replace(run.phases[1], dt=0.02))
    )
    assert simulate(fine).status is RunStatus.COMPLETED
