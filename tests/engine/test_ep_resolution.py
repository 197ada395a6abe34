"""An equilibrium-point solve whose residual is what float64 can resolve is converged,
whichever way Newton stops.

A soft line (1e3 N/m) and a stiff one (1e9 N/m, a near-rigid link) through one point,
nearly straight (4e-4 m of slack over 10 m): the point must sit on the stiff line's
free length, where its force hops by ~1e9 N/m x 1 ulp of 8 m ~ 2e-6 N, and the lines'
near-collinearity leaves Newton a near-singular lateral direction whose steps need not
shrink below x_tol.  The solve ran out of iterations at 6.6e-6 N (under the 1.1e-4 N the
coordinates' resolution explains, 64 ulp x 1e9 N/m, which a stalled solve already
accepted) and the run stopped EP_FAILED (MAX_ITER) at 0.06 s.
"""

from __future__ import annotations

from posttraj.executive.result import RunStatus
from posttraj.executive.run import simulate
from posttraj.model.spec import (
    Body,
    BodyInitial,
    Confluence,
    ConstantAtmosphere,
    Line,
    System,
)

from .helpers import MARS_PAPER, time_run


def test_a_near_rigid_link_at_its_free_length_is_converged_at_float_resolution():
    a = Body("a", mass=50.0, dof=3, cd=1.0, sref=20.0, attach=(("p", (0.0, 0.0, 0.0)),))
    b = Body(
        "b",
        mass=300.0,
        dof=6,
        inertia=(100, 0, 0, 0, 80, 0, 0, 0, 80),
        attach=(("p", (1.0, 0.3, 0.0)),),
    )
    lines = (
        Line("soft", "a.p", "conf", 8.0, 1e3, 50.0),
        Line("stiff", "conf", "b.p", 2.0, 1e9, 10.0),
    )
    system = System(MARS_PAPER, ConstantAtmosphere(0.0135), (a, b), lines, (Confluence("conf"),))
    init = (
        BodyInitial(
            "b",
            altitude=5000.0,
            velocity_enu=(3.0, 0.0, -60.0),
            euler=(0.4, 0.2, 0.1),
            omega_B=(0.5, 1.0, -0.3),
        ),
        BodyInitial(
            "a", relative_to="b", offset_enu=(0.5, 0.2, 9.0), velocity_enu=(0.0, 0.0, -30.0)
        ),
    )
    traj = simulate(time_run(system, init, 0.1, 0.01))
    assert traj.status is RunStatus.COMPLETED, traj.reason
    # within the resolution bound: 64 ulp of the ~8 m coordinates x 1e9 N/m
    assert traj.stats["ep_residual_max"] < 64 * 2.22e-16 * 8.0 * 1e9
