"""Aerodynamic coefficient tables, damping derivatives and canopy added mass.

Conventions (docs/PHYSICS.md, "Aerodynamics beyond CD"):

* Aero frame A: ``x_A = s x_B``, ``y_A = s y_B``, ``z_A = z_B`` with ``s = aero_axis``
  (+1: the body flies along +x_B at zero angle of attack, an entry capsule; -1: along
  -x_B, a canopy whose +x_B points from the payload to the apex).  A is B turned 180
  deg about z when s = -1, a proper rotation, so forces, moments and rates map alike.
* Axisymmetric body (Zipfel, *Modeling and Simulation of Aerospace Vehicle Dynamics*,
  2nd ed., Sec. 9.2; Nielsen, *Missile Aerodynamics*, Ch. 1): with V_A = (u, v, w) the
  air-relative velocity of the moment reference point in A, the total angle of attack
  is alpha_t = atan2(sqrt(v^2 + w^2), u) in [0, pi] and the aerodynamic roll angle
  phi_a = atan2(v, w).  Forces in A::

      F_A = q S (-CA, -CN v / Vc, -CN w / Vc),    Vc = sqrt(v^2 + w^2)

  (CN > 0 pushes against the cross flow), and the pitching moment about the
  reference point acts in the plane of alpha_t, positive nose-up (increasing
  alpha_t)::

      M_A = q S Lref [Cm (0, w / Vc, -v / Vc) + Lref / (2 V) (Clp p, Cmq q, Cmq r)]

  with (p, q, r) the body rates relative to the air in A; Cmq < 0 and Clp < 0 damp.
* Added mass (Lamb, *Hydrodynamics*, 6th ed., Secs. 92, 108, 117-124; Kirchhoff's
  equations): a diagonal tensor M_a = diag(m_ax, m_lat, m_lat) in B at the body's CG;
  the fluid impulse M_a u (u the air-relative velocity of the CG in B) adds to the
  body's momentum, so  d(m v + M_a u)/dt = F  and the moment gains  (M_a u) x u
  (Munk).  From geometry  m = k rho (pi/6) D^3  with D the inflated diameter; the
  default k_ax = 2/pi is the potential-flow disk broadside (m = rho D^3 / 3, Lamb
  Sec. 108), k_lat = 1/2 the sphere (Lamb Sec. 92).
"""

from __future__ import annotations

import numpy as np

from posttraj.core._jit import jit, jit_inline
from posttraj.core.canopy import canopy_fill_fraction
from posttraj.core.environment import density
from posttraj.core.params import (
    ADDED_GIVEN,
    ADDED_NONE,
    AF_AXIS,
    AF_CLP,
    AF_CMQ,
    AF_DIAM,
    AF_IA,
    AF_K_AX,
    AF_K_IA,
    AF_K_LAT,
    AF_LREF,
    AF_MA_AX,
    AF_MA_LAT,
    AF_MODEL,
    AI_GRID,
    AI_NA,
    AI_NM,
    AI_TAB,
    BF_FILL_FRAC0,
    BF_FILL_T0,
    BF_FILL_TIME,
)

DEFAULT_K_AXIAL = 2.0 / np.pi  # disk broadside, potential flow (Lamb Sec. 108): rho D^3 / 3
DEFAULT_K_LATERAL = 0.5  # sphere (Lamb Sec. 92): rho V / 2


@jit_inline
def fill_area_fraction(P, i, t):
    """Drag-area fraction of body ``i`` at ``t`` and its rate [1/s] (linear fill).

    ``frac0 + (1 - frac0) * clip((t - t0) / fill_time, 0, 1)``; 1 and 0 without a fill.
    The one place the fill law lives: drag area and added mass follow it.
    """
    fill_time = P.body_f[i, BF_FILL_TIME]
    if fill_time > 0.0:
        tau = (t - P.body_f[i, BF_FILL_T0]) / fill_time
        frac = min(1.0, max(0.0, tau))
        frac0 = P.body_f[i, BF_FILL_FRAC0]
        # the rate jumps to 0 at the fill's end: it is kept up to the end (a step ending
        # there needs the left limit; the executive restarts there without the fill)
        rate = (1.0 - frac0) / fill_time if 0.0 <= tau <= 1.0 + 1e-12 else 0.0
        return frac0 + (1.0 - frac0) * frac, rate
    return 1.0, 0.0


