"""A run in weightlessness (vacuum, mu ~ 0) is not flagged unstable for rounding-level
tension, and conserves momentum through an equilibrium point.

Reference: three free rigid bodies joined by damped tension-only lines through one
massless point: the line forces on the point sum to zero and pass through it, so the
bodies' total linear momentum is constant (Newton's third law), whatever the damping.
Before, the guard's floors were the system's weight and gravity (~1e-20 N, m/s^2 here):
lines grazing their free length at 1e-9 N (the loose-line rule of an equilibrium point)
stopped the run NUMERICAL_INSTABILITY ("bounced taut -> slack ... at up to 9.6e-10 N")
at 0.09 s of a physical run.
"""

from __future__ import annotations

import numpy as np

from posttraj.executive.result import RunStatus
from posttraj.executive.run import simulate
from posttraj.model.spec import Body, BodyInitial, Confluence, Line, System

from .helpers import NO_AIR, VACUUM_SMALL, time_run

MASS = {"a": 10.0, "b": 25.0, "c": 4.0}
INERTIA = {"a": (2.0, 3.0, 4.0), "b": (3.0, 1.0, 2.5), "c": (1.0, 1.2, 0.8)}
ATTACH = {"a": (0.5, 0.2, -0.1), "b": (-0.3, 0.4, 0.2), "c": (0.1, -0.6, 0.3)}


def test_tumbling_bodies_through_an_equilibrium_point_in_vacuum():
    bodies = tuple(
        Body(
            n,
            mass=MASS[n],
            dof=6,
            inertia=(INERTIA[n][0], 0, 0, 0, INERTIA[n][1], 0, 0, 0, INERTIA[n][2]),
            attach=(("p", ATTACH[n]),),
        )
        for n in MASS
    )
    lines = (
        Line("la", "a.p", "conf", 1.0, 5e4, 50.0),
        Line("lb", "conf", "b.p", 1.5, 2e4, 100.0),
        Line("lc", "conf", "c.p", 0.8, 8e4, 5.0),
    )
    system = System(VACUUM_SMALL, NO_AIR, bodies, lines, (Confluence("conf"),))
    init = (
        BodyInitial(
            "a",
            altitude=5.0,
            velocity_enu=(1.0, -2.0, 0.5),
            euler=(0.3, -0.2, 0.4),
            omega_B=(1.0, -2.0, 3.0),
        ),
        BodyInitial(
            "b",
            relative_to="a",
            offset_enu=(1.8, 0.5, 0.9),
            velocity_enu=(-3.0, 1.0, 2.0),
            euler=(-0.5, 0.1, 1.2),
            omega_B=(-0.5, 0.7, 0.2),
        ),
        BodyInitial(
            "c",
            relative_to="a",
            offset_enu=(0.2, 1.5, -0.8),
            velocity_enu=(2.0, 3.0, -1.0),
            euler=(1.0, 0.4, -0.3),
            omega_B=(4.0, 0.0, -1.0),
        ),
    )
    traj = simulate(time_run(system, init, 0.12, 0.002))
    assert traj.status is RunStatus.COMPLETED, traj.reason
    slack = [e for e in traj.events if e.event.endswith(".slack")]
    assert slack  # the lines do go slack and taut again (the grazing that was flagged)
    p = sum(MASS[n] * np.column_stack([traj[f"{n}.v_BN_N[{i}]"] for i in range(3)]) for n in MASS)
    # measured 4e-10 of |P| = 78 kg m/s
    assert np.max(np.abs(p - p[0])) < 1e-8 * np.linalg.norm(p[0])
