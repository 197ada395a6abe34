"""Atmosphere density and wind, evaluated from flat parameters.

Built-in standard atmospheres (formulas, not tables):

* ``us1976``: U.S. Standard Atmosphere 1976 (NOAA-S/T 76-1562, NASA-TM-X-74335),
  0-86 km: seven layers linear in geopotential altitude H = r0 h / (r0 + h),
  hydrostatic pressure, ideal gas of constant molar mass M0 below 86 km.
* ``mars_grc``: NASA Glenn Research Center "Mars Atmosphere Model - Metric Units"
  (a curve fit to Mars Global Surveyor data, April 1996).

Outside its valid altitude range a model holds its end values, as a table does
(the run's range check reports leaving it).
"""

from __future__ import annotations

import numpy as np

from posttraj.core._jit import jit, jit_inline
from posttraj.core.params import ATM_CONSTANT, ATM_EXPONENTIAL, ATM_MARS_GRC, ATM_US1976

# ---- U.S. Standard Atmosphere 1976 (NOAA-S/T 76-1562, Sec. 1.2-1.3, Tables 3-4) --------
US1976_R0 = 6356766.0  # m, effective Earth radius for geopotential altitude (Eq. 18)
US1976_G0 = 9.80665  # m/s^2, sea-level gravity (geopotential metre definition)
US1976_RSTAR = 8.31432e3  # J/(kmol K), gas constant as adopted by the 1976 standard
US1976_M0 = 28.9644  # kg/kmol, sea-level mean molar mass (constant below 86 km)
US1976_GAMMA = 1.4  # ratio of specific heats (Eq. 50)
US1976_ALT_MIN = -5000.0  # m geometric, lowest altitude of the standard's tables
US1976_ALT_MAX = 86000.0  # m geometric, top of the constant-molar-mass region
# layer bases: geopotential altitude H_b [m'], molecular-scale temperature gradient L_b [K/m']
_US_H = np.array([0.0, 11000.0, 20000.0, 32000.0, 47000.0, 51000.0, 71000.0, 84852.0])
_US_L = np.array([-0.0065, 0.0, 0.001, 0.0028, 0.0, -0.0028, -0.002, 0.0])


def _us1976_bases():
    """Base temperature [K] and pressure [Pa] of each layer, by Eqs. (23), (33a), (33b)
    from T = 288.15 K, p = 101325 Pa at H = 0 (the standard's Table 4 values follow)."""
    t_b = np.empty(8)
    p_b = np.empty(8)
    t_b[0], p_b[0] = 288.15, 101325.0
    g_mr = US1976_G0 * US1976_M0 / US1976_RSTAR  # K/m'
    for i in range(7):
        dh = _US_H[i + 1] - _US_H[i]
        t_b[i + 1] = t_b[i] + _US_L[i] * dh
        if _US_L[i] == 0.0:
            p_b[i + 1] = p_b[i] * np.exp(-g_mr * dh / t_b[i])
        else:
            p_b[i + 1] = p_b[i] * (t_b[i] / t_b[i + 1]) ** (g_mr / _US_L[i])
    return t_b, p_b


_US_T, _US_P = _us1976_bases()
US1976_LAYERS = np.ascontiguousarray(np.column_stack([_US_H, _US_L, _US_T, _US_P]))

# ---- NASA Glenn Mars model (grc.nasa.gov/www/k-12/airplane/atmosmrm.html) -------------
MARS_GRC_ALT_MIN = -8000.0  # m: below the deepest terrain (Hellas, about -7.2 km)
MARS_GRC_ALT_MAX = 40000.0  # m: see docs/PHYSICS.md (the fit's T reaches 0 K at 112 km)
MARS_GRC_GAS = 192.1  # J/(kg K) in the model's rho = p / (0.1921 T) with p in kPa
MARS_GRC_GAMMA = 1.29  # CO2, for the speed of sound (not part of the GRC page)


@jit
def us1976(alt):
    """U.S. Standard Atmosphere 1976 at geometric altitude ``alt`` [m].

    Returns (temperature [K], pressure [Pa], density [kg/m^3], speed of sound [m/s]).
    The temperature is the molecular-scale temperature T_M, equal to the kinetic
    temperature below 80 km and above it by at most 0.042 % (M/M0 = 0.999579 at
    86 km); density and speed of sound depend on T_M only, so they are exact.
    ``alt`` is held inside [US1976_ALT_MIN, US1976_ALT_MAX].
    """
    h = min(max(alt, US1976_ALT_MIN), US1976_ALT_MAX)
    H = US1976_R0 * h / (US1976_R0 + h)  # Eq. (18), geopotential altitude [m']
    i = 0
    while i < 6 and H >= US1976_LAYERS[i + 1, 0]:
        i += 1
    h_b = US1976_LAYERS[i, 0]
    lapse = US1976_LAYERS[i, 1]
    t_b = US1976_LAYERS[i, 2]
    p_b = US1976_LAYERS[i, 3]
    g_mr = US1976_G0 * US1976_M0 / US1976_RSTAR
    temp = t_b + lapse * (H - h_b)  # Eq. (23)
    if lapse == 0.0:
        pres = p_b * np.exp(-g_mr * (H - h_b) / t_b)  # Eq. (33b)
    else:
        pres = p_b * (t_b / temp) ** (g_mr / lapse)  # Eq. (33a)
    rho = pres * US1976_M0 / (US1976_RSTAR * temp)  # Eq. (42)
    sound = np.sqrt(US1976_GAMMA * US1976_RSTAR * temp / US1976_M0)  # Eq. (50)
    return temp, pres, rho, sound