@jit_inline
def size_fraction(P, i, t):
    """Inflated fraction of body ``i``'s full drag area at ``t`` [-] and its rate [1/s]:
    the phase fill (:func:`fill_area_fraction`) times the canopy stages' fraction
    (``core.canopy.canopy_fill_fraction``: CdS(t) / CdS_full, reefed stages and their
    inflations included; a deck gives a body one or the other).  What follows the
    inflated size (added mass, a coefficient table's reference area) reads this."""
    af, af_dot = fill_area_fraction(P, i, t)
    cf, cf_dot = canopy_fill_fraction(t, P, i)
    return af * cf, af_dot * cf + af * cf_dot


@jit
def canopy_added_mass(k_ax, k_lat, rho, rho_dot, diameter, diameter_dot):
    """Added mass of a canopy of inflated diameter ``diameter`` [m] in air of density
    ``rho`` [kg/m^3]: (m_ax, m_lat) [kg] and their rates [kg/s].

    m = k rho (pi/6) D^3 (k: k_ax axial, k_lat lateral);
    dm/dt = k (pi/6) (rho_dot D^3 + 3 rho D^2 D_dot).
    """
    vol = np.pi / 6.0 * diameter**3
    vol_dot = np.pi / 2.0 * diameter * diameter * diameter_dot
    m_dot = rho_dot * vol + rho * vol_dot
    return k_ax * rho * vol, k_lat * rho * vol, k_ax * m_dot, k_lat * m_dot


@jit
def density_rate(alt, alt_dot, P):
    """d(rho)/dt [kg/m^3/s] = d(rho)/dh * h_dot, by a central difference over +-1 m
    (any atmosphere model; relative error ~ (1 m / H)^2 / 6 for scale height H)."""
    if alt_dot == 0.0:
        return 0.0
    return (density(alt + 1.0, P) - density(alt - 1.0, P)) * 0.5 * alt_dot


@jit
def body_added_mass(P, i, t, rho, rho_dot):
    """Added mass of body ``i``: (m_ax, m_lat, m_ax_dot, m_lat_dot) [kg, kg/s].

    Given masses are the fully inflated values; both models follow the inflated size
    (:func:`size_fraction`: a phase fill or the canopy's stages), the inflated diameter
    scaling as sqrt(area fraction) (volume as its 3/2 power).
    """
    model = P.aero_f[i, AF_MODEL]
    if model == ADDED_NONE:
        return 0.0, 0.0, 0.0, 0.0
    af, af_dot = size_fraction(P, i, t)
    if model == ADDED_GIVEN:
        s = af * np.sqrt(af)
        s_dot = 1.5 * np.sqrt(af) * af_dot
        m_ax = P.aero_f[i, AF_MA_AX]
        m_lat = P.aero_f[i, AF_MA_LAT]
        return m_ax * s, m_lat * s, m_ax * s_dot, m_lat * s_dot
    d_full = P.aero_f[i, AF_DIAM]
    root = np.sqrt(af)
    d_dot = d_full * 0.5 * af_dot / root if root > 0.0 else 0.0
    return canopy_added_mass(
        P.aero_f[i, AF_K_AX], P.aero_f[i, AF_K_LAT], rho, rho_dot, d_full * root, d_dot
    )


@jit
def body_added_inertia(P, i, t, rho, rho_dot):
    """Lateral apparent moment of inertia of body ``i`` about y_B and z_B at the CG
    [kg m^2] and its rate [kg m^2/s] (0 without one; the roll axis has none).

    Given: the fully inflated value times (area fraction)^(5/2); from geometry:
    ``k rho D^5`` with D = D_full sqrt(area fraction) (the disk about a diameter,
    (16/45) rho a^5 = rho D^5 / 90, Lamb Sec. 108), dI/dt = k (rho_dot D^5 + 5 rho D^4 D_dot).
    """
    model = P.aero_f[i, AF_MODEL]
    if model == ADDED_NONE:
        return 0.0, 0.0
    af, af_dot = size_fraction(P, i, t)
    root = np.sqrt(af)
    if model == ADDED_GIVEN:
        i_full = P.aero_f[i, AF_IA]
        return i_full * af * af * root, i_full * 2.5 * af * root * af_dot
    k = P.aero_f[i, AF_K_IA]
    d = P.aero_f[i, AF_DIAM] * root
    d_dot = P.aero_f[i, AF_DIAM] * 0.5 * af_dot / root if root > 0.0 else 0.0
    d4 = d * d * d * d
    return k * rho * d4 * d, k * (rho_dot * d4 * d + 5.0 * rho * d4 * d_dot)


