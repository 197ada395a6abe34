"""Aerodynamic coefficient tables (CA, CN, Cm vs total angle of attack and Mach),
damping derivatives and the moment reference point's velocity, against outside
references.

References
----------
* Bilinear interpolation on a rectangular grid: scipy.interpolate.RegularGridInterpolator
  (method 'linear'), an independent implementation.
* Static stability (Etkin & Reid, *Dynamics of Flight*, 3rd ed., Sec. 6.4; Nielsen,
  *Missile Aerodynamics*, Ch. 1): with no forces, I theta'' = q S L [Cm_alpha (theta -
  theta_trim) + Cmq (L / 2V) theta'], so the body trims at theta_trim with natural
  frequency sqrt(-q S L Cm_alpha / I) and damping ratio -Cmq q S L (L / 2V) / (2 I w_n).
* Parachute-payload pendulum: the same planar equations (rigid canopy with CA, CN at its
  reference point seeing v + omega x r, tension-only spring-damper riser, point-mass
  payload, inverse-square gravity) integrated by scipy's solve_ivp (DOP853).
"""

from __future__ import annotations

import bisect
import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import RegularGridInterpolator

from posttraj.deck.errors import DeckError
from posttraj.deck.load import loads_deck
from posttraj.executive.run import simulate
from posttraj.model.spec import (
    Body,
    BodyInitial,
    ConstantAtmosphere,
    Event,
    InitialState,
    Line,
    Phase,
    Planet,
    RunSpec,
    System,
    inertia_tensor,
)
from posttraj.model.system import PhaseModel, build_params

VACUUM = Planet(mu=1e-20, r_equator=1.0, r_polar=1.0, name="vacuum")


def test_bilinear_table_matches_scipy():
    from posttraj.core.aero import aero_coefficients

    alpha = np.radians([0.0, 5.0, 10.0, 20.0, 40.0])
    mach = np.array([0.2, 0.8, 1.2])
    rng = np.random.default_rng(7)
    ca, cn, cm = (rng.normal(size=(5, 3)) for _ in range(3))
    body = Body(
        "b",
        mass=1.0,
        sref=1.0,
        lref=1.0,
        aero_alpha=tuple(alpha),
        aero_mach=tuple(mach),
        ca=tuple(ca.ravel()),
        cn=tuple(cn.ravel()),
        cm=tuple(cm.ravel()),
    )
    system = System(VACUUM, ConstantAtmosphere(1.0, speed_of_sound=300.0), (body,))
    P = build_params(PhaseModel(system))
    for a, m in rng.uniform([-0.1, 0.0], [0.9, 1.6], size=(200, 2)):
        got = aero_coefficients(P, 0, a, m)
        point = [np.clip(a, alpha[0], alpha[-1]), np.clip(m, mach[0], mach[-1])]
        for k, table in enumerate((ca, cn, cm)):
            ref = RegularGridInterpolator((alpha, mach), table)(point)[0]
            assert abs(got[k] - ref) < 1e-13


def _pitch_run(cm_alpha, alpha_trim, theta0, cmq, *, t_end=12.0, dt=1e-3):
    """Force-free body flying up its +x axis at V; pitch theta0 about y_B."""
    alpha = np.radians([0.0, 60.0])
    cm = tuple(cm_alpha * (alpha - alpha_trim))
    body = Body(
        "b",
        mass=10.0,
        inertia=inertia_tensor((10.0, 20.0, 20.0)),
        sref=1.0,
        lref=1.0,
        cmq=cmq,
        aero_alpha=tuple(alpha),
        ca=(0.0, 0.0),
        cn=(0.0, 0.0),
        cm=cm,
    )
    system = System(VACUUM, ConstantAtmosphere(1.0), (body,))
    init = BodyInitial("b", altitude=1000.0, velocity_enu=(0.0, 0.0, 50.0), euler=(0, theta0, 0))
    run = RunSpec(
        system,
        InitialState(bodies=(init,)),
        (Phase("fly", end=Event("time", t_end)),),
        t_max=t_end + 1,
        dt=dt,
        output_dt=dt,
    )
    traj = simulate(run)
    assert traj.status.ok, traj.reason
    return traj


@pytest.mark.validation
def test_body_trims_at_alpha_trim():
    trim = np.radians(10.0)
    traj = _pitch_run(-0.5, trim, np.radians(2.0), cmq=-5.0, t_end=15.0)
    a = traj["b.alpha_total"]
    assert abs(a[-1] - trim) < 1e-6 * trim
    assert np.max(a) > trim + np.radians(1.0)  # it really swung through trim first
    np.testing.assert_allclose(np.abs(traj["b.alpha"]), a, atol=1e-12)


