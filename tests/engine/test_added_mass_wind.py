"""Added mass in a moving atmosphere: the force on the relative acceleration of body and air.

Kirchhoff's momentum form (docs/PHYSICS.md, Added mass) is d/dt (m v + M_a u) = F with
u = v - w the air-relative velocity.  For a 3DOF body (isotropic M_a = m_a) with no
other force that is (m + m_a) dv/dt = m_a dw/dt along its path, so

    v(t) - v(0) = m_a / (m + m_a) (w(t) - w(0))

for any wind history w seen along the path: a 1-cosine gust in time, or a linear wind
shear crossed at a constant vertical speed (the vertical motion is force free).  Before
the wind's rate was part of the air's acceleration both bodies kept their velocity.
"""

from __future__ import annotations

import numpy as np
import pytest

from posttraj.executive.run import simulate
from posttraj.model.spec import (
    Body,
    BodyInitial,
    ConstantAtmosphere,
    Event,
    Gust,
    InitialState,
    Phase,
    Planet,
    RunSpec,
    System,
    Wind,
)

M, MA = 10.0, 30.0
# weightless and nearly flat: local east and up turn by ~1e-7 rad over the path
FLAT = Planet(mu=1e-20, r_equator=1.0e9, r_polar=1.0e9, omega=0.0, name="flat")


def _run(wind, v0, t_end, dt):
    body = Body("ball", mass=M, dof=3, added_mass=MA)
    system = System(FLAT, ConstantAtmosphere(1.2), (body,), wind=wind)
    init = InitialState(bodies=(BodyInitial("ball", altitude=2000.0, velocity_enu=v0),))
    phases = (Phase("p", end=Event("time", t_end)),)
    traj = simulate(RunSpec(system, init, phases, t_max=t_end + 1, dt=dt, output_dt=dt))
    assert traj.status.ok, traj.reason
    # at latitude = longitude = 0: N x is up, y east, z north
    return traj.time, traj["ball.v_BN_N[1]"], traj["ball.v_BN_N[0]"]


@pytest.mark.validation
def test_a_gust_drags_a_body_with_added_mass_by_its_share_of_the_inertia():
    gust = Gust(start_time=1.0, duration=2.0, amplitude_enu=(10.0, 0.0, 0.0))
    t, v_east, v_up = _run(Wind(gust=gust), (0.0, 0.0, 0.0), 4.0, 0.01)
    tau = np.clip(t - 1.0, 0.0, 2.0)
    w = 5.0 * (1.0 - np.cos(np.pi * tau))
    assert np.max(np.abs(v_east - MA / (M + MA) * w)) < 1e-7  # 7.5 m/s at the gust's peak
    assert np.max(np.abs(v_up)) < 1e-6  # the local up turns by ~1e-8 rad over the path


@pytest.mark.validation
def test_a_wind_shear_crossed_at_constant_speed_drags_a_body_with_added_mass():
    shear = Wind(altitude=(0.0, 3000.0), east=(0.0, 30.0), north=(0.0, 0.0), up=(0.0, 0.0))
    t, v_east, v_up = _run(shear, (0.0, 0.0, -20.0), 50.0, 0.02)
    w_seen = 0.01 * (2000.0 - 20.0 * t)  # the wind at the body's altitude
    assert np.max(np.abs(v_up + 20.0)) < 1e-6
    expected = MA / (M + MA) * (w_seen - 20.0)  # -7.5 m/s at 1000 m
    assert np.max(np.abs(v_east - expected)) < 1e-6