@jit
def mars_grc(alt):
    """NASA Glenn Mars model at altitude ``alt`` [m] above the reference surface.

    T[C] = -31 - 0.000998 h (h < 7000 m), -23.4 - 0.00222 h (h >= 7000 m);
    p[kPa] = 0.699 exp(-0.00009 h); rho = p / (0.1921 (T + 273.1)).
    Returns (temperature [K], pressure [Pa], density [kg/m^3], speed of sound
    sqrt(1.29 * 192.1 * T) [m/s]); ``alt`` is held inside the valid range.
    """
    h = min(max(alt, MARS_GRC_ALT_MIN), MARS_GRC_ALT_MAX)
    if h < 7000.0:
        temp_c = -31.0 - 0.000998 * h
    else:
        temp_c = -23.4 - 0.00222 * h
    p_kpa = 0.699 * np.exp(-0.00009 * h)
    temp = temp_c + 273.1
    rho = p_kpa / (0.1921 * temp)
    sound = np.sqrt(MARS_GRC_GAMMA * MARS_GRC_GAS * temp)
    return temp, 1000.0 * p_kpa, rho, sound


@jit_inline
def density(alt, P):
    """Atmospheric density [kg/m^3] at geodetic altitude ``alt`` [m].

    Constant; exponential rho0 exp(-(h - h_ref)/H); a table interpolated
    linearly in log(density) (exact for an isothermal layer), ends held; or a
    built-in standard atmosphere (its formula, ends held).
    """
    if P.atm_kind == ATM_CONSTANT:
        rho = P.atm_rho0
    elif P.atm_kind == ATM_EXPONENTIAL:
        rho = P.atm_rho0 * np.exp(-(alt - P.atm_ref_alt) / P.atm_scale_height)
    elif P.atm_kind == ATM_US1976:
        rho = us1976(alt)[2]
    elif P.atm_kind == ATM_MARS_GRC:
        rho = mars_grc(alt)[2]
    else:
        rho = np.exp(np.interp(alt, P.atm_table[:, 0], P.atm_table[:, 1]))
    return rho * P.atm_scale


@jit_inline
def speed_of_sound(alt, P):
    """Speed of sound [m/s] at geodetic altitude ``alt`` [m]: the table's column
    (linear in altitude), the standard model's, or the model's constant; nan if the
    atmosphere gives none."""
    if P.atm_kind == ATM_US1976:
        return us1976(alt)[3]
    if P.atm_kind == ATM_MARS_GRC:
        return mars_grc(alt)[3]
    if P.atm_kind == ATM_CONSTANT or P.atm_kind == ATM_EXPONENTIAL:
        return P.atm_sound
    return np.interp(alt, P.atm_table[:, 0], P.atm_table[:, 2])


@jit_inline
def drag_coefficient(mach, P, body):
    """CD of ``body`` at ``mach`` from its table (linear, ends held)."""
    s = P.body_i[body, 2]
    n = P.body_i[body, 3]
    return np.interp(mach, P.cd_table[s : s + n, 0], P.cd_table[s : s + n, 1])


@jit_inline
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


@jit
def wind_rate_enu(alt, alt_dot, t, P):
    """Rate of the wind (3,) [m/s^2] in local east, north, up seen along a path whose
    altitude changes at ``alt_dot`` [m/s]: the table's slope (a central difference over
    +-1 m, as :func:`posttraj.core.aero.density_rate`) times ``alt_dot`` plus the 1-cosine
    gust's time derivative.  The local axes' own turn is not in it (the caller's)."""
    out = np.zeros(3)
    if alt_dot != 0.0:
        for i in range(3):
            hi = np.interp(alt + 1.0, P.wind_table[:, 0], P.wind_table[:, 1 + i])
            lo = np.interp(alt - 1.0, P.wind_table[:, 0], P.wind_table[:, 1 + i])
            out[i] = (hi - lo) * 0.5 * alt_dot * P.wind_scale
    if P.gust_duration > 0.0:
        tau = t - P.gust_t0
        if 0.0 <= tau <= P.gust_duration:
            w = 2.0 * np.pi / P.gust_duration
            rate = 0.5 * w * np.sin(w * tau)
            out[0] += rate * P.gust_e
            out[1] += rate * P.gust_n
            out[2] += rate * P.gust_u
    return out