@pytest.mark.validation
def test_small_oscillation_frequency_and_damping_ratio():
    trim, cm_alpha, cmq = np.radians(10.0), -0.5, -1.0
    traj = _pitch_run(cm_alpha, trim, trim + np.radians(1.0), cmq)
    t, a = traj["time"], traj["b.alpha_total"] - trim
    qbar, S, L, inertia, V = 0.5 * 1.0 * 50.0**2, 1.0, 1.0, 20.0, 50.0
    w_n = np.sqrt(-qbar * S * L * cm_alpha / inertia)
    zeta = -cmq * qbar * S * L * (L / (2 * V)) / (2 * inertia * w_n)
    # zero crossings (linear interpolation) -> damped period; peaks -> log decrement
    s = np.sign(a)
    idx = np.nonzero(s[1:] != s[:-1])[0]
    crossings = t[idx] - a[idx] * (t[idx + 1] - t[idx]) / (a[idx + 1] - a[idx])
    w_d = np.pi / np.mean(np.diff(crossings))
    peaks = [
        np.max(np.abs(a[(t >= lo) & (t < hi)]))
        for lo, hi in zip(crossings, crossings[1:], strict=False)
    ]
    delta = np.mean(np.log(np.array(peaks[:-1]) / np.array(peaks[1:])))
    zeta_m = delta / np.sqrt(np.pi**2 + delta**2)  # half-period decrement
    w_n_m = w_d / np.sqrt(1 - zeta_m**2)
    assert len(crossings) > 10
    assert abs(w_n_m / w_n - 1) < 0.01, (w_n_m, w_n)
    assert abs(zeta_m / zeta - 1) < 0.01, (zeta_m, zeta)
    # without Cmq the oscillation does not decay (the damping is Cmq's)
    free = _pitch_run(cm_alpha, trim, trim + np.radians(1.0), 0.0, t_end=6.0)
    late = free["b.alpha_total"][free["time"] > 4.0] - trim
    assert np.max(np.abs(late)) > 0.99 * np.radians(1.0)


# ---- parachute-payload pendulum -------------------------------------------------
R0 = 1.0e6  # m: a small planet, so that positions resolve 1e-10 m
G_SURF = 3.711  # m/s^2, Mars-like surface gravity
MU = G_SURF * R0**2
RHO, CD, SREF = 0.0135, 0.46, 178.47
M_C, I_C, M_P = 16.0, 1126.5, 761.0
CP, ATT = 1.57, 8.0  # reference point and riser attach from the canopy CG [m]
L0, K, C = 10.0, 60000.0, 600.0
ALPHA_GRID = np.radians(np.arange(0.0, 181.0, 5.0))
CA_TAB = CD * np.cos(ALPHA_GRID)  # drag along -V, resolved in body axes
CN_TAB = CD * np.sin(ALPHA_GRID)


def _pendulum_system(table: bool) -> System:
    if table:
        canopy = Body(
            "canopy",
            mass=M_C,
            inertia=inertia_tensor((253.7, I_C, I_C)),
            sref=SREF,
            lref=15.0,
            cp=(CP, 0.0, 0.0),
            aero_axis=-1,
            aero_alpha=tuple(ALPHA_GRID),
            ca=tuple(CA_TAB),
            cn=tuple(CN_TAB),
            cm=(0.0,) * len(ALPHA_GRID),
            attach=(("riser", (-ATT, 0.0, 0.0)),),
        )
    else:
        canopy = Body(
            "canopy",
            mass=M_C,
            inertia=inertia_tensor((253.7, I_C, I_C)),
            cd=CD,
            sref=SREF,
            cp=(CP, 0.0, 0.0),
            attach=(("riser", (-ATT, 0.0, 0.0)),),
        )
    payload = Body("payload", mass=M_P, dof=3, attach=(("top", (0.0, 0.0, 0.0)),))
    riser = Line("riser", "canopy.riser", "payload.top", L0, K, C)
    planet = Planet(mu=MU, r_equator=R0, r_polar=R0, name="small")
    return System(planet, ConstantAtmosphere(RHO), (canopy, payload), lines=(riser,))


def _pendulum(table: bool, theta0: float, v0: float, t_end: float):
    system = _pendulum_system(table)
    # canopy tilted theta0 about north (z_B): its riser end swung east, the payload below it
    stretch = M_P * G_SURF / K
    x_att = -ATT * np.array([np.cos(theta0), np.sin(theta0)])  # (up, east) from canopy CG
    off_payload = x_att + np.array([-(L0 + stretch), 0.0])
    init = (
        BodyInitial("payload", altitude=20000.0, velocity_enu=(0.0, 0.0, -v0)),
        BodyInitial(
            "canopy",
            relative_to="payload",
            offset_enu=(-off_payload[1], 0.0, -off_payload[0]),
            velocity_enu=(0.0, 0.0, -v0),
            euler=(0.0, 0.0, theta0),
        ),
    )
    run = RunSpec(
        system,
        InitialState(bodies=init),
        (Phase("swing", end=Event("time", t_end)),),
        t_max=t_end + 1,
        dt=1e-3,
        output_dt=0.05,
    )
    traj = simulate(run)
    assert traj.status.ok, traj.reason
    return run, traj


