"""Property: the equilibrium-point engine survives dispersed versions of the paper's
vehicle (slack up to 30 cm, sideways speed, attitude, line damping and stiffness,
drag) through slack and taut phases, with physically sensible results.

An earlier all-slack rule stalled Newton in 27 % of such runs (MAX_ITER near the
taut transitions); this is the test that would have caught it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from posttraj.cases import PARACHUTE_HEIGHT, paper_run
from posttraj.executive.result import RunStatus
from posttraj.executive.run import simulate


def _dispersed(slack, v_east, v_north, pitch, yaw, c_scale, k_scale, cd_scale):
    run = paper_run(3, t_end=3.0)
    sys = run.system
    lines = tuple(dataclasses.replace(ln, c=ln.c * c_scale, k=ln.k * k_scale) for ln in sys.lines)
    chute = dataclasses.replace(sys.bodies[0], cd=sys.bodies[0].cd * cd_scale)
    lander_init, chute_init = run.initial.bodies
    lander_init = dataclasses.replace(lander_init, velocity_enu=(v_east, v_north, 0.0), euler=(0.0, pitch, yaw))
    chute_init = dataclasses.replace(chute_init, offset_enu=(0.0, 0.0, PARACHUTE_HEIGHT + slack))
    return dataclasses.replace(
        run, system=dataclasses.replace(sys, lines=lines, bodies=(chute, sys.bodies[1])),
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
def test_dispersed_paper_vehicle_runs_through_slack_and_taut(slack, v_east, v_north, pitch, yaw,
                                                             c_scale, k_scale, cd_scale):
    traj = simulate(_dispersed(slack, v_east, v_north, pitch, yaw, c_scale, k_scale, cd_scale))
    assert traj.status is RunStatus.COMPLETED, traj.reason
    for name, col in traj.columns.items():
        if col.dtype.kind == "f":
            assert np.all(np.isfinite(col)), name
    assert traj.stats["ep_iterations_max"] <= 30
    assert traj.stats["ep_residual_max"] <= 1e-6 * (1 + 1e-9)
    for ln in ("single_riser", "riser_1", "riser_2", "riser_3"):
        assert np.all(traj[f"{ln}.tension"] >= 0.0)
    # the single riser carries load (it may start taut: attitude moves the riser apex)
    assert traj["single_riser.tension"].max() > 0.0
