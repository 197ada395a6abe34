"""A damped line between two bodies (no confluence) snatched taut: the step lands on the
end of its damping ramp, so the load is 4th order in dt (RK4), not 1st.

Reference
---------
Two point masses m1, m2 in vacuum on one tension-only line (K, C, free length L0), the
relative coordinate x = L - L0 obeys mu x'' = -T, mu = m1 m2 / (m1 + m2), with the line
law of docs/PHYSICS.md, T = max(K x + C x' min(1, x / onset), 0) for x > 0: integrated by
scipy's DOP853 (rtol 1e-13), split at the end of the ramp (x = onset) so that no step of
the reference straddles it.  Before the fix, the engine located the ramp's end only for
lines at an equilibrium point, so a step straddling it missed an impulse ~ C L_dot h / 6:
+0.43 % on the peak at dt = 1e-3 s, first order in dt.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from posttraj.executive.run import simulate
from posttraj.model.spec import Body, BodyInitial, Line, System

from .helpers import NO_AIR, VACUUM_SMALL, time_run

M1, M2, K, C, L0, SLACK, V0, ONSET = 10.0, 30.0, 2.0e5, 300.0, 1.0, 0.5, 20.0, 1e-5
MU = M1 * M2 / (M1 + M2)
T_TAUT = SLACK / V0


@pytest.fixture(scope="module")
def reference():
    def f(t, s):
        x, v = s
        return [v, -max(K * x + C * v * min(1.0, x / ONSET), 0.0) / MU]

    def ramp_end(t, s):
        return s[0] - ONSET

    def zero_tension(t, s):
        return K * s[0] + C * s[1]

    ramp_end.terminal = True
    zero_tension.terminal, zero_tension.direction = True, -1
    opts = dict(method="DOP853", rtol=1e-13, atol=1e-16, dense_output=True)
    s1 = solve_ivp(f, [T_TAUT, T_TAUT + 1.0], [0.0, V0], events=ramp_end, **opts)
    s2 = solve_ivp(f, [s1.t[-1], s1.t[-1] + 1.0], s1.y[:, -1], events=zero_tension, **opts)
    t_ramp, t_zero = s1.t[-1], s2.t[-1]

    def tension(t):
        s = np.where(t < t_ramp, s1.sol(np.minimum(t, t_ramp)), s2.sol(np.maximum(t, t_ramp)))
        return np.maximum(K * s[0] + C * s[1] * np.minimum(1.0, s[0] / ONSET), 0.0)

    peak = float(np.max(tension(np.linspace(T_TAUT, t_zero, 20001))))
    return tension, t_zero, peak


def _snatch(dt):
    a = Body("a", mass=M1, dof=3, attach=(("p", (0.0, 0.0, 0.0)),))
    b = Body("b", mass=M2, dof=3, attach=(("p", (0.0, 0.0, 0.0)),))
    system = System(VACUUM_SMALL, NO_AIR, (a, b), (Line("line", "a.p", "b.p", L0, K, C),))
    init = (
        BodyInitial("a", altitude=5.0, velocity_enu=(0.0, 0.0, -V0 * M2 / (M1 + M2))),
        BodyInitial(
            "b",
            relative_to="a",
            offset_enu=(0.0, 0.0, L0 - SLACK),
            velocity_enu=(0.0, 0.0, V0 * M1 / (M1 + M2)),
        ),
    )
    return simulate(time_run(system, init, 0.04, dt))


def test_a_damped_line_between_bodies_snatches_at_rk4_accuracy(reference):
    tension, t_zero, peak = reference
    errors = []
    for dt in (2e-3, 1e-3):
        traj = _snatch(dt)
        assert traj.status.ok, traj.reason
        t, T = traj["time"], traj["line.tension"]
        on = (t > T_TAUT) & (t < t_zero)
        errors.append(float(np.max(np.abs(T[on] - tension(t[on])))) / peak)
    # measured 1.9e-4 and 1.3e-5 of the peak (x 15: 4th order); before, 5e-3 at 1e-3 s
    assert errors[1] < 5e-5, errors
    assert errors[0] / errors[1] > 8.0, errors