def _planar_state(traj, i=0):
    """(x_N, y_N) of both bodies, canopy attitude angle about z_N and all rates."""
    q = [traj[f"canopy.q_NB[{a}]"][i] for a in range(4)]
    theta = 2 * np.arctan2(q[3], q[0])  # rotation about z (q = (cos t/2, 0, 0, sin t/2))
    return np.array(
        [
            traj["canopy.r_BN_N[0]"][i],
            traj["canopy.r_BN_N[1]"][i],
            theta,
            traj["canopy.v_BN_N[0]"][i],
            traj["canopy.v_BN_N[1]"][i],
            traj["canopy.omega_BN_B[2]"][i],
            traj["payload.r_BN_N[0]"][i],
            traj["payload.r_BN_N[1]"][i],
            traj["payload.v_BN_N[0]"][i],
            traj["payload.v_BN_N[1]"][i],
        ]
    )


_ALPHA_LIST, _CA_LIST, _CN_LIST = (list(map(float, a)) for a in (ALPHA_GRID, CA_TAB, CN_TAB))


def _interp(x, xs, ys):
    """np.interp for one scalar inside the grid, in plain Python (the reference runs
    ~4e5 evaluations: numpy's per-call overhead would be most of the test's time)."""
    k = min(max(bisect.bisect_right(xs, x) - 1, 0), len(xs) - 2)
    w = (x - xs[k]) / (xs[k + 1] - xs[k])
    return ys[k] + w * (ys[k + 1] - ys[k])


def _planar_rhs(t, s):
    """The planar pendulum written out in scalars: canopy (x, y, theta) and payload (x, y)
    joined by the riser, with the canopy's table aerodynamics at its reference point."""
    xc, yc, th, vxc, vyc, w, xp, yp, vxp, vyp = np.asarray(s, dtype=float).tolist()
    c, sn = math.cos(th), math.sin(th)  # ex = (c, sn), ey = (-sn, c)
    # aerodynamics at the reference point, which moves with v + omega x r
    vrx, vry = vxc - w * CP * sn, vyc + w * CP * c
    sgn = -1.0  # aero axis: the canopy flies along -x_B
    u, v = sgn * (vrx * c + vry * sn), sgn * (-vrx * sn + vry * c)
    alpha = math.atan2(abs(v), u)
    q_s = 0.5 * RHO * (u * u + v * v) * SREF
    ca, cn = _interp(alpha, _ALPHA_LIST, _CA_LIST), _interp(alpha, _ALPHA_LIST, _CN_LIST)
    f_bx, f_by = sgn * (-q_s * ca), sgn * (-q_s * cn * math.copysign(1.0, v) if v else 0.0)
    fx, fy = f_bx * c - f_by * sn, f_bx * sn + f_by * c
    m_aero = CP * f_by  # (CP ex) x F
    # riser: canopy attach -> payload
    rax, ray = xc - ATT * c, yc - ATT * sn
    vax, vay = vxc + w * ATT * sn, vyc - w * ATT * c
    dx, dy = xp - rax, yp - ray
    L = math.hypot(dx, dy)
    ex_, ey_ = dx / L, dy / L
    L_dot = ex_ * (vxp - vax) + ey_ * (vyp - vay)
    x = L - L0
    T = max(0.0, K * x + C * L_dot * min(1.0, x / 1e-5)) if x > 0 else 0.0
    m_line = -ATT * (c * T * ey_ - sn * T * ex_)
    gc = -MU / math.hypot(xc, yc) ** 3
    gp = -MU / math.hypot(xp, yp) ** 3
    return [
        vxc,
        vyc,
        w,
        gc * xc + (fx + T * ex_) / M_C,
        gc * yc + (fy + T * ey_) / M_C,
        (m_aero + m_line) / I_C,
        vxp,
        vyp,
        gp * xp - T * ex_ / M_P,
        gp * yp - T * ey_ / M_P,
    ]


