"""Canopy added (apparent) mass against outside references.

References
----------
* Closed form: a body of mass m with constant added mass m_a falling from rest under
  constant gravity g with quadratic drag obeys (m + m_a) v' = m g - 1/2 rho CD S v^2,
  so v(t) = v_t tanh(g_eff t / v_t), v_t = sqrt(2 m g / (rho CD S)), g_eff = m g / (m + m_a)
  (the fluid's added mass is not weighed: no buoyancy).
* Momentum form (Lamb, *Hydrodynamics*, Sec. 117-124; Kirchhoff): d((m + m_a) v)/dt = F,
  integrated here with scipy's solve_ivp (DOP853) on the momentum p as the state, an
  integration independent of the engine's expanded form (m + m_a) v' = F - m_a' v.
* Kirchhoff's equations conserve the kinetic energy 1/2 m v.v + 1/2 u.M_a u + 1/2 w.I w
  of a body in an ideal fluid at rest (no other forces): the Munk moment and the
  rotation of the added-mass tensor are what keep it constant.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from posttraj.core.aero import canopy_added_mass
from posttraj.executive.run import simulate
from posttraj.model.spec import (
    Body,
    BodyInitial,
    ConstantAtmosphere,
    Event,
    ExponentialAtmosphere,
    InitialState,
    Phase,
    Planet,
    RunSpec,
    System,
    inertia_tensor,
)

G0 = 9.80665
# a planet so large that gravity is uniform over the fall (relative change ~ 2 h / R = 2e-9)
FLAT = Planet(mu=G0 * 1e12**2, r_equator=1e12, r_polar=1e12, name="flat")
RHO = 1.2
M, CD, S = 100.0, 0.8, 10.0


def _fall(body, atmosphere=None, planet=FLAT, t_end=8.0, dt=0.002, phases=None, euler=(0, 0, 0)):
    system = System(planet, atmosphere or ConstantAtmosphere(RHO), (body,))
    initial = InitialState(bodies=(BodyInitial(body.name, altitude=3000.0, euler=euler),))
    phases = phases or (Phase("fall", end=Event("time", t_end)),)
    run = RunSpec(system, initial, phases, t_max=t_end + 1, dt=dt, output_dt=0.1)
    traj = simulate(run)
    assert traj.status.ok, traj.reason
    return traj


def _vertical_speed(traj, name):
    """Downward speed [m/s] from the N-frame velocity (the body starts on the +x_N axis)."""
    return -traj[f"{name}.v_BN_N[0]"]


def _closed_form(t, m_a):
    v_t = np.sqrt(2 * M * G0 / (RHO * CD * S))
    g_eff = M * G0 / (M + m_a)
    return v_t * np.tanh(g_eff * t / v_t)


@pytest.mark.validation
@pytest.mark.parametrize("dof", [3, 6])
def test_constant_added_mass_fall_matches_closed_form(dof):
    m_a = 250.0
    inertia = inertia_tensor((50.0, 80.0, 80.0))
    body = Body("b", mass=M, dof=dof, cd=CD, sref=S, added_mass=m_a, inertia=inertia)
    traj = _fall(body)
    t = traj["time"]
    v = _vertical_speed(traj, "b")
    ref = _closed_form(t, m_a)
    assert np.max(np.abs(v[1:] - ref[1:]) / ref[1:]) < 1e-6
    # the added mass really slows the start: without it the speed at 1 s is 20 % higher
    assert _closed_form(1.0, 0.0) > 1.2 * _closed_form(1.0, m_a)
    np.testing.assert_allclose(traj["b.added_mass_axial"], m_a, rtol=0, atol=0)


@pytest.mark.validation
def test_lateral_added_mass_applies_across_the_axis():
    """A 6DOF body falling along its y axis accelerates with m + m_lat, not m + m_ax."""
    inertia = inertia_tensor((50.0, 80.0, 80.0))
    body = Body(
        "b", mass=M, cd=CD, sref=S, added_mass=30.0, added_mass_lateral=250.0, inertia=inertia
    )
    # yaw 90 deg: body +y along local up (-y is the direction of fall)
    traj = _fall(body, euler=(0.0, 0.0, np.pi / 2))
    t = traj["time"]
    v = _vertical_speed(traj, "b")
    assert np.max(np.abs(v[1:] - _closed_form(t[1:], 250.0)) / v[1:]) < 1e-6


@pytest.mark.validation
def test_filling_canopy_follows_the_momentum_form():
    """Drag area and added mass grow over the fill; v from d((m + m_a) v)/dt = F."""
    diameter, t_fill, frac0 = 6.0, 2.0, 0.05
    body = Body("c", mass=M, dof=3, cd=CD, sref=S, inflated_diameter=diameter)
    phases = (
        Phase(
            "fill",
            end=Event("time", 6.0),
            fill=("c",),
            fill_time=t_fill,
            fill_initial_fraction=frac0,
        ),
    )
    traj = _fall(body, phases=phases, t_end=6.0)
    k_ax = body.added_mass_coefficient

    def area(t):
        return frac0 + (1 - frac0) * min(1.0, t / t_fill)

    def m_added(t):
        return k_ax * RHO * np.pi / 6 * (diameter * np.sqrt(area(t))) ** 3

    def f(t, p):
        v = p[0] / (M + m_added(t))
        return [M * G0 - 0.5 * RHO * CD * S * area(t) * v * abs(v)]

    t = traj["time"]
    # the fill's end is a kink: two pieces
    kw = dict(method="DOP853", rtol=1e-13, atol=1e-12, dense_output=True)
    first = solve_ivp(f, (0.0, t_fill), [0.0], **kw)
    second = solve_ivp(f, (t_fill, 6.0), first.y[:, -1], **kw)
    p = np.where(
        t <= t_fill, first.sol(np.minimum(t, t_fill))[0], second.sol(np.maximum(t, t_fill))[0]
    )
    ref = p / (M + np.array([m_added(x) for x in t]))
    v = _vertical_speed(traj, "c")
    assert np.max(np.abs(v[1:] - ref[1:]) / ref[1:]) < 1e-6
    m_full = RHO * diameter**3 / 3  # 2/pi * (pi/6) D^3: the disk, rho D^3 / 3 (Lamb Sec. 108)
    assert abs(traj["c.added_mass_axial"][-1] - m_full) < 1e-9 * m_full
    # the d(m_a)/dt term matters: dropping it (v' = F/(m + m_a)) moves v by far more than 1e-6
    assert m_full > 0.5 * M


@pytest.mark.validation
def test_added_mass_in_a_changing_density():
    """Exponential atmosphere: m_a follows rho(h); d((m + m_a) v)/dt = F with h' = -v."""
    planet = Planet(mu=3.986004418e14, r_equator=6378137.0, r_polar=6378137.0, name="sphere")
    atm = ExponentialAtmosphere(density0=1.225, scale_height=7000.0)
    diameter = 8.0
    body = Body("c", mass=M, dof=3, cd=CD, sref=S, inflated_diameter=diameter)
    traj = _fall(body, atmosphere=atm, planet=planet, t_end=30.0, dt=0.005)
    k = body.added_mass_coefficient * np.pi / 6 * diameter**3

    def f(t, state):
        r, p = state
        rho = 1.225 * np.exp(-(r - planet.r_equator) / 7000.0)
        v = p / (M + k * rho)  # radial velocity (outward)
        g = planet.mu / r**2
        return [v, -M * g - 0.5 * rho * CD * S * v * abs(v)]

    r0 = planet.r_equator + 3000.0
    t = traj["time"]
    rho0 = 1.225 * np.exp(-3000.0 / 7000.0)
    sol = solve_ivp(f, (0.0, t[-1]), [r0, 0.0], method="DOP853", rtol=1e-13, atol=1e-10, t_eval=t)
    rho = 1.225 * np.exp(-(sol.y[0] - planet.r_equator) / 7000.0)
    ref = -sol.y[1] / (M + k * rho)
    v = _vertical_speed(traj, "c")
    assert np.max(np.abs(v[1:] - ref[1:]) / np.abs(ref[1:])) < 1e-6
    assert abs(traj["c.added_mass_axial"][0] - k * rho0) < 1e-9 * k * rho0


