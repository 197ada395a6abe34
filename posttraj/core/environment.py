"""Atmosphere density and wind, evaluated from flat parameters."""

from __future__ import annotations

import numpy as np

from posttraj.core._jit import jit
from posttraj.core.params import ATM_CONSTANT, ATM_EXPONENTIAL, ATM_TABLE


@jit
def density(alt, P):
    """Atmospheric density [kg/m^3] at geodetic altitude ``alt`` [m].

    Constant; exponential rho0 exp(-(h - h_ref)/H); or a table interpolated
    linearly in log(density) (exact for an isothermal layer), ends held.
    """
    if P.atm_kind == ATM_CONSTANT:
        rho = P.atm_rho0
    elif P.atm_kind == ATM_EXPONENTIAL:
        rho = P.atm_rho0 * np.exp(-(alt - P.atm_ref_alt) / P.atm_scale_height)
    else:
        rho = np.exp(np.interp(alt, P.atm_table[:, 0], P.atm_table[:, 1]))
    return rho * P.atm_scale


@jit
def speed_of_sound(alt, P):
    """Speed of sound [m/s] at geodetic altitude ``alt`` [m]: the table's column
    (linear in altitude) or the model's constant; nan if the atmosphere gives none."""
    if P.atm_kind == ATM_TABLE:
        return np.interp(alt, P.atm_table[:, 0], P.atm_table[:, 2])
    return P.atm_sound


@jit
def drag_coefficient(mach, P, body):
    """CD of ``body`` at ``mach`` from its table (linear, ends held)."""
    s = P.body_i[body, 2]
    n = P.body_i[body, 3]
    return np.interp(mach, P.cd_table[s : s + n, 0], P.cd_table[s : s + n, 1])


@jit
def wind_enu(alt, t, P):
    """Wind (3,) [m/s] in local east, north, up: table vs altitude plus a 1-cosine gust."""
    out = np.empty(3)
    for i in range(3):
        out[i] = np.interp(alt, P.wind_table[:, 0], P.wind_table[:, 1 + i]) * P.wind_scale
    if P.gust_duration > 0.0:
        tau = t - P.gust_t0
        if 0.0 <= tau <= P.gust_duration:
            shape = 0.5 * (1.0 - np.cos(2.0 * np.pi * tau / P.gust_duration))
            out[0] += shape * P.gust_e
            out[1] += shape * P.gust_n
            out[2] += shape * P.gust_u
    return out