@pytest.mark.validation
def test_pendulum_decay_matches_an_independent_integration():
    theta0, v0, t_end = np.radians(20.0), 40.0, 30.0
    _, traj = _pendulum(True, theta0, v0, t_end)
    s0 = _planar_state(traj, 0)
    t = traj["time"]
    sol = solve_ivp(
        _planar_rhs, (0.0, t_end), s0, method="DOP853", rtol=1e-12, atol=1e-10, t_eval=t
    )
    theta = np.array([_planar_state(traj, i)[2] for i in range(len(t))])
    rel_x = traj["canopy.r_BN_N[1]"] - traj["payload.r_BN_N[1]"]
    ref_rel_x = sol.y[1] - sol.y[7]
    assert np.max(np.abs(theta - sol.y[2])) < 1e-6 * theta0
    assert np.max(np.abs(rel_x - ref_rel_x)) < 1e-6 * np.max(np.abs(ref_rel_x))
    # it is a decaying swing: the last 5 s swing less than a third of the first
    first = np.max(np.abs(theta[t < 5.0]))
    last = np.max(np.abs(theta[t > t_end - 5.0]))
    assert last < first / 3
    # the reference point's velocity is not a detail: the CD model (drag along the CG's
    # velocity, at the same point) swings differently
    _, cg = _pendulum(False, theta0, v0, t_end)
    th_cg = np.array([_planar_state(cg, i)[2] for i in range(len(t))])
    assert np.max(np.abs(th_cg - theta)) > 1e-3


def test_3dof_table_body_equals_cd_body():
    """A 3DOF body flies at zero angle of attack: CA(0) acts as CD along -V."""
    base = Body("b", mass=50.0, dof=3, cd=0.7, sref=2.0)
    tab = dataclasses.replace(
        base, cd=0.0, aero_alpha=(0.0, 1.0), ca=(0.7, 0.1), cn=(0.0, 0.3), cm=(0.0, 0.0)
    )
    out = []
    for body in (base, tab):
        system = System(VACUUM, ConstantAtmosphere(0.05), (body,))
        init = BodyInitial("b", altitude=1000.0, velocity_enu=(30.0, 5.0, -10.0))
        run = RunSpec(
            system, InitialState(bodies=(init,)), (Phase("p", end=Event("time", 5.0)),), t_max=6.0
        )
        traj = simulate(run)
        assert traj.status.ok
        out.append(np.column_stack([traj[f"b.v_BN_N[{a}]"] for a in range(3)]))
    np.testing.assert_allclose(out[1], out[0], rtol=1e-12, atol=1e-12)


DECK = """
$run t_max = 1.0, dt = 0.01 $end
$planet mu = 1e-20, r_equator = 1.0 $end
$atmosphere model = 'constant', density = 1.0, speed_of_sound = 300.0 $end
$body name = 'b', mass = 10.0, inertia = 1, 2, 2, sref = 1.0, lref = 0.5, cmq = -0.1,
      {aero} $end
$initial body = 'b', altitude = 100.0 $end
$phase name = 'p', end = 'time', value = 1.0 $end
"""


def test_deck_reads_inline_and_csv_tables(tmp_path):
    inline = "aero_alpha_deg = 0, 10, aero_mach = 0.5, 1.5, ca = 1, 2, 3, 4, cm = 0, 0, -0.1, -0.2"
    deck = loads_deck(DECK.format(aero=inline), "t.deck")
    b = deck.run.system.bodies[0]
    assert b.aero_alpha == (0.0, np.radians(10.0)) and b.aero_mach == (0.5, 1.5)
    assert b.ca == (1, 2, 3, 4) and b.cn == (0, 0, 0, 0) and b.cm == (0, 0, -0.1, -0.2)
    csv = "alpha_deg, mach, ca, cn, cm\n10, 1.5, 4, 0, -0.2\n0, 0.5, 1, 0, 0\n10, 0.5, 3, 0, -0.1\n0, 1.5, 2, 0, 0\n"
    (tmp_path / "c.csv").write_text(csv)
    (tmp_path / "t.deck").write_text(DECK.format(aero="aero_table = 'c.csv'"))
    from posttraj.deck.load import load_deck

    b2 = load_deck(tmp_path / "t.deck").run.system.bodies[0]
    assert (b2.aero_alpha, b2.aero_mach, b2.ca, b2.cm) == (b.aero_alpha, b.aero_mach, b.ca, b.cm)
    (tmp_path / "c.csv").write_text(csv.rsplit("\n", 2)[0] + "\n")  # one grid cell missing
    with pytest.raises(DeckError) as err:
        load_deck(tmp_path / "t.deck")
    text = err.value.format()
    assert "t.deck:6" in text and "do not fill the grid" in text


def test_deck_rejects_a_short_inline_table():
    with pytest.raises(DeckError) as err:
        loads_deck(
            DECK.format(aero="aero_alpha = 0, 0.2, aero_mach = 0.5, 1.5, ca = 1, 2, 3"), "t.deck"
        )
    assert "t.deck:6" in err.value.format() and "2 x 2 = 4" in err.value.format()