def test_canopy_added_mass_formula():
    """m = k rho (pi/6) D^3 and its rate, against a finite difference."""
    m_ax, m_lat, d_ax, d_lat = canopy_added_mass(2 / np.pi, 0.5, 1.2, -1e-4, 10.0, 0.3)
    assert abs(m_ax - 1.2 * 1000.0 / 3) < 1e-9
    assert abs(m_lat - 0.5 * 1.2 * np.pi / 6 * 1000.0) < 1e-9
    h = 1e-6
    hi = canopy_added_mass(2 / np.pi, 0.5, 1.2 - 1e-4 * h, 0.0, 10.0 + 0.3 * h, 0.0)
    lo = canopy_added_mass(2 / np.pi, 0.5, 1.2 + 1e-4 * h, 0.0, 10.0 - 0.3 * h, 0.0)
    assert abs((hi[0] - lo[0]) / (2 * h) - d_ax) < 1e-6 * abs(d_ax)
    assert abs((hi[1] - lo[1]) / (2 * h) - d_lat) < 1e-6 * abs(d_lat)


@pytest.mark.validation
def test_kirchhoff_energy_is_conserved():
    """Tumbling body with unequal added masses in an ideal fluid (no drag, no gravity):
    kinetic energy of body + fluid is constant (Munk moment and tensor rotation included)."""
    vacuum = Planet(mu=1e-20, r_equator=1.0, r_polar=1.0, name="vacuum")
    inertia = inertia_tensor((40.0, 90.0, 120.0))
    body = Body("b", mass=10.0, added_mass=5.0, added_mass_lateral=40.0, inertia=inertia)
    system = System(vacuum, ConstantAtmosphere(1.0), (body,))
    init = BodyInitial(
        "b", altitude=1000.0, velocity_enu=(3.0, 1.0, -2.0), omega_B=(0.3, -0.2, 0.5)
    )
    run = RunSpec(
        system,
        InitialState(bodies=(init,)),
        (Phase("spin", end=Event("time", 20.0)),),
        t_max=21.0,
        dt=0.001,
        output_dt=0.1,
    )
    traj = simulate(run)
    assert traj.status.ok, traj.reason
    v = np.column_stack([traj[f"b.v_BN_N[{a}]"] for a in range(3)])
    w = np.column_stack([traj[f"b.omega_BN_B[{a}]"] for a in range(3)])
    q = np.column_stack([traj[f"b.q_NB[{a}]"] for a in range(4)])
    from posttraj.core.kinematics import dcm_NB

    energy = []
    for vi, wi, qi in zip(v, w, q, strict=True):
        u = dcm_NB(np.ascontiguousarray(qi)).T @ vi
        t_body = 0.5 * 10.0 * vi @ vi + 0.5 * wi @ (np.diag(inertia[::4]) @ wi)
        energy.append(t_body + 0.5 * (5.0 * u[0] ** 2 + 40.0 * (u[1] ** 2 + u[2] ** 2)))
    energy = np.array(energy)
    assert np.max(np.abs(energy / energy[0] - 1)) < 1e-9
    # and the fluid really exchanges energy with the body: the body's own share varies
    share = 0.5 * 10.0 * np.sum(v * v, axis=1)
    assert np.ptp(share) > 1e-3 * energy[0]