@jit
def _bracket(grid, g0, n, x):
    """(index j, weight w) with x ~ grid[j] (1 - w) + grid[j + 1] w, ends held."""
    if n == 1 or x <= grid[g0]:
        return 0, 0.0
    if x >= grid[g0 + n - 1]:
        return n - 2, 1.0
    j = 0
    while grid[g0 + j + 1] < x:
        j += 1
    return j, (x - grid[g0 + j]) / (grid[g0 + j + 1] - grid[g0 + j])


@jit
def aero_coefficients(P, i, alpha_t, mach):
    """(CA, CN, Cm) of body ``i`` at total angle of attack [rad] and Mach: bilinear in
    (alpha_t, Mach) on its grid (linear for a 1-D table), end values held."""
    g0 = P.aero_i[i, AI_GRID]
    na = P.aero_i[i, AI_NA]
    nm = P.aero_i[i, AI_NM]
    t0 = P.aero_i[i, AI_TAB]
    ja, wa = _bracket(P.aero_grid, g0, na, alpha_t)
    jm, wm = 0, 0.0
    if nm > 1:
        jm, wm = _bracket(P.aero_grid, g0 + na, nm, mach)
    ja1 = min(ja + 1, na - 1)
    jm1 = min(jm + 1, nm - 1)
    tab = P.aero_tab
    r00 = t0 + ja * nm + jm
    r01 = t0 + ja * nm + jm1
    r10 = t0 + ja1 * nm + jm
    r11 = t0 + ja1 * nm + jm1
    out = np.empty(3)
    for c in range(3):
        lo = tab[r00, c] * (1.0 - wm) + tab[r01, c] * wm
        hi = tab[r10, c] * (1.0 - wm) + tab[r11, c] * wm
        out[c] = lo * (1.0 - wa) + hi * wa
    return out[0], out[1], out[2]


@jit
def table_aero(P, i, va_B, w_air_B, rho, sound, area):
    """Aerodynamic force and moment of body ``i`` from its coefficient tables.

    Parameters
    ----------
    va_B : (3,) air-relative velocity of the moment reference point, B [m/s]
    w_air_B : (3,) body rates relative to the air, B [rad/s]
    rho : density [kg/m^3];  sound : speed of sound [m/s] (nan: Mach unused)
    area : reference area times the fill fraction [m^2]

    Returns
    -------
    out : (10,) force F_B (3) [N] and moment about the reference point M_B (3) [N m],
        both B; total angle of attack [rad], aerodynamic roll angle [rad], Mach,
        dynamic pressure [Pa]
    """
    out = np.zeros(10)
    s = P.aero_f[i, AF_AXIS]
    u, v, w = s * va_B[0], s * va_B[1], va_B[2]
    vc = np.sqrt(v * v + w * w)
    speed = np.sqrt(u * u + vc * vc)
    qbar = 0.5 * rho * speed * speed
    mach = speed / sound
    if speed == 0.0:  # no flow, no direction: the angles are undefined (nan), no load
        out[6], out[7], out[8], out[9] = np.nan, np.nan, mach, qbar
        return out
    alpha_t = np.arctan2(vc, u)
    phi = np.arctan2(v, w)
    out[6], out[7], out[8], out[9] = alpha_t, phi, mach, qbar
    ca, cn, cm = aero_coefficients(P, i, alpha_t, mach)
    qs = qbar * area
    lref = P.aero_f[i, AF_LREF]
    ey, ez = (v / vc, w / vc) if vc > 0.0 else (0.0, 0.0)
    fx, fy, fz = -qs * ca, -qs * cn * ey, -qs * cn * ez
    rate = lref / (2.0 * speed)
    p_a, q_a, r_a = s * w_air_B[0], s * w_air_B[1], w_air_B[2]
    qsl = qs * lref
    mx = qsl * P.aero_f[i, AF_CLP] * rate * p_a
    my = qsl * (cm * ez + P.aero_f[i, AF_CMQ] * rate * q_a)
    mz = qsl * (-cm * ey + P.aero_f[i, AF_CMQ] * rate * r_a)
    out[0], out[1], out[2] = s * fx, s * fy, fz
    out[3], out[4], out[5] = s * mx, s * my, mz
    return out
