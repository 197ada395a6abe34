"""Right-hand side of the multibody equations of motion.

``rhs(t, y, P, mem)`` returns an :class:`RHSOut` (the derivative and its
diagnostics); it reads ``mem`` (a :class:`Memory`: the last accepted step's time,
line lengths and confluence positions) but never changes it.  Only the executive loop replaces memory, after an
accepted step, so Runge-Kutta stages cannot corrupt it and the same inputs give
the same bits.

Per body (Newton-Euler about the CG, B frame for rotation)::

    m r_ddot_N = m g(r_N) + D_N + sum_lines T u_N
    I w_dot_B = M_B - w x (I w)      M_B = r_cp x D_B + sum r_att x F_att_B
    q_dot = 1/2 q (x) (0, w)

Drag D = -1/2 rho |V| V CD Sref, V = v_N - omega_planet x r_N - wind_N (air-relative).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from posttraj.core._jit import borrowed, jit, jit_inline, shaped
from posttraj.core.aero import (
    body_added_inertia,
    body_added_mass,
    density_rate,
    fill_area_fraction,
    size_fraction,
    table_aero,
)
from posttraj.core.canopy import canopy_cds
from posttraj.core.confluence import (
    DAMP_BDF2,
    EP_ALL_SLACK,
    EP_CONVERGED,
    ep_work_size,
    line_tension,
    offset_stretch,
    solve_ep_params,
)
from posttraj.core.environment import (
    density,
    drag_coefficient,
    speed_of_sound,
    wind_enu,
    wind_rate_enu,
)
from posttraj.core.kinematics import dcm_NB_into, quat_dot_into
from posttraj.core.params import (
    ADDED_NONE,
    AF_AXIS,
    AF_MODEL,
    AI_TABLE,
    ATM_CONSTANT,
    BF_CDS,
    BF_CP,
    BF_MASS,
    BF_SREF,
    BI_CAN_LEN,
    BI_CDT_LEN,
    BI_DOF,
    BI_OFFSET,
    CI_MODEL,
    CI_OFFSET,
    CONF_EQUILIBRIUM,
    LF_C,
    LF_L0,
    LT_A,
    LT_ACTIVE,
    LT_B,
    LT_EPA,
    LT_EPB,
    MP_DR0_B,
    MP_DT_B,
    MP_KINK,
    MP_R0_A,
    MP_RATE,
    MP_REL_A,
    MP_REL_B,
    MP_WIDTH,
    PI_INDEX,
    PI_KIND,
    POINT_BODY,
    S_OMEGA,
    S_Q,
    S_R,
    S_V,
    TAUT_STRETCH,
)
from posttraj.core.planet import (
    dcm_PL,
    geodetic_N,
    gravity_xyz,
    rotate_P_to_N,
    up_N,
)


@jit
def body_dcms(y, body_i):
    """DCMs (n_bodies, 3, 3) B -> N from the state; identity for 3DOF bodies."""
    out = np.zeros((body_i.shape[0], 3, 3))
    body_dcms_into(y, body_i, out)
    return out


@jit
def body_dcms_into(y, body_i, out):
    """:func:`body_dcms` written into ``out`` (n_bodies, 3, 3), which must be zeroed."""
    y, body_i, out = borrowed((y, body_i, out))
    nb = body_i.shape[0]
    for i in range(nb):
        if body_i[i, BI_DOF] == 6:
            o = body_i[i, BI_OFFSET] + S_Q  # q_NB
            n = np.sqrt(y[o] ** 2 + y[o + 1] ** 2 + y[o + 2] ** 2 + y[o + 3] ** 2)
            dcm_NB_into(y[o] / n, y[o + 1] / n, y[o + 2] / n, y[o + 3] / n, out[i])
        else:
            out[i, 0, 0] = out[i, 1, 1] = out[i, 2, 2] = 1.0


@jit
def _mv(M, a, b, c):
    """M @ (a, b, c) for M (3, 3), as a tuple."""
    return (
        M[0, 0] * a + M[0, 1] * b + M[0, 2] * c,
        M[1, 0] * a + M[1, 1] * b + M[1, 2] * c,
        M[2, 0] * a + M[2, 1] * b + M[2, 2] * c,
    )


@jit
def _mtv(M, a, b, c):
    """M.T @ (a, b, c) for M (3, 3), as a tuple."""
    return (
        M[0, 0] * a + M[1, 0] * b + M[2, 0] * c,
        M[0, 1] * a + M[1, 1] * b + M[2, 1] * c,
        M[0, 2] * a + M[1, 2] * b + M[2, 2] * c,
    )


@jit
def _cross(a0, a1, a2, b0, b1, b2):
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


@jit_inline
def air_velocity(r_N, v_N, t, P):
    """Air-relative velocity [m/s, N] and geodetic altitude [m] of a point at r_N (3,)
    [m, N] moving at v_N (3,) [m/s, N]: the tuple (v0, v1, v2, alt), no array made."""
    va0, va1, va2, alt, _lat, _lon, _w0, _w1, _w2 = air_velocity_wind(r_N, v_N, t, P)
    return va0, va1, va2, alt


@jit_inline
def air_velocity_wind(r_N, v_N, t, P):
    """:func:`air_velocity` and what it finds on the way: (v0, v1, v2, alt, lat, lon,
    w0, w1, w2), the point's geodetic latitude and longitude [rad] and the wind [m/s, N]
    (zeros without wind)."""
    w = P.omega_planet
    va0 = v_N[0] + w * r_N[1]  # - omega x r, omega = (0, 0, w)
    va1 = v_N[1] - w * r_N[0]
    va2 = v_N[2]
    lat, lon, alt = geodetic_N(r_N, t, P.omega_planet, P.r_eq, P.r_pol)
    w0 = w1 = w2 = 0.0
    if P.wind_on:
        w_enu = wind_enu(alt, t, P)
        w_N = rotate_P_to_N(dcm_PL(lat, lon) @ w_enu, P.omega_planet, t)
        w0, w1, w2 = w_N[0], w_N[1], w_N[2]
        va0 -= w0
        va1 -= w1
        va2 -= w2
    return va0, va1, va2, alt, lat, lon, w0, w1, w2


@jit
def air_velocity_N(r_N, v_N, t, P):
    """Air-relative velocity (3,) [m/s, N] and geodetic altitude [m] of a point
    (:func:`air_velocity` as an array)."""
    va0, va1, va2, alt = air_velocity(r_N, v_N, t, P)
    return np.array((va0, va1, va2)), alt


@jit_inline
def drag_area(t, P, i, mach):
    """CD*S [m^2] of body i with the CD model at time t and Mach number ``mach`` (read
    only with a CD(Mach) table, which replaces CD), before a phase fill's area fraction:
    with canopy stages (``core/canopy.py``) their drag area at nominal CD, scaled by
    CD(Mach) / CD with a table.  What the drag force and the peaks of canopy drag use."""
    cds = P.body_f[i, BF_CDS]
    has_table = P.body_i[i, BI_CDT_LEN] > 0
    if has_table:
        cds = drag_coefficient(mach, P, i) * P.body_f[i, BF_SREF]
    if P.body_i[i, BI_CAN_LEN] > 0:
        if has_table:
            cds *= canopy_cds(t, P, i) / P.body_f[i, BF_CDS]
        else:
            cds = canopy_cds(t, P, i)
    return cds


@jit_inline
def cd_drag(t, y, P, i, still_air):
    """Drag (3,) [N, N] of a body with the CD model, -1/2 rho |V| V CD Sref (times the
    fill fraction), V the air-relative velocity of the CG (CD from its Mach table if any),
    the dynamic pressure 1/2 rho V^2 [Pa] and the Mach number its CD table was read at
    (nan without a table)."""
    y, P = borrowed((y, P))
    o = P.body_i[i, BI_OFFSET]
    cds = P.body_f[i, BF_CDS]
    has_table = P.body_i[i, BI_CDT_LEN] > 0
    area_factor, _ = fill_area_fraction(P, i, t)
    if still_air:
        va0, va1, va2 = y[o + 3], y[o + 4], y[o + 5]
        rho = P.atm_rho0 * P.atm_scale
        alt = 0.0  # not needed: constant density and speed of sound
    else:
        va0, va1, va2, alt = air_velocity(y[o : o + 3], y[o + 3 : o + 6], t, P)
        rho = density(alt, P)
    speed = np.sqrt(va0 * va0 + va1 * va1 + va2 * va2)
    mach = speed / speed_of_sound(alt, P) if has_table else np.nan
    cds = drag_area(t, P, i, mach) * area_factor
    q = -0.5 * rho * speed * cds
    dx, dy, dz = q * va0, q * va1, q * va2
    # the dynamic pressure as core.integrate.air_speed_qbar forms it (the peaks')
    return dx, dy, dz, 0.5 * rho * speed**2, mach


@jit
def table_aero_state(t, y, P, i, D, still_air):
    """Aerodynamics of a body with coefficient tables, from its state.

    The coefficients see the air-relative velocity of the moment reference point
    r_ref (``cp``, B from the CG): v + omega x r_ref, so the body's rotation damps
    (docs/PHYSICS.md).  A 3DOF body flies at zero angle of attack (force -q S CA
    along its velocity).

    Parameters
    ----------
    D : (3, 3) DCM B -> N of the body (identity for 3DOF)

    Returns
    -------
    out : (16,) force F_N (3) [N, N], moment about the CG M_B (3) [N m, B], total angle
        of attack [rad], aerodynamic roll angle [rad], Mach, dynamic pressure [Pa],
        force F_B (3) [N, B], moment about the reference point (3) [N m, B]
    """
    o = P.body_i[i, BI_OFFSET]
    six = P.body_i[i, BI_DOF] == 6
    c0, c1, c2 = P.body_f[i, BF_CP], P.body_f[i, BF_CP + 1], P.body_f[i, BF_CP + 2]
    pos = y[o : o + 3].copy()
    vel = y[o + 3 : o + 6].copy()
    w_air_B = np.zeros(3)
    if six:
        w0, w1, w2 = y[o + 10], y[o + 11], y[o + 12]
        arm = _mv(D, c0, c1, c2)
        w_N = _mv(D, w0, w1, w2)
        rot = _cross(w_N[0], w_N[1], w_N[2], arm[0], arm[1], arm[2])
        for a in range(3):
            pos[a] += arm[a]
            vel[a] += rot[a]
        # rates relative to the air (the atmosphere turns with the planet about z_N)
        w_air_B[0] = w0 - D[2, 0] * P.omega_planet
        w_air_B[1] = w1 - D[2, 1] * P.omega_planet
        w_air_B[2] = w2 - D[2, 2] * P.omega_planet
    if still_air:
        v_air = vel
        rho = P.atm_rho0 * P.atm_scale
        sound = P.atm_sound
    else:
        v_air, alt = air_velocity_N(pos, vel, t, P)
        rho = density(alt, P)
        sound = speed_of_sound(alt, P)
    af, _ = size_fraction(P, i, t)  # a phase fill or the canopy stages
    area = P.body_f[i, BF_SREF] * af
    s = P.aero_f[i, AF_AXIS]
    va_B = np.zeros(3)
    if six:
        vb = _mtv(D, v_air[0], v_air[1], v_air[2])
        va_B[0], va_B[1], va_B[2] = vb[0], vb[1], vb[2]
    else:  # no attitude: the velocity is the flight axis
        va_B[0] = s * np.sqrt(v_air[0] ** 2 + v_air[1] ** 2 + v_air[2] ** 2)
    aero = table_aero(P, i, va_B, w_air_B, rho, sound, area)
    out = np.zeros(16)
    if six:
        fN = _mv(D, aero[0], aero[1], aero[2])
        mc = _cross(c0, c1, c2, aero[0], aero[1], aero[2])
        for a in range(3):
            out[a] = fN[a]
            out[3 + a] = aero[3 + a] + mc[a]
    elif va_B[0] != 0.0:
        scale = aero[0] / va_B[0]  # axial force -q S CA along the velocity
        for a in range(3):
            out[a] = scale * v_air[a]
    for a in range(4):
        out[6 + a] = aero[6 + a]
    for a in range(6):
        out[10 + a] = aero[a]
    return out


@jit_inline
def added_mass_state(t, y, P, i, D):
    """Added-mass terms of body ``i`` (Kirchhoff, fluid impulse M_a u at the CG).

    Returns
    -------
    out : (12,) u (3) air-relative velocity of the CG [m/s, B]; M_a u (3) [kg m/s, B];
        m_ax, m_lat [kg]; the extra force (3) [N, B]
        -(dM_a/dt u + omega x (M_a u) - M_a (omega x u)) + M_a C_BN a_air, a_air the
        air's acceleration along the CG's path (Omega x v of the rotating atmosphere;
        in a wind also the wind's rate along the path, its altitude gradient times
        h_dot and a gust's time rate, and Omega x wind); density at the CG [kg/m^3]; and (14,) the lateral
        apparent moment of inertia [kg m^2] and its rate [kg m^2/s] (6DOF)
    """
    o = P.body_i[i, BI_OFFSET]
    six = P.body_i[i, BI_DOF] == 6
    W = P.omega_planet
    r = y[o : o + 3]
    v = y[o + 3 : o + 6]
    va0, va1, va2, alt, lat, lon, wn0, wn1, wn2 = air_velocity_wind(r, v, t, P)
    rho = density(alt, P)
    rn = np.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    h_dot = (r[0] * (v[0] + W * r[1]) + r[1] * (v[1] - W * r[0]) + r[2] * v[2]) / rn
    rho_dot = density_rate(alt, h_dot, P)
    m_ax, m_lat, m_ax_dot, m_lat_dot = body_added_mass(P, i, t, rho, rho_dot)
    if not six:  # a point has no axes: the axial value in every direction
        m_lat, m_lat_dot = m_ax, m_ax_dot
    u = _mtv(D, va0, va1, va2)
    w0 = w1 = w2 = 0.0
    if six:
        w0, w1, w2 = y[o + 10], y[o + 11], y[o + 12]
    p0, p1, p2 = m_ax * u[0], m_lat * u[1], m_lat * u[2]
    wp = _cross(w0, w1, w2, p0, p1, p2)
    wu = _cross(w0, w1, w2, u[0], u[1], u[2])
    # the air's acceleration along the CG's path [m/s^2, N]: Omega x v (the atmosphere
    # turning with the planet) plus, in a wind, the wind's rate along the path (its
    # altitude gradient times h_dot, a gust's time rate) and Omega x wind (the wind
    # vector turns with the planet); the local axes' turn as the body moves over the
    # planet (~ V / R of the wind) is neglected
    a0, a1, a2 = -W * v[1], W * v[0], 0.0
    if P.wind_on:
        dw_N = rotate_P_to_N(dcm_PL(lat, lon) @ wind_rate_enu(alt, h_dot, t, P), W, t)
        a0 += dw_N[0] - W * wn1
        a1 += dw_N[1] + W * wn0
        a2 += dw_N[2]
    ab = _mtv(D, a0, a1, a2)
    out = np.empty(14)
    out[12], out[13] = body_added_inertia(P, i, t, rho, rho_dot) if six else (0.0, 0.0)
    out[0], out[1], out[2] = u[0], u[1], u[2]
    out[3], out[4], out[5] = p0, p1, p2
    out[6], out[7] = m_ax, m_lat
    out[8] = -(m_ax_dot * u[0] + wp[0] - m_ax * wu[0]) + m_ax * ab[0]
    out[9] = -(m_lat_dot * u[1] + wp[1] - m_lat * wu[1]) + m_lat * ab[1]
    out[10] = -(m_lat_dot * u[2] + wp[2] - m_lat * wu[2]) + m_lat * ab[2]
    out[11] = rho
    return out


@jit
def added_mass_state_call(t, y, P, i, D):
    """:func:`added_mass_state` as a call (the output rows'; the right-hand side inlines it,
    and each inlined copy is compiled again)."""
    return added_mass_state(t, y, P, i, D)


@jit
def added_inertia_rate(w0, w1, w2, mx, my, mz, Iw, inertia, ma, D, omega_planet):
    """Angular acceleration (3,) [rad/s^2, B] of a body with a lateral apparent inertia.

    The fluid's angular impulse is h = I_a w_r, I_a = diag(0, i_a, i_a) in B, w_r the
    body's rate relative to the air (the air turns with the planet, Omega along z_N); with
    d/dt|_B (C^T Omega) = -w x C^T Omega (Kirchhoff, Lamb Sec. 124):

        (I + I_a) w_dot = M - w x (I w + h) - dI_a/dt w_r - I_a (w x C^T Omega)

    ``M`` (mx, my, mz) [N m, B] includes the Munk moment; ``Iw`` = I w; ``inertia`` the
    body's (3, 3) tensor [kg m^2, B]; ``ma`` from :func:`added_mass_state`.
    """
    ia, ia_dot = ma[12], ma[13]
    W = omega_planet
    o0, o1, o2 = W * D[2, 0], W * D[2, 1], W * D[2, 2]  # C^T Omega [rad/s, B]
    r1, r2 = w1 - o1, w2 - o2  # the lateral rates relative to the air
    h1, h2 = ia * r1, ia * r2
    g = _cross(w0, w1, w2, Iw[0], Iw[1] + h1, Iw[2] + h2)
    wo = _cross(w0, w1, w2, o0, o1, o2)
    b0 = mx - g[0]
    b1 = my - g[1] - ia_dot * r1 - ia * wo[1]
    b2 = mz - g[2] - ia_dot * r2 - ia * wo[2]
    a = inertia.copy()
    a[1, 1] += ia
    a[2, 2] += ia
    # Cramer's rule on the symmetric positive definite 3 x 3
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    x0 = (
        b0 * c00 + a[0, 1] * (a[1, 2] * b2 - b1 * a[2, 2]) + a[0, 2] * (b1 * a[2, 1] - a[1, 1] * b2)
    ) / det
    x1 = (
        a[0, 0] * (b1 * a[2, 2] - a[1, 2] * b2) + b0 * c01 + a[0, 2] * (a[1, 0] * b2 - b1 * a[2, 0])
    ) / det
    x2 = (
        a[0, 0] * (a[1, 1] * b2 - b1 * a[2, 1]) + a[0, 1] * (b1 * a[2, 0] - a[1, 0] * b2) + b0 * c02
    ) / det
    return x0, x1, x2


@jit
def added_mass_acceleration(m, fx, fy, fz, ma, D):
    """CG acceleration (3,) [m/s^2, N] of a body of mass m [kg] with added mass:
    (m 1 + M_a) a = F + extra in B (M_a diagonal there), F = (fx, fy, fz) [N, N]."""
    fb = _mtv(D, fx, fy, fz)
    a0 = (fb[0] + ma[8]) / (m + ma[6])
    a1 = (fb[1] + ma[9]) / (m + ma[7])
    a2 = (fb[2] + ma[10]) / (m + ma[7])
    return _mv(D, a0, a1, a2)


@jit
def point_positions(y, pt_i, pt_r_B, body_i, conf_i, dcms, origin):
    """Endpoint positions (n_points, 3) relative to ``origin`` [m] and velocities [m/s], N.

    Rows of equilibrium points are left zero (they are solved).
    """
    pos = np.zeros((pt_i.shape[0], 3))
    vel = np.zeros((pt_i.shape[0], 3))
    point_positions_into(y, pt_i, pt_r_B, body_i, conf_i, dcms, origin, pos, vel)
    return pos, vel


@jit
def point_positions_into(y, pt_i, pt_r_B, body_i, conf_i, dcms, origin, pos, vel):
    """:func:`point_positions` written into ``pos``, ``vel`` (n_points, 3), zeroed."""
    y, pt_i, pt_r_B, body_i, conf_i, dcms, origin, pos, vel = borrowed(
        (y, pt_i, pt_r_B, body_i, conf_i, dcms, origin, pos, vel)
    )
    npt = pt_i.shape[0]
    for i in range(npt):
        j = pt_i[i, PI_INDEX]
        if pt_i[i, PI_KIND] == POINT_BODY:
            o = body_i[j, BI_OFFSET]
            if body_i[j, BI_DOF] == 6:
                D = dcms[j]
                arm = _mv(D, pt_r_B[i, 0], pt_r_B[i, 1], pt_r_B[i, 2])
                w = _mv(D, y[o + S_OMEGA], y[o + S_OMEGA + 1], y[o + S_OMEGA + 2])
                rot = _cross(w[0], w[1], w[2], arm[0], arm[1], arm[2])
            else:
                arm = (0.0, 0.0, 0.0)
                rot = (0.0, 0.0, 0.0)
            for a in range(3):
                pos[i, a] = (y[o + S_R + a] - origin[a]) + arm[a]
                vel[i, a] = y[o + S_V + a] + rot[a]
        elif conf_i[j, CI_MODEL] != CONF_EQUILIBRIUM:
            o = conf_i[j, CI_OFFSET]
            for a in range(3):
                pos[i, a] = y[o + S_R + a] - origin[a]
                vel[i, a] = y[o + S_V + a]


class Memory(NamedTuple):
    """What the right-hand side reads from the last accepted step (never from a stage).

    Only the executive loop makes a new one, after an accepted step
    (:func:`memory_after_step`), so the same inputs always give the same bits.

    Attributes
    ----------
    t : float
        Time of the last accepted step [s] (-inf: none yet, no damping rate).
    lengths : ndarray, shape (n_lines,)
        Line end-to-end lengths then [m] (backward-difference damping rate).
    points : ndarray, shape (n_conf, MP_WIDTH)
        Confluence positions then, relative to the CG of body 0, N axes [m], and
        their rates [m/s]: the Newton warm start is their linear extrapolation to t;
        then what the kinematic damping rate needs (``core.params`` MP_*).
    peaks : ndarray, shape (n_lines,)
        Largest strain (L - L0) / L0 of each line at an accepted step [-] (>= 0): the
        hysteresis memory of line materials (``core.confluence.elastic_tension``).
    """

    t: float
    lengths: np.ndarray
    points: np.ndarray
    peaks: np.ndarray


AO_QBAR, AO_ALPHA_T, AO_MACH = 0, 1, 2  # columns of RHSOut.aero


class RHSOut(NamedTuple):
    """The derivative of the state and the diagnostics of one evaluation.

    Attributes
    ----------
    y_dot : ndarray, shape (n_state,)
        Time derivative of the state (layout: ``core.params``).
    tensions : ndarray, shape (n_lines,)
        Line tensions [N] (0 slack or released).
    lengths : ndarray, shape (n_lines,)
        Line end-to-end lengths [m].
    conf_r_N : ndarray, shape (n_conf, 3)
        Confluence positions from the planet centre, N [m].
    conf_rel_N : ndarray, shape (n_conf, 3)
        The same relative to the CG of body 0, N axes [m].
    points_rel_N : ndarray, shape (n_points, 3)
        Every line end point relative to the CG of body 0, N axes [m]
        (row ``p`` is point ``p`` of ``P.pt_i``).
    specific_force_N : ndarray, shape (n_bodies, 3)
        Non-gravitational force per unit mass on each body (aerodynamic + lines),
        N [m/s^2]: what an accelerometer at the CG reads.
    aero : ndarray, shape (n_bodies, 3)
        Column 0 (``AO_QBAR``): 1/2 rho V^2 of each body with aerodynamics [Pa], nan
        for a body without; column 1 (``AO_ALPHA_T``): the total angle of attack of each
        body with coefficient tables at its moment reference point (what its tables
        read) [rad], nan for the others; column 2 (``AO_MACH``): the Mach number the
        body's tables were read at (a CD(Mach) table at the CG, coefficient tables at
        the moment reference point), nan for a body without tables.  (One array: each
        array of an RHSOut costs reference counting every time the loop moves one.)
    ep_iterations : int
        Newton iterations of the equilibrium-point solve.
    ep_residual : float
        |sum of line forces| at the equilibrium points [N].
    status : int
        ``EP_CONVERGED`` or the solve's failure status.
    peaks : ndarray, shape (n_lines,)
        Each line's peak strain including this point, max(mem.peaks, strain, 0) [-]:
        the hysteresis memory an accepted step leaves (:func:`memory_after_step`).
    """

    y_dot: np.ndarray
    tensions: np.ndarray
    lengths: np.ndarray
    conf_r_N: np.ndarray
    conf_rel_N: np.ndarray
    points_rel_N: np.ndarray
    specific_force_N: np.ndarray
    aero: np.ndarray
    ep_iterations: int
    ep_residual: float
    status: int
    peaks: np.ndarray


@jit
def memory_after_step(mem, t, out, buf):
    """Memory for the steps after one accepted at time ``t`` with evaluation ``out``,
    written into the arrays of ``buf`` (a Memory of buffers, distinct from ``mem``'s; its
    t unused), which the returned Memory holds.

    Lengths, confluence points and line peak strains are those of ``out``; the
    points' rates are their backward difference since ``mem``.
    """
    mem, out = borrowed((mem, out))
    points = buf.points
    points[:, :] = mem.points  # the columns beyond the paper's 6 (MP_*) carried
    prel = out.conf_rel_N
    for c in range(prel.shape[0]):
        for a in range(3):
            points[c, a] = prel[c, a]
            points[c, 3 + a] = (prel[c, a] - mem.points[c, a]) / (t - mem.t)
    buf.lengths[:] = out.lengths
    buf.peaks[:] = out.peaks
    return Memory(t, buf.lengths, points, buf.peaks)


# MP_DT_B marker: the first step after a kink uses the trapezoidal rule from A with the
# points' right-hand velocity at A (found by a backward-Euler solve RESTART_DT after A).
TRAPEZOID = -2.0
RESTART_DT = 1e-7  # s: velocity error ~ RESTART_DT |p''| + x_tol-ish / RESTART_DT


@jit_inline
def ep_prediction(t, origin, mem_t, mem_p, P, phat):
    """Leading coefficient c0 [1/s] of the equilibrium points' velocity v = c0 (p - p_hat)
    at time t, and p_hat written into ``phat`` (n_ep, 3), local to ``origin`` [m].

    BDF2 through the memory's points A (``mem_t``) and B when B is usable and
    t - t_A <= 2 (t_A - t_B) (variable-step BDF2 is zero-stable to a ratio of 2.41); the
    trapezoidal rule from A after a kink (see :func:`step_memory`); otherwise backward
    Euler from A.  c0 = 0 (no rate) if t <= t_A.
    """
    origin, mem_p, P, phat = borrowed((origin, mem_p, P, phat))
    tau = t - mem_t
    if not (tau > 0.0) or not np.isfinite(tau):
        for c in range(P.conf_i.shape[0]):
            j = P.conf_i[c, 2]
            if j >= 0:
                for a in range(3):
                    phat[j, a] = mem_p[c, MP_REL_A + a]
        return 0.0
    b = mem_p[0, MP_DT_B]
    if b == TRAPEZOID:  # restart after a kink: MP_REL_B holds the velocity at A [m/s]
        for c in range(P.conf_i.shape[0]):
            j = P.conf_i[c, 2]
            if j >= 0:
                for a in range(3):
                    p_a = mem_p[c, MP_REL_A + a] + (mem_p[c, MP_R0_A + a] - origin[a])
                    phat[j, a] = p_a + 0.5 * tau * mem_p[c, MP_REL_B + a]
        return 2.0 / tau
    c0 = 1.0 / tau
    cb = 0.0
    if b > 0.0 and tau <= 2.0 * b:
        c0 = 1.0 / tau + 1.0 / (tau + b)
        cb = tau / (b * (tau + b))
    for c in range(P.conf_i.shape[0]):
        j = P.conf_i[c, 2]
        if j >= 0:
            for a in range(3):
                p_a = mem_p[c, MP_REL_A + a] + (mem_p[c, MP_R0_A + a] - origin[a])
                d_ba = (mem_p[c, MP_REL_B + a] - mem_p[c, MP_REL_A + a]) + mem_p[c, MP_DR0_B + a]
                phat[j, a] = p_a - (cb / c0) * d_ba
    return c0


@jit
def advance_memory(t, y, lengths, conf_rel, peaks, P, mem):
    """:func:`advance_memory_into` in arrays of its own."""
    nc = P.conf_i.shape[0]
    buf = Memory(
        0.0, np.empty(lengths.shape[0]), np.empty((nc, MP_WIDTH)), np.empty(peaks.shape[0])
    )
    return advance_memory_into(
        t, y, lengths, conf_rel, peaks, P, mem, buf, np.empty((max(P.n_ep, 1), 3))
    )


@jit_inline
def advance_memory_into(t, y, lengths, conf_rel, peaks, P, mem, buf, phat):
    """Memory for the evaluations after time t (kinematic damping rate): point A at t
    (``lengths`` (n_lines,) [m], ``conf_rel`` (n_conf, 3) relative to body 0 [m], from the
    evaluation at (t, y) that used ``mem_*``), point B the old A unless t is a kink
    (``mem_p[:, MP_KINK]``).  The rate of an equilibrium point is its velocity
    c0 (p - p_hat) relative to body 0 [m/s].  Returns a Memory, kink flag cleared, held in
    the arrays of ``buf`` (a Memory of buffers distinct from ``mem``'s, its t unused);
    ``phat`` (max(n_ep, 1), 3) is scratch."""
    y, lengths, conf_rel, peaks, P, mem, phat = borrowed(
        (y, lengths, conf_rel, peaks, P, mem, phat)
    )
    mem_t, mem_p = mem.t, mem.points
    nc = P.conf_i.shape[0]
    new = buf.points
    new[:, :] = 0.0
    o0 = P.body_i[0, BI_OFFSET]
    origin = y[o0 + S_R : o0 + S_R + 3]
    phat[:, :] = 0.0
    c0 = ep_prediction(t, origin, mem_t, mem_p, P, phat) if P.n_ep > 0 else 0.0
    dt = t - mem_t
    for c in range(nc):
        j = P.conf_i[c, 2]
        for a in range(3):
            new[c, MP_REL_A + a] = conf_rel[c, a]
            if j >= 0 and c0 > 0.0:  # an equilibrium point: c0 (p - p_hat) - v_0
                new[c, MP_RATE + a] = c0 * (conf_rel[c, a] - phat[j, a]) - y[o0 + S_V + a]
            elif dt > 0.0 and np.isfinite(dt):
                new[c, MP_RATE + a] = (conf_rel[c, a] - mem_p[c, MP_REL_A + a]) / dt
            new[c, MP_REL_B + a] = mem_p[c, MP_REL_A + a]
            new[c, MP_R0_A + a] = origin[a]
            new[c, MP_DR0_B + a] = mem_p[c, MP_R0_A + a] - origin[a]
        new[c, MP_DT_B] = dt if (mem_p[c, MP_KINK] == 0.0 and np.isfinite(dt)) else -1.0
    buf.lengths[:] = lengths
    buf.peaks[:] = peaks
    return Memory(t, buf.lengths, new, buf.peaks)


@jit_inline
def step_memory(t, y, k1, lengths, conf_rel, peaks, P, mem, buf, phat):
    """Memory for the evaluations inside a step starting at (t, y) (kinematic rate): the
    memory advanced to t (:func:`advance_memory_into`, in ``buf``, scratch ``phat``).  If t is a kink (``MP_KINK``: a line
    went slack or taut) the history before it is useless; the equilibrium points'
    right-hand velocity at t is then found by one backward-Euler solve RESTART_DT later
    (state y + RESTART_DT k1) and the step uses the trapezoidal rule (second order)."""
    y, k1, lengths, conf_rel, peaks, P, mem = borrowed((y, k1, lengths, conf_rel, peaks, P, mem))
    s = advance_memory_into(t, y, lengths, conf_rel, peaks, P, mem, buf, phat)
    if P.n_ep == 0 or mem.points.shape[0] == 0 or mem.points[0, MP_KINK] == 0.0:
        return s
    d = RESTART_DT
    o = rhs(t + d, y + d * k1, P, s)
    if o.status != EP_CONVERGED:
        return s  # backward Euler from t
    o0 = P.body_i[0, BI_OFFSET]
    s_p = s.points
    for c in range(P.conf_i.shape[0]):
        if P.conf_i[c, 2] >= 0:
            for a in range(3):
                s_p[c, MP_RATE + a] = (o.conf_rel_N[c, a] - conf_rel[c, a]) / d
                s_p[c, MP_REL_B + a] = s_p[c, MP_RATE + a] + y[o0 + S_V + a]
            s_p[c, MP_DT_B] = TRAPEZOID
    return s


@jit_inline
def _end(x_ep, pos, j, i, a):
    """Coordinate a [m] of a line end: equilibrium point j (if j >= 0) or point i."""
    return x_ep[j, a] if j >= 0 else pos[i, a]


@jit_inline
def _known_v(vel, j, i, a):
    """Velocity coordinate a [m/s] of a known line end i (0 at an equilibrium point)."""
    return vel[i, a] if j < 0 else 0.0


@jit_inline
def kinematic_ref_stretch(x_ep, pos, vel, phat, c0, P, mem_len, kappa):
    """Base stretches [m] (n_lines,) of the kinematic rate ``c0 (L - L_ref)``, written into
    ``kappa``: ``kappa = |e0| - L_ref`` with e0 = the line's vector between its base
    points (p_hat at an equilibrium point, the position x at a known end) and
    ``L_ref = u . e``, e = w_b - w_a (w = p_hat at an equilibrium point, x - v / c0 at a
    known end), u the line's direction with its points at ``x_ep`` (n_ep, 3); local
    frame.  ``L - L_ref = (|e0 + g| - |e0|) + kappa`` (g the points' offsets from p_hat,
    ``core.confluence.offset_stretch``), and kappa is formed without cancellation:
    ``|e0| - u . e0 = |D x e0|^2 / (|D| (|D| |e0| + D . e0))`` (D the unnormalised
    direction) plus ``u . (v_b - v_a) / c0`` over the known ends.  A line slack at the
    memory's point A starts from L0 (``kappa <= |e0| - L0``).  Returns True if any of
    these lines is damped (else the rate does not matter)."""
    x_ep, pos, vel, phat, P, mem_len, kappa = borrowed((x_ep, pos, vel, phat, P, mem_len, kappa))
    damped = False
    for li in range(P.line_topo.shape[0]):
        ia = P.line_topo[li, LT_A]
        ib = P.line_topo[li, LT_B]
        ja = P.line_topo[li, LT_EPA]
        jb = P.line_topo[li, LT_EPB]
        if ja < 0 and jb < 0:
            continue
        damped = damped or P.line_f[li, LF_C] > 0.0
        # D: the direction's vector at x_ep; E: the base vector e0; dv = D . (v_b - v_a)
        D0 = _end(x_ep, pos, jb, ib, 0) - _end(x_ep, pos, ja, ia, 0)
        D1 = _end(x_ep, pos, jb, ib, 1) - _end(x_ep, pos, ja, ia, 1)
        D2 = _end(x_ep, pos, jb, ib, 2) - _end(x_ep, pos, ja, ia, 2)
        E0 = _end(phat, pos, jb, ib, 0) - _end(phat, pos, ja, ia, 0)
        E1 = _end(phat, pos, jb, ib, 1) - _end(phat, pos, ja, ia, 1)
        E2 = _end(phat, pos, jb, ib, 2) - _end(phat, pos, ja, ia, 2)
        V0 = _known_v(vel, jb, ib, 0) - _known_v(vel, ja, ia, 0)
        V1 = _known_v(vel, jb, ib, 1) - _known_v(vel, ja, ia, 1)
        V2 = _known_v(vel, jb, ib, 2) - _known_v(vel, ja, ia, 2)
        dv = D0 * V0 + D1 * V1 + D2 * V2
        dd = D0 * D0 + D1 * D1 + D2 * D2
        ee = E0 * E0 + E1 * E1 + E2 * E2
        de = D0 * E0 + D1 * E1 + D2 * E2
        c_0 = D1 * E2 - D2 * E1
        c_1 = D2 * E0 - D0 * E2
        c_2 = D0 * E1 - D1 * E0
        ld = np.sqrt(dd)
        le = np.sqrt(ee)
        den = ld * (ld * le + de)
        if den > 0.0:
            k = (c_0 * c_0 + c_1 * c_1 + c_2 * c_2) / den
            if c0 > 0.0:
                k += dv / (ld * c0)
        else:
            k = 0.0  # a line of zero length: no direction, no rate
        if mem_len[li] <= P.line_f[li, LF_L0]:
            # slack at A: while slack the point's position is a selection rule, not
            # motion, so the line's rate starts from its free length (as the paper's)
            k = min(k, le - P.line_f[li, LF_L0])
        kappa[li] = k
    return damped


@jit
def _slack_penalty(j, P, pos, p0, p1, p2):
    """Phi = sum over the active lines at equilibrium point j of s^2 / 2, s = the stretch
    beyond L0 [m] with the point at p (local frame), its gradient and Hessian (upper
    triangle), and the largest stretch: (phi, g0, g1, g2, h00, h01, h02, h11, h12, h22,
    s_max).  ``pos`` (n_points, 3) holds every line end, the point's own row ignored."""
    topo = P.line_topo
    phi = g0 = g1 = g2 = 0.0
    h00 = h01 = h02 = h11 = h12 = h22 = 0.0
    s_max = -np.inf
    for li in range(topo.shape[0]):
        if topo[li, LT_ACTIVE] == 0:
            continue
        if topo[li, LT_EPA] == j:
            other = topo[li, LT_B]
        elif topo[li, LT_EPB] == j:
            other = topo[li, LT_A]
        else:
            continue
        d0 = p0 - pos[other, 0]
        d1 = p1 - pos[other, 1]
        d2 = p2 - pos[other, 2]
        d = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        s = d - P.line_f[li, LF_L0]
        s_max = max(s_max, s)
        if s <= 0.0 or d <= 0.0:
            continue
        u0, u1, u2 = d0 / d, d1 / d, d2 / d
        phi += 0.5 * s * s
        g0 += s * u0
        g1 += s * u1
        g2 += s * u2
        r = s / d  # (I - u u^T) s / d + u u^T
        c = 1.0 - r
        h00 += c * u0 * u0 + r
        h11 += c * u1 * u1 + r
        h22 += c * u2 * u2 + r
        h01 += c * u0 * u1
        h02 += c * u0 * u2
        h12 += c * u1 * u2
    return phi, g0, g1, g2, h00, h01, h02, h11, h12, h22, s_max


@jit
def slack_reachable(j, P, pos, p0, p1, p2):
    """True if equilibrium point j could sit where none of its lines is stretched by more
    than ``TAUT_STRETCH`` [m], the other ends held (``pos`` (n_points, 3), local frame):
    Newton with backtracking on the penalty of :func:`_slack_penalty` from (p0, p1, p2),
    whose minimum is 0 exactly where the balls of radius L0 about the other ends meet."""
    for _ in range(40):
        phi, g0, g1, g2, a00, a01, a02, a11, a12, a22, s_max = _slack_penalty(j, P, pos, p0, p1, p2)
        if s_max <= TAUT_STRETCH:
            return True
        lev = 1e-12 * (a00 + a11 + a22)
        a00 += lev
        a11 += lev
        a22 += lev
        # Newton step: solve A dp = -g (A symmetric 3x3, Cramer)
        c00 = a11 * a22 - a12 * a12
        c01 = a02 * a12 - a01 * a22
        c02 = a01 * a12 - a02 * a11
        det = a00 * c00 + a01 * c01 + a02 * c02
        if not (det > 0.0) or not np.isfinite(det):
            return False
        c11 = a00 * a22 - a02 * a02
        c12 = a01 * a02 - a00 * a12
        c22 = a00 * a11 - a01 * a01
        q0 = -(c00 * g0 + c01 * g1 + c02 * g2) / det
        q1 = -(c01 * g0 + c11 * g1 + c12 * g2) / det
        q2 = -(c02 * g0 + c12 * g1 + c22 * g2) / det
        alpha = 1.0
        moved = False
        for _ls in range(30):
            t0, t1, t2 = p0 + alpha * q0, p1 + alpha * q1, p2 + alpha * q2
            if _slack_penalty(j, P, pos, t0, t1, t2)[0] < phi:
                p0, p1, p2 = t0, t1, t2
                moved = True
                break
            alpha *= 0.5
        if not moved:
            return False  # at the penalty's minimum, some line still stretched
    return False


# An equilibrium point's lines are looked at for looseness only while each holds at most
# this many times the solve's force tolerance P.ep_f_tol (1e-4 N by default): a point
# that some line really loads is never loose, and the check costs nothing then.
LOOSE_TENSION = 100.0


@jit
def line_is_loose(li, P, lengths, tensions, pos):
    """True if line li's stretch is the equilibrium-point solve's choice, not a load path:
    li ends at an equilibrium point where some line is stretched (by more than
    ``TAUT_STRETCH``) but the point could sit where none is (:func:`slack_reachable`),
    each of its lines holding no more than the solve's tolerance (``LOOSE_TENSION``).
    ``lengths``, ``tensions`` (n_lines,) and ``pos`` (n_points, 3; local frame, the
    equilibrium points' solved positions in: ``RHSOut.points_rel_N``) of one evaluation.

    Where such a slack region exists, every equilibrium has zero tension (each line's
    energy is least when it is slack, so a point with a line in tension is not a minimum
    of the convex line energy) and any point of the region is one: the solve leaves the
    point at its warm start (extrapolated from the last steps) or at its force tolerance
    from it, which can lie just outside: a riser there read 1 nm 'taut' for 2-4 ms at
    zero tension (1e-10 N).  A loose line's taut/slack event and ``taut`` column read it
    as slack."""
    P, lengths, tensions, pos = borrowed((P, lengths, tensions, pos))
    topo = P.line_topo
    nl = topo.shape[0]
    for end in range(2):
        j = topo[li, LT_EPA + end]
        if j < 0:
            continue
        stretched = False
        for lk in range(nl):
            if topo[lk, LT_ACTIVE] == 0 or (topo[lk, LT_EPA] != j and topo[lk, LT_EPB] != j):
                continue
            if tensions[lk] > LOOSE_TENSION * P.ep_f_tol:
                return False  # a point that some line loads
            stretched = stretched or lengths[lk] - P.line_f[lk, LF_L0] > TAUT_STRETCH
        if not stretched:
            continue
        # the point's own row of pos: an end of li
        i = topo[li, LT_A] if end == 0 else topo[li, LT_B]
        if slack_reachable(j, P, pos, pos[i, 0], pos[i, 1], pos[i, 2]):
            return True
    return False


@jit
def rhs_work_size(P):
    """Length of the buffer :func:`rhs_into` works in (float64)."""
    nb = P.body_i.shape[0]
    nl = P.line_topo.shape[0]
    nc = P.conf_i.shape[0]
    npt = P.pt_i.shape[0]
    return (
        P.n_state + 9 * nc + 6 * P.n_ep + 5 * nl + 15 * npt + 15 * nb + 3 + 2 * ep_work_size(P.n_ep)
    )


@jit
def rhs(t, y, P, mem):
    """:func:`rhs_into` in a buffer of its own (the RHSOut's arrays hold it)."""
    return rhs_into(t, y, P, mem, np.empty(rhs_work_size(P)))


@jit
def rhs_into(t, y, P, mem, work):
    """Derivative of the state and diagnostics.

    Parameters
    ----------
    t : float
        Time [s].
    y : ndarray, shape (n_state,)
        State (layout: ``core.params``), SI.
    P : RHSParams
        Parameters of the phase.
    mem : Memory
        The last accepted step (read, never changed); its ``points`` (n_conf, MP_WIDTH)
        also hold what the kinematic damping rate needs (``core.params`` MP_*).
    work : ndarray, shape (rhs_work_size(P),)
        The buffer this evaluation works in (zeroed here): the returned RHSOut's arrays
        are views of it, valid while it is neither freed nor evaluated into again.  A
        compiled loop passes buffers it owns (``core._jit.borrowed`` views, no reference
        counting); :func:`rhs` allocates one.

    Damping rate of a line ending at an equilibrium point (``P.damping_rate``):
    backward difference ``(L - max(mem.lengths, L0)) / (t - mem.t)`` (the paper), or
    the kinematic rate ``u . (v_b - v_a)`` with each known end's velocity from the
    state and each equilibrium point's velocity ``c0 (p - p_hat)`` (BDF2 through
    the memory, see :func:`ep_prediction`), u held per solve (see the code).

    Returns
    -------
    RHSOut
    """
    # the caller holds y, P and mem for the whole call (core._jit.borrowed)
    y, P, mem = borrowed((y, P, mem))
    mem_t, mem_len, mem_p_N = mem.t, mem.lengths, mem.points
    nb = P.body_i.shape[0]
    nl = P.line_topo.shape[0]
    nc = P.conf_i.shape[0]
    npt = P.pt_i.shape[0]
    # one zeroed buffer for every array this call makes (views below): no allocation
    n_ep = P.n_ep
    for i in range(work.shape[0]):
        work[i] = 0.0
    # views of work that this call returns hold it (if it is owned); the others borrow it
    scratch = borrowed(work)
    y_dot = work[: P.n_state]
    w0 = P.n_state
    conf_local = shaped(work, w0, (nc, 3))
    conf_r_N = shaped(work, w0 + 3 * nc, (nc, 3))
    w0 += 9 * nc
    guess = shaped(scratch, w0, (n_ep, 3))
    w0 += 3 * n_ep
    tensions = work[w0 : w0 + nl]
    lengths = work[w0 + nl : w0 + 2 * nl]
    peaks = work[w0 + 2 * nl : w0 + 3 * nl]
    w0 += 3 * nl
    force_on_pt = shaped(scratch, w0, (npt, 3))
    pos = shaped(work, w0 + 3 * npt, (npt, 3))
    vel = shaped(scratch, w0 + 6 * npt, (npt, 3))
    # equilibrium points as base + offset (the solve's unknowns, core.confluence.ep_forces_into)
    pt_base = shaped(scratch, w0 + 9 * npt, (npt, 3))
    pt_off = shaped(scratch, w0 + 12 * npt, (npt, 3))
    w0 += 15 * npt
    dcms = shaped(scratch, w0, (nb, 3, 3))
    origin = scratch[w0 + 9 * nb : w0 + 9 * nb + 3]
    w0 += 9 * nb + 3
    specific_force = shaped(work, w0, (nb, 3))
    aero = shaped(work, w0 + 3 * nb, (nb, 3))
    w0 += 6 * nb
    # the kinematic rate's p_hat and base stretches of its two solves (zero until written)
    phat = shaped(scratch, w0, (n_ep, 3))
    ref_len_k = scratch[w0 + 3 * n_ep : w0 + 3 * n_ep + nl]
    kappa2 = scratch[w0 + 3 * n_ep + nl : w0 + 3 * n_ep + 2 * nl]
    w0 += 3 * n_ep + 2 * nl
    # the equilibrium-point solves' buffers: the first (and its retry), the second
    n_sw = ep_work_size(n_ep)
    ep_w1 = scratch[w0 : w0 + n_sw]
    ep_w2 = scratch[w0 + n_sw : w0 + 2 * n_sw]
    body_dcms_into(y, P.body_i, dcms)
    o0 = P.body_i[0, BI_OFFSET]
    for a in range(3):
        origin[a] = y[o0 + S_R + a]
    point_positions_into(y, P.pt_i, P.pt_r_B, P.body_i, P.conf_i, dcms, origin, pos, vel)

    # --- equilibrium points -------------------------------------------------
    ep_iter = 0
    ep_res = 0.0
    status = EP_CONVERGED
    dt_mem = t - mem_t
    inv_dt = 1.0 / dt_mem if dt_mem > 0.0 else 0.0
    lead = dt_mem if np.isfinite(dt_mem) else 0.0
    kinematic = P.damping_rate == DAMP_BDF2 and P.n_ep > 0
    ref_len = mem_len
    damped = False
    ep_base = guess  # the solve's unknowns: offsets from the warm start, or from p_hat
    if P.n_ep > 0:
        for c in range(nc):
            j = P.conf_i[c, 2]
            if j >= 0:
                for a in range(3):
                    guess[j, a] = mem_p_N[c, a] + lead * mem_p_N[c, 3 + a]
    if kinematic:
        inv_dt = ep_prediction(t, origin, mem_t, mem_p_N, P, phat)
        # rate c0 (L - u* . e), e = w_b - w_a: w = p_hat at an equilibrium point, x - v / c0
        # at a known end; with u* = u it is the exact u . (v_b - v_a) for v = c0 (p - p_hat)
        # at the points.  u* is held fixed in a solve (T then depends on L alone and the
        # solve keeps its convex energy): the direction at the warm start, then at the
        # first solution for a second solve.
        ref_len = ref_len_k
        damped = kinematic_ref_stretch(guess, pos, vel, phat, inv_dt, P, mem_len, ref_len)
        ep_base = phat
    if P.n_ep > 0:
        d_ep, ep_iter, ep_res, status = solve_ep_params(
            pos, ep_base, guess, P, ref_len, inv_dt, 0 if kinematic else 1, mem.peaks, ep_w1
        )
        if status != EP_CONVERGED and status != EP_ALL_SLACK and lead != 0.0:
            # once more from the last accepted point itself: after a short step whose point
            # moved fast (a jump between slack and taut) the extrapolation by its rate can
            # start Newton metres away, where a stiff line's damping ramp stalls it
            for c in range(nc):
                j = P.conf_i[c, 2]
                if j >= 0:
                    for a in range(3):
                        guess[j, a] = mem_p_N[c, a]
            if kinematic:
                damped = kinematic_ref_stretch(guess, pos, vel, phat, inv_dt, P, mem_len, ref_len)
            d_ep, it_b, ep_res, status = solve_ep_params(
                pos, ep_base, guess, P, ref_len, inv_dt, 0 if kinematic else 1, mem.peaks, ep_w1
            )
            ep_iter += it_b
        if kinematic and damped and status == EP_CONVERGED:
            # once more with the directions at the solution: the rate is then exact to
            # second order in the change of direction between the two solves
            # (if it fails, the first solution stands: an exact equilibrium of the rate with
            # the directions of the warm start; seen where the point's predicted velocity is
            # ~1e2 m/s after a kink and the directions turn by ~30 deg between the solves)
            for j in range(n_ep):
                for a in range(3):
                    guess[j, a] = ep_base[j, a] + d_ep[j, a]
            kinematic_ref_stretch(guess, pos, vel, phat, inv_dt, P, mem_len, kappa2)
            d2, it2, res2, status2 = solve_ep_params(
                pos, ep_base, guess, P, kappa2, inv_dt, 0, mem.peaks, ep_w2
            )
            ep_iter += it2
            if status2 == EP_CONVERGED:
                d_ep, ep_res, ref_len = d2, res2, kappa2
        for c in range(nc):
            j = P.conf_i[c, 2]
            if j >= 0:
                for a in range(3):
                    conf_local[c, a] = ep_base[j, a] + d_ep[j, a]
    for i in range(npt):
        pt_base[i] = pos[i]
        if P.pt_i[i, PI_KIND] != POINT_BODY:
            c = P.pt_i[i, PI_INDEX]
            if P.conf_i[c, CI_MODEL] == CONF_EQUILIBRIUM:
                pos[i] = conf_local[c]
                j = P.conf_i[c, 2]
                for a in range(3):
                    pt_base[i, a] = ep_base[j, a]
                    pt_off[i, a] = d_ep[j, a]
            else:
                conf_local[c] = pos[i]
    for c in range(nc):
        for a in range(3):
            conf_r_N[c, a] = origin[a] + conf_local[c, a]

    # --- line tensions ------------------------------------------------------
    for li in range(nl):
        ia = P.line_topo[li, LT_A]
        ib = P.line_topo[li, LT_B]
        at_ep = P.line_topo[li, LT_EPA] >= 0 or P.line_topo[li, LT_EPB] >= 0
        # an equilibrium point's line as in its solve: base vector e plus offsets g
        e0 = pt_base[ib, 0] - pt_base[ia, 0]
        e1 = pt_base[ib, 1] - pt_base[ia, 1]
        e2 = pt_base[ib, 2] - pt_base[ia, 2]
        g0 = pt_off[ib, 0] - pt_off[ia, 0]
        g1 = pt_off[ib, 1] - pt_off[ia, 1]
        g2 = pt_off[ib, 2] - pt_off[ia, 2]
        d0 = e0 + g0
        d1 = e1 + g1
        d2 = e2 + g2
        L = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if at_ep and L < 1e-12:
            L = 1e-12
        lengths[li] = L
        peaks[li] = max(mem.peaks[li], (L - P.line_f[li, LF_L0]) / P.line_f[li, LF_L0], 0.0)
        if P.line_topo[li, LT_ACTIVE] == 0 or L <= 0.0:
            continue
        u0, u1, u2 = d0 / L, d1 / L, d2 / L
        l0 = P.line_f[li, LF_L0]
        x = L - l0
        if at_ep:  # as in the solve: stretch and rate without cancellation
            dl, le = offset_stretch(e0, e1, e2, g0, g1, g2, L)
            x = dl + (le - l0)
            if kinematic:
                L_dot = (dl + ref_len[li]) * inv_dt
            else:  # paper: backward difference (from L0 if the line was slack)
                L_dot = (dl + (le - max(mem_len[li], l0))) * inv_dt
        else:
            L_dot = (
                u0 * (vel[ib, 0] - vel[ia, 0])
                + u1 * (vel[ib, 1] - vel[ia, 1])
                + u2 * (vel[ib, 2] - vel[ia, 2])
            )
        T, _, _ = line_tension(x, L_dot, li, P.line_f, P.damping_onset, mem.peaks)
        tensions[li] = T
        force_on_pt[ia, 0] += T * u0
        force_on_pt[ia, 1] += T * u1
        force_on_pt[ia, 2] += T * u2
        force_on_pt[ib, 0] -= T * u0
        force_on_pt[ib, 1] -= T * u1
        force_on_pt[ib, 2] -= T * u2

    # --- bodies --------------------------------------------------------------
    still_air = is_still_air(P)
    for i in range(nb):
        o = P.body_i[i, BI_OFFSET]
        m = P.body_f[i, BF_MASS]
        gx, gy, gz = gravity_xyz(
            y[o + S_R], y[o + S_R + 1], y[o + S_R + 2], P.mu, P.r_eq, P.j2, P.j3, P.j4
        )
        fx, fy, fz = m * gx, m * gy, m * gz
        dx = dy = dz = 0.0
        # aerodynamic moment about the CG, B [N m] (coefficient tables)
        amx = amy = amz = 0.0
        aero[i, AO_QBAR] = np.nan
        aero[i, AO_ALPHA_T] = np.nan
        aero[i, AO_MACH] = np.nan
        table = P.aero_i[i, AI_TABLE] > 0
        cds = P.body_f[i, BF_CDS]
        has_table = P.body_i[i, BI_CDT_LEN] > 0
        if table:
            st = table_aero_state(t, y, P, i, dcms[i], still_air)
            dx, dy, dz, amx, amy, amz = st[0], st[1], st[2], st[3], st[4], st[5]
            aero[i, AO_ALPHA_T], aero[i, AO_MACH], aero[i, AO_QBAR] = st[6], st[8], st[9]
        elif cds > 0.0 or (has_table and P.body_f[i, BF_SREF] > 0.0):
            dx, dy, dz, aero[i, AO_QBAR], aero[i, AO_MACH] = cd_drag(t, y, P, i, still_air)
        fx += dx
        fy += dy
        fz += dz
        for a in range(3):
            y_dot[o + S_R + a] = y[o + S_V + a]
        added = P.aero_f[i, AF_MODEL] != ADDED_NONE
        if added:
            # added mass: fluid impulse M_a u, u the CG's air-relative velocity in B
            ma = added_mass_state(t, y, P, i, dcms[i])
        if P.body_i[i, BI_DOF] == 6:
            D = dcms[i]
            if table:
                mx, my, mz = amx, amy, amz
            else:
                dB = _mtv(D, dx, dy, dz)
                cp0, cp1, cp2 = P.body_f[i, BF_CP], P.body_f[i, BF_CP + 1], P.body_f[i, BF_CP + 2]
                mx, my, mz = _cross(cp0, cp1, cp2, dB[0], dB[1], dB[2])
            if added:  # Munk moment (M_a u) x u (Kirchhoff)
                mx += ma[4] * ma[2] - ma[5] * ma[1]
                my += ma[5] * ma[0] - ma[3] * ma[2]
                mz += ma[3] * ma[1] - ma[4] * ma[0]
            for pi in range(npt):
                if P.pt_i[pi, PI_KIND] == POINT_BODY and P.pt_i[pi, PI_INDEX] == i:
                    f0, f1, f2 = force_on_pt[pi, 0], force_on_pt[pi, 1], force_on_pt[pi, 2]
                    fx += f0
                    fy += f1
                    fz += f2
                    fB = _mtv(D, f0, f1, f2)
                    rB = P.pt_r_B[pi]
                    c = _cross(rB[0], rB[1], rB[2], fB[0], fB[1], fB[2])
                    mx += c[0]
                    my += c[1]
                    mz += c[2]
            w0, w1, w2 = y[o + S_OMEGA], y[o + S_OMEGA + 1], y[o + S_OMEGA + 2]
            Iw = _mv(P.body_inertia[i, 0], w0, w1, w2)
            if added and (ma[12] != 0.0 or ma[13] != 0.0):  # apparent inertia
                wd = added_inertia_rate(
                    w0, w1, w2, mx, my, mz, Iw, P.body_inertia[i, 0], ma, D, P.omega_planet
                )
            else:
                gyro = _cross(w0, w1, w2, Iw[0], Iw[1], Iw[2])
                wd = _mv(P.body_inertia[i, 1], mx - gyro[0], my - gyro[1], mz - gyro[2])
            quat_dot_into(
                y[o + S_Q],
                y[o + S_Q + 1],
                y[o + S_Q + 2],
                y[o + S_Q + 3],
                w0,
                w1,
                w2,
                y_dot[o + S_Q : o + S_Q + 4],
            )
            y_dot[o + S_OMEGA] = wd[0]
            y_dot[o + S_OMEGA + 1] = wd[1]
            y_dot[o + S_OMEGA + 2] = wd[2]
        else:
            for pi in range(npt):
                if P.pt_i[pi, PI_KIND] == POINT_BODY and P.pt_i[pi, PI_INDEX] == i:
                    fx += force_on_pt[pi, 0]
                    fy += force_on_pt[pi, 1]
                    fz += force_on_pt[pi, 2]
        if added:
            a0, a1, a2 = added_mass_acceleration(m, fx, fy, fz, ma, dcms[i])
            y_dot[o + S_V] = a0
            y_dot[o + S_V + 1] = a1
            y_dot[o + S_V + 2] = a2
            # what an accelerometer reads: the acceleration less gravity
            specific_force[i, 0] = a0 - gx
            specific_force[i, 1] = a1 - gy
            specific_force[i, 2] = a2 - gz
        else:
            y_dot[o + S_V] = fx / m
            y_dot[o + S_V + 1] = fy / m
            y_dot[o + S_V + 2] = fz / m
            specific_force[i, 0] = (fx - m * gx) / m
            specific_force[i, 1] = (fy - m * gy) / m
            specific_force[i, 2] = (fz - m * gz) / m

    # --- point-mass confluences ---------------------------------------------
    for pi in range(npt):
        if P.pt_i[pi, PI_KIND] != POINT_BODY:
            c = P.pt_i[pi, PI_INDEX]
            if P.conf_i[c, CI_MODEL] != CONF_EQUILIBRIUM:
                o = P.conf_i[c, CI_OFFSET]
                m = P.conf_mass[c]
                gx, gy, gz = gravity_xyz(
                    y[o + S_R], y[o + S_R + 1], y[o + S_R + 2], P.mu, P.r_eq, P.j2, P.j3, P.j4
                )
                y_dot[o + S_R] = y[o + S_V]
                y_dot[o + S_R + 1] = y[o + S_V + 1]
                y_dot[o + S_R + 2] = y[o + S_V + 2]
                y_dot[o + S_V] = gx + force_on_pt[pi, 0] / m
                y_dot[o + S_V + 1] = gy + force_on_pt[pi, 1] / m
                y_dot[o + S_V + 2] = gz + force_on_pt[pi, 2] / m
    if status == EP_ALL_SLACK:
        status = EP_CONVERGED
    return RHSOut(
        y_dot,
        tensions,
        lengths,
        conf_r_N,
        conf_local,
        pos,
        specific_force,
        aero,
        ep_iter,
        ep_res,
        status,
        peaks,
    )


@jit_inline
def is_uniform_air(P):
    """True if the air is the same everywhere: a constant atmosphere (density, speed of
    sound) and no wind.  On a rotating planet it still turns with the planet."""
    return P.atm_kind == ATM_CONSTANT and P.wind_on == 0


@jit_inline
def is_still_air(P):
    """True if the air is also at rest in the inertial frame N: uniform air
    (:func:`is_uniform_air`) over a planet that does not rotate."""
    return is_uniform_air(P) and P.omega_planet == 0.0


@jit_inline
def cg_air_B(t, y, P, i, D):
    """Air-relative velocity (u, v, w) [m/s] of the CG of body i in its aerodynamic axes:
    in B, with u and v flipped for a body whose axis points aft (``AF_AXIS``).  D (3, 3)
    is its DCM B -> N."""
    o = P.body_i[i, BI_OFFSET]
    if P.wind_on:
        va_0, va_1, va_2, _alt = air_velocity(y[o : o + 3], y[o + 3 : o + 6], t, P)
    else:  # as air_velocity, without the altitude it finds for the wind
        w = P.omega_planet
        va_0 = y[o + 3] + w * y[o + 1]
        va_1 = y[o + 4] - w * y[o]
        va_2 = y[o + 5]
    vb = _mtv(D, va_0, va_1, va_2)
    s = P.aero_f[i, AF_AXIS]
    return s * vb[0], s * vb[1], vb[2]


@jit_inline
def total_angle(ua, va, wa):
    """Total angle of attack [rad] of the air-relative velocity (ua, va, wa) in the
    aerodynamic axes: the angle of the velocity from +x; nan in still air (no
    velocity, no direction: arctan2 of zeros said 0 or 180 deg by the sign of a zero)."""
    vc = np.sqrt(va * va + wa * wa)
    if vc == 0.0 and ua == 0.0:
        return np.nan
    return np.arctan2(vc, ua)


@jit_inline
def cg_flow_angles(t, y, P, i, D):
    """Flow at the CG of body i (without coefficient tables): (total angle of attack
    [rad], aerodynamic roll angle [rad], u, v, w [m/s] of :func:`cg_air_B`).  What its
    ``alpha_total`` column and the run's largest total angle of attack
    (``core.integrate._track_angles``) read."""
    ua, va, wa = cg_air_B(t, y, P, i, D)
    at = total_angle(ua, va, wa)
    return at, np.arctan2(va, wa) if at == at else np.nan, ua, va, wa


@jit_inline
def angle_from(D, u0, u1, u2):
    """Angle [rad] between the body +x axis (first column of its DCM D, B -> N) and the
    unit vector (u0, u1, u2) [N]: the swing angle with the local up."""
    c = D[0, 0] * u0 + D[1, 0] * u1 + D[2, 0] * u2
    return np.arccos(min(1.0, max(-1.0, c)))


# columns of body_aero_rows
AR_ALPHA_T, AR_ROLL, AR_ALPHA, AR_BETA, AR_SWING = 0, 1, 2, 3, 4
AR_FORCE, AR_MOMENT, AR_MA_AX, AR_MA_LAT = 5, 8, 11, 12
AR_MACH_REF = 13  # Mach at the moment reference point (coefficient tables' Mach)
AR_IA = 14  # lateral apparent moment of inertia [kg m^2]
AR_WIDTH = 15


@jit
def body_aero_rows(Y, t, P, lat, lon, whole):
    """Aerodynamic diagnostics of every body at output rows.

    Parameters
    ----------
    Y : (n, >= n_body_state) body states of the rows (layout of ``P``; bodies first)
    t : (n,) times [s]
    lat, lon : (n_bodies, n) geodetic latitude and longitude of each body's CG at the
        rows [rad] (``core.planet.geodetic_rows``: the caller has them for its columns)
    whole : (n,) bool: the rows to compute whole; at the others only the total angle
        of attack, the swing angle and the coefficient tables' Mach number (what a run
        reads at every row, ``executive.columns.Piece``), the rest 0.  A row's values do
        not depend on the other rows.

    Returns
    -------
    out : (n, n_bodies, AR_WIDTH): total angle of attack [rad], aerodynamic roll angle
        [rad], angle of attack atan2(w, u) and sideslip asin(v / V) [rad] (aero frame A;
        at the moment reference point with coefficient tables, else at the CG), swing
        angle of +x_B from the local up [rad] (6DOF), aerodynamic force (3) [N, B]
        and moment about the CG (3) [N m, B] (N axes for 3DOF bodies), added mass
        axial and lateral [kg], Mach number the coefficient tables see (at the moment
        reference point; 0 without tables), lateral apparent inertia [kg m^2]
    """
    Y, t, P, lat, lon, whole = borrowed((Y, t, P, lat, lon, whole))  # no counting per row
    n = Y.shape[0]
    nb = P.body_i.shape[0]
    out = np.zeros((n, nb, AR_WIDTH))
    y = np.zeros(P.n_state)
    dcms = np.zeros((nb, 3, 3))
    nbs = min(Y.shape[1], P.n_state)
    still_air = is_still_air(P)
    for k in range(n):
        y[:nbs] = Y[k, :nbs]
        dcms[:] = 0.0
        body_dcms_into(y, P.body_i, dcms)
        tk = t[k]
        for i in range(nb):
            D = dcms[i]
            six = P.body_i[i, BI_DOF] == 6
            row = out[k, i]
            if not whole[k] and not six and P.aero_i[i, AI_TABLE] == 0:
                continue  # nothing read at every row (a 3DOF body's angle is 0)
            if P.aero_i[i, AI_TABLE] > 0:
                st = table_aero_state(tk, y, P, i, D, still_air)
                fB = _mtv(D, st[0], st[1], st[2])
                m0, m1, m2 = st[3], st[4], st[5]
                # flow angles from the reference point's velocity: recover V_A from alpha_t, phi
                at, ph = st[6], st[7]
                row[AR_MACH_REF] = st[8]
                ua, va, wa = np.cos(at), np.sin(at) * np.sin(ph), np.sin(at) * np.cos(ph)
            else:
                f0 = f1 = f2 = 0.0
                if whole[k] and (
                    P.body_f[i, BF_CDS] > 0.0
                    or (P.body_i[i, BI_CDT_LEN] > 0 and P.body_f[i, BF_SREF] > 0.0)
                ):
                    f0, f1, f2, _q, _m = cd_drag(tk, y, P, i, still_air)
                fB = _mtv(D, f0, f1, f2)
                cp0, cp1, cp2 = P.body_f[i, BF_CP], P.body_f[i, BF_CP + 1], P.body_f[i, BF_CP + 2]
                m0, m1, m2 = _cross(cp0, cp1, cp2, fB[0], fB[1], fB[2])
                if not six:
                    m0 = m1 = m2 = 0.0
                at, ph, ua, va, wa = cg_flow_angles(tk, y, P, i, D)
            sp = np.sqrt(ua * ua + va * va + wa * wa)
            if six:
                row[AR_ALPHA_T] = at
                row[AR_ROLL] = ph
                if sp > 0.0:
                    row[AR_ALPHA] = np.arctan2(wa, ua)
                    row[AR_BETA] = np.arcsin(min(1.0, max(-1.0, va / sp)))
                else:  # still air or undefined angles (nan): no flow direction
                    row[AR_ALPHA] = row[AR_BETA] = np.nan
                up0, up1, up2 = up_N(lat[i, k], lon[i, k], tk, P.omega_planet)
                row[AR_SWING] = angle_from(D, up0, up1, up2)
            for a in range(3):
                row[AR_FORCE + a] = fB[a]
            row[AR_MOMENT], row[AR_MOMENT + 1], row[AR_MOMENT + 2] = m0, m1, m2
            if whole[k] and P.aero_f[i, AF_MODEL] != ADDED_NONE:
                ma = added_mass_state_call(tk, y, P, i, D)
                row[AR_MA_AX] = ma[6]
                row[AR_MA_LAT] = ma[7]
                row[AR_IA] = ma[12]
    return out