def test_given_added_mass_scales_with_the_fill():
    body = Body("c", mass=M, dof=3, cd=CD, sref=S, added_mass=64.0)
    phases = (
        Phase(
            "fill", end=Event("time", 1.0), fill=("c",), fill_time=2.0, fill_initial_fraction=0.25
        ),
    )
    traj = _fall(body, phases=phases, t_end=1.0)
    af = 0.25 + 0.75 * np.minimum(1.0, traj["time"] / 2.0)
    np.testing.assert_allclose(traj["c.added_mass_axial"], 64.0 * af**1.5, rtol=1e-12)
    assert dataclasses.replace(body, added_mass=0.0).added_mass_model == "none"


# --- apparent (added) moment of inertia (issue 12 leftover) -----------------------------
VACUUM = Planet(mu=1e-20, r_equator=1.0, r_polar=1.0, name="vacuum")


def _spin_run(body, omega_B, t_end, dt=1e-3, canopies=(), velocity=(0.0, 0.0, 0.0)):
    from posttraj.model.spec import System as _System

    system = _System(VACUUM, ConstantAtmosphere(1.2), (body,), canopies=canopies)
    init = BodyInitial("b", altitude=1000.0, velocity_enu=velocity, omega_B=omega_B)
    run = RunSpec(
        system,
        InitialState(bodies=(init,)),
        (Phase("spin", end=Event("time", t_end)),),
        t_max=t_end + 1,
        dt=dt,
        output_dt=0.05,
    )
    traj = simulate(run)
    assert traj.status.ok, traj.reason
    return traj


