"""Property: the equilibrium-point engine survives dispersed versions of the paper's
vehicle (slack up to 30 cm, sideways speed, attitude, line damping and stiffness,
drag) through slack and taut phases, with physically sensible results.

An earlier all-slack rule stalled Newton in 27 % of such runs (MAX_ITER near the
taut transitions); this is the test that would have caught it.

A dispersed run may also be refused as NUMERICAL_INSTABILITY: a symmetric case (no
north speed, no pitch) found by Hypothesis bounces riser_1 taut -> slack within 0.15 of a
0.01 s step at 12.4 kN, where runs at 0.005 s and 0.001 s peak at 1.5 kN.  The property
is then that the refusal is right: the step the message advises completes.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from posttraj.cases import PARACHUTE_HEIGHT, paper_run
from posttraj.executive.result import RunStatus
from posttraj.executive.run import simulate
from posttraj.verify import halve_steps

from .helpers import nonfinite_columns


def _dispersed(slack, v_east, v_north, pitch, yaw, c_scale, k_scale, cd_scale):
    run = paper_run(3, t_end=3.0)
    sys = run.system
    lines = tuple(dataclasses.replace(ln, c=ln.c * c_scale, k=ln.k * k_scale) for ln in sys.lines)
    chute = dataclasses.replace(sys.bodies[0], cd=sys.bodies[0].cd * cd_scale)
    lander_init, chute_init = run.initial.bodies
    lander_init = dataclasses.replace(
        lander_init, velocity_enu=(v_east, v_north, 0.0), euler=(0.0, pitch, yaw)
    )
    chute_init = dataclasses.replace(chute_init, offset_enu=(0.0, 0.0, PARACHUTE_HEIGHT + slack))
    return dataclasses.replace(
        run,
        system=dataclasses.replace(sys, lines=lines, bodies=(chute, sys.bodies[1])),
        initial=dataclasses.replace(run.initial, bodies=(lander_init, chute_init)),
    )


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    slack=st.floats(0.0, 0.3),
    v_east=st.floats(-3.0, 3.0),
    v_north=st.floats(-3.0, 3.0),
    pitch=st.floats(-math.radians(5), math.radians(5)),
    yaw=st.floats(-math.radians(5), math.radians(5)),
    c_scale=st.floats(0.0, 2.0),
    k_scale=st.floats(0.5, 2.0),
    cd_scale=st.floats(0.5, 1.5),
)
# the examples Hypothesis found (its draws depend on the constants of the modules loaded,
# so on the tests run before): refused at 0.01 s, and 60 Newton iterations in one
# evaluation; both always run
@example(0.14703108431063558, -2.821201625052178, 0.0, 0.0, -0.07245378086227955, 0.8125,
         0.964013156530071, 0.78125)  # fmt: skip
@example(0.14703108431063558, -2.821201625052178, 0.0, 0.0, -0.07245378086227955, 0.80078125,
         0.964013156530071, 0.8046875)  # fmt: skip
def test_dispersed_paper_vehicle_runs_through_slack_and_taut(
    slack, v_east, v_north, pitch, yaw, c_scale, k_scale, cd_scale
):
    run = _dispersed(slack, v_east, v_north, pitch, yaw, c_scale, k_scale, cd_scale)
    traj = simulate(run)
    assert traj.status in (RunStatus.COMPLETED, RunStatus.NUMERICAL_INSTABILITY), traj.reason
    if traj.status is RunStatus.NUMERICAL_INSTABILITY:
        assert "reduce dt" in traj.reason
        fine = simulate(halve_steps(run))
        if not fine.status.ok:
            fine = simulate(halve_steps(halve_steps(run)))
        assert fine.status is RunStatus.COMPLETED, fine.reason
        return
    assert nonfinite_columns(traj) == []
    # Newton converged at every evaluation (the status); its work stays small on average
    # (300 random draws: <= 3.7 iterations a step, the stall this test was written for
    # took ~MAX_ITER); one evaluation may take more (a retry and the second solve: up
    # to 104 in those 300 draws)
    assert traj.stats["ep_iterations"] <= 5 * traj.stats["steps"]
    # |F| <= 1e-6 N, or what float64 can resolve: in a line's damping ramp the stiffness
    # reaches C L_dot / onset ~ 1e9 N/m, and a few ulp of a 10 m coordinate are then
    # ~3e-6 N (the solver reports STALLED beyond that, docs/PHYSICS.md); 1e-9 of the loads
    peak = max(traj[f"{ln}.tension"].max() for ln in ("single_riser", "riser_1"))
    assert traj.stats["ep_residual_max"] <= max(1e-6 * (1 + 1e-9), 1e-9 * peak)
    for ln in ("single_riser", "riser_1", "riser_2", "riser_3"):
        assert np.all(traj[f"{ln}.tension"] >= 0.0)
    # the single riser carries load (it may start taut: attitude moves the riser apex)
    assert traj["single_riser.tension"].max() > 0.0


def test_grazing_bounce_does_not_make_an_event_storm():
    """Sample 397 of a 1000-run case-3 campaign: the single riser and riser_1 come taut
    at near-zero relative speed and bounce (a Zeno sequence).  Before the guard it took
    674 852 events and 512 142 steps; the guard logs a change within one step of the
    previous one at the step end instead of locating it."""
    from posttraj.deck.load import load_deck
    from posttraj.model.paths import set_values

    root = __import__("pathlib").Path(__file__).resolve().parents[2]
    run = load_deck(root / "decks" / "case3_montecarlo.deck").run
    run = set_values(
        run,
        [
            ("parachute.cd", 0.45647478798063623),
            ("atmosphere.density_scale", 1.062352441007852),
            ("single_riser.k", 60399.662404301336),
            ("single_riser.c", 598.050265349799),
            ("riser_1.k", 48023.67715976757),
            ("riser_1.c", 469.33285624082686),
            ("riser_2.k", 46046.08351381269),
            ("riser_2.c", 460.9676387166247),
            ("riser_3.k", 47508.64742850047),
            ("riser_3.c", 468.9602543960151),
            ("initial.lander.horizontal_speed", 1.1302603537307896),
            ("initial.lander.heading", 2.5180463260052144),
            ("initial.lander.euler[1]", 0.013115071873403675),
            ("initial.lander.euler[2]", 0.012620123588916128),
        ],
    )
    run = dataclasses.replace(
        run,
        t_max=2.0,
        phases=(
            dataclasses.replace(
                run.phases[0], end=dataclasses.replace(run.phases[0].end, value=1.0)
            ),
        ),
    )
    traj = simulate(run)
    assert traj.status is RunStatus.COMPLETED, traj.reason
    assert traj.stats["steps"] < 1.05 * 100 + 50  # dt = 0.01 s over 1 s, plus located events
    assert len(traj.events) < 200