@pytest.mark.validation
def test_apparent_inertia_torque_free_precession():
    """A symmetric body spinning at w_x about its axis with a small transverse rate, at
    rest in still air: Euler's equations with the lateral inertia I_t + I_a give
    w_y = A cos(lambda t), w_z = -A sin(lambda t), lambda = w_x (I_t + I_a - I_x) / (I_t + I_a)
    (closed form; without I_a lambda would be w_x (I_t - I_x) / I_t, 1.2 instead of 1.5)."""
    ix, it, ia, wx, amp = 2.0, 5.0, 3.0, 2.0, 0.01
    body = Body("b", mass=10.0, added_inertia=ia, inertia=inertia_tensor((ix, it, it)))
    traj = _spin_run(body, (wx, amp, 0.0), 6.0)
    lam = wx * (it + ia - ix) / (it + ia)
    t = traj.time
    np.testing.assert_allclose(traj["b.omega_BN_B[0]"], wx, rtol=1e-13)
    np.testing.assert_allclose(traj["b.omega_BN_B[1]"], amp * np.cos(lam * t), atol=1e-12)
    np.testing.assert_allclose(traj["b.omega_BN_B[2]"], -amp * np.sin(lam * t), atol=1e-12)
    np.testing.assert_array_equal(traj["b.added_inertia"], ia)


@pytest.mark.validation
def test_apparent_inertia_follows_the_canopy_fill():
    """Pitching at rest while the canopy inflates (n = 2 over 1 s): the angular impulse
    (I_t + I_a(t)) w is conserved (no moment), I_a = I_full (CdS/CdS_full)^(5/2) (the
    diameter ~ sqrt(area), I_a ~ D^5), so w(t) = w0 (I_t + I_a(0)) / (I_t + I_a(t))."""
    from posttraj.model.spec import Canopy, CanopyStage, Inflation

    it, i_full, w0 = 50.0, 200.0, 0.4
    body = Body(
        "b",
        mass=10.0,
        cd=0.8,
        sref=10.0,
        added_inertia=i_full,
        inertia=inertia_tensor((20, it, it)),
    )
    can = Canopy(
        "b", (CanopyStage("full", inflation=Inflation(n=2, fill_time=1.0)),), cds_initial=0.4
    )
    traj = _spin_run(body, (0.0, w0, 0.0), 1.5, canopies=(can,))
    t = traj.time
    frac = (0.4 + (8.0 - 0.4) * np.minimum(t, 1.0) ** 2) / 8.0
    i_a = i_full * frac**2.5
    np.testing.assert_allclose(traj["b.added_inertia"], i_a, rtol=1e-12)
    want = w0 * (it + i_a[0]) / (it + i_a)
    # measured ~1e-11 at dt = 1 ms (the rate's kink at the fill's end is a step end)
    np.testing.assert_allclose(traj["b.omega_BN_B[1]"], want, rtol=1e-9)
    assert want[-1] < 0.3 * w0  # the apparent inertia matters here


@pytest.mark.validation
def test_kirchhoff_energy_with_apparent_inertia_is_conserved():
    """Tumbling body with added masses and a lateral apparent inertia, in an ideal fluid:
    1/2 m v.v + 1/2 u.M_a u + 1/2 w.(I + I_a) w is constant (Kirchhoff)."""
    inertia = inertia_tensor((40.0, 90.0, 120.0))
    body = Body(
        "b", mass=10.0, added_mass=5.0, added_mass_lateral=40.0, added_inertia=30.0, inertia=inertia
    )
    traj = _spin_run(body, (0.3, -0.2, 0.5), 10.0, velocity=(3.0, 1.0, -2.0))
    from posttraj.core.kinematics import dcm_NB

    v = np.column_stack([traj[f"b.v_BN_N[{a}]"] for a in range(3)])
    w = np.column_stack([traj[f"b.omega_BN_B[{a}]"] for a in range(3)])
    q = np.column_stack([traj[f"b.q_NB[{a}]"] for a in range(4)])
    i_tot = np.diag([40.0, 90.0 + 30.0, 120.0 + 30.0])
    energy = []
    for vi, wi, qi in zip(v, w, q, strict=True):
        u = dcm_NB(np.ascontiguousarray(qi)).T @ vi
        energy.append(
            0.5 * 10.0 * vi @ vi
            + 0.5 * wi @ i_tot @ wi
            + 0.5 * (5.0 * u[0] ** 2 + 40.0 * (u[1] ** 2 + u[2] ** 2))
        )
    energy = np.array(energy)
    assert np.max(np.abs(energy / energy[0] - 1)) < 1e-9
    # without the apparent inertia in the energy the sum would not be constant
    bare = energy - np.array([0.5 * 30.0 * (wi[1] ** 2 + wi[2] ** 2) for wi in w])
    assert np.ptp(bare) > 1e-4 * energy[0]
