"""Planet: zonal gravity, geodetic coordinates and the local level frame.

Frames: N inertial; P planet-fixed, equal to N at t = 0 and rotating about +z at
``omega`` [rad/s].  Zonal gravity is symmetric about z, so it is evaluated in N.

References
----------
Vallado, *Fundamentals of Astrodynamics and Applications*, 4th ed., Sec. 8.6
(zonal potential) and Alg. 12 (geodetic latitude, iterated form).
"""

from __future__ import annotations

import numpy as np

from posttraj.core._jit import jit


@jit
def gravity_N(r_N, mu, r_eq, j2, j3, j4):
    """Gravitational acceleration (3,) [m/s^2] at r_N (3,) [m], N frame.

    U = mu/r [1 - sum_n J_n (R/r)^n P_n(sin(phi))], a = grad U, n = 2..4.
    """
    gx, gy, gz = gravity_xyz(r_N[0], r_N[1], r_N[2], mu, r_eq, j2, j3, j4)
    out = np.empty(3)
    out[0], out[1], out[2] = gx, gy, gz
    return out


@jit
def gravity_xyz(x, y, z, mu, r_eq, j2, j3, j4):
    """``gravity_N`` on scalars: returns the tuple (gx, gy, gz) [m/s^2] (no allocation)."""
    r2 = x * x + y * y + z * z
    r = np.sqrt(r2)
    s = z / r
    rr = r_eq / r
    # Legendre polynomials and derivatives in s = sin(geocentric latitude)
    p2 = 0.5 * (3.0 * s * s - 1.0)
    p3 = 0.5 * (5.0 * s**3 - 3.0 * s)
    p4 = (35.0 * s**4 - 30.0 * s * s + 3.0) / 8.0
    dp2 = 3.0 * s
    dp3 = 0.5 * (15.0 * s * s - 3.0)
    dp4 = (140.0 * s**3 - 60.0 * s) / 8.0
    sum_r = 3.0 * j2 * rr**2 * p2 + 4.0 * j3 * rr**3 * p3 + 5.0 * j4 * rr**4 * p4
    sum_s = j2 * rr**2 * dp2 + j3 * rr**3 * dp3 + j4 * rr**4 * dp4
    du_dr = -mu / r2 * (1.0 - sum_r)  # dU/dr at fixed s
    du_ds = -mu / r * sum_s  # dU/ds at fixed r
    # a = dU/dr rhat + dU/ds grad(s),  grad(s) = (zhat - s rhat) / r
    gx = du_dr * x / r + du_ds * (-s * x / r) / r
    gy = du_dr * y / r + du_ds * (-s * y / r) / r
    gz = du_dr * z / r + du_ds * (1.0 - s * z / r) / r
    return gx, gy, gz


@jit
def gravity_potential(r_N, mu, r_eq, j2, j3, j4):
    """Gravitational potential U [m^2/s^2] (positive, U -> 0 at infinity)."""
    r = np.sqrt(r_N[0] ** 2 + r_N[1] ** 2 + r_N[2] ** 2)
    s = r_N[2] / r
    rr = r_eq / r
    p2 = 0.5 * (3.0 * s * s - 1.0)
    p3 = 0.5 * (5.0 * s**3 - 3.0 * s)
    p4 = (35.0 * s**4 - 30.0 * s * s + 3.0) / 8.0
    return mu / r * (1.0 - j2 * rr**2 * p2 - j3 * rr**3 * p3 - j4 * rr**4 * p4)


@jit
def rotate_N_to_P(v_N, omega, t):
    """Components in P (3,) of a vector given in N, at time t [s]."""
    c, s = np.cos(omega * t), np.sin(omega * t)
    out = np.empty(3)
    out[0] = c * v_N[0] + s * v_N[1]
    out[1] = -s * v_N[0] + c * v_N[1]
    out[2] = v_N[2]
    return out


@jit
def rotate_P_to_N(v_P, omega, t):
    """Components in N (3,) of a vector given in P, at time t [s]."""
    c, s = np.cos(omega * t), np.sin(omega * t)
    out = np.empty(3)
    out[0] = c * v_P[0] - s * v_P[1]
    out[1] = s * v_P[0] + c * v_P[1]
    out[2] = v_P[2]
    return out


@jit
def geodetic_from_P(r_P, r_eq, r_pol):
    """(latitude [rad], longitude [rad], altitude [m]) of a planet-fixed position (3,) [m].

    Fixed-point iteration on the geodetic latitude, converging by a factor ~e^2
    per pass; it stops when the update is below 1e-15 rad (6e-9 m at Mars), at
    most 12 passes (:func:`geodetic_xyz`).
    """
    return geodetic_xyz(r_P[0], r_P[1], r_P[2], r_eq, r_pol)


@jit
def geodetic_xyz(x, y, z, r_eq, r_pol):
    """:func:`geodetic_from_P` of the planet-fixed position (x, y, z) [m] given as
    scalars (no array): (latitude [rad], longitude [rad], altitude [m])."""
    e2 = 1.0 - (r_pol / r_eq) ** 2
    p = np.sqrt(x * x + y * y)
    lon = np.arctan2(y, x)
    lat = np.arctan2(z, p * (1.0 - e2))
    for _ in range(12):
        sl = np.sin(lat)
        n = r_eq / np.sqrt(1.0 - e2 * sl * sl)
        new = np.arctan2(z + e2 * n * sl, p)
        done = abs(new - lat) <= 1e-15
        lat = new
        if done:
            break
    sl, cl = np.sin(lat), np.cos(lat)
    # stable everywhere, poles included
    alt = p * cl + z * sl - r_eq * np.sqrt(1.0 - e2 * sl * sl)
    return lat, lon, alt


@jit
def P_from_geodetic(lat, lon, alt, r_eq, r_pol):
    """Planet-fixed position (3,) [m] from geodetic latitude, longitude [rad], altitude [m]."""
    e2 = 1.0 - (r_pol / r_eq) ** 2
    sl, cl = np.sin(lat), np.cos(lat)
    n = r_eq / np.sqrt(1.0 - e2 * sl * sl)
    out = np.empty(3)
    out[0] = (n + alt) * cl * np.cos(lon)
    out[1] = (n + alt) * cl * np.sin(lon)
    out[2] = (n * (1.0 - e2) + alt) * sl
    return out


@jit
def dcm_PL(lat, lon):
    """Columns: local east, north, up unit vectors in P, shape (3, 3) (v_P = dcm_PL @ v_ENU)."""
    sl, cl = np.sin(lat), np.cos(lat)
    so, co = np.sin(lon), np.cos(lon)
    out = np.empty((3, 3))
    out[0, 0], out[1, 0], out[2, 0] = -so, co, 0.0
    out[0, 1], out[1, 1], out[2, 1] = -sl * co, -sl * so, cl
    out[0, 2], out[1, 2], out[2, 2] = cl * co, cl * so, sl
    return out


@jit
def geodetic_N(r_N, t, omega, r_eq, r_pol):
    """(latitude, longitude [rad], altitude [m]) of an inertial position (3,) at time t."""
    return geodetic_N_xyz(r_N[0], r_N[1], r_N[2], t, omega, r_eq, r_pol)


@jit
def geodetic_N_xyz(x, y, z, t, omega, r_eq, r_pol):
    """:func:`geodetic_N` of the inertial position (x, y, z) [m] given as scalars: the
    rotation into P as :func:`rotate_N_to_P` (same operations, same bits) without its
    array (an allocation per call was most of the cost outside the iteration)."""
    c, s = np.cos(omega * t), np.sin(omega * t)
    return geodetic_xyz(c * x + s * y, -s * x + c * y, z, r_eq, r_pol)


@jit
def up_N(lat, lon, t, omega):
    """The local up unit vector (3 scalars) in N of geodetic latitude, longitude [rad] at
    time t [s]: ``rotate_P_to_N(dcm_PL(lat, lon)[:, 2], omega, t)`` (same operations,
    same bits) without the arrays."""
    sl, cl = np.sin(lat), np.cos(lat)
    so, co = np.sin(lon), np.cos(lon)
    u0, u1, u2 = cl * co, cl * so, sl
    c, s = np.cos(omega * t), np.sin(omega * t)
    return c * u0 - s * u1, s * u0 + c * u1, u2


@jit
def geodetic_rows(r_N, t, omega, r_eq, r_pol):
    """Vectorised geodetic_N: r_N (n, 3) [m], t (n,) [s] -> lat, lon [rad], alt [m], each (n,)."""
    n = r_N.shape[0]
    lat = np.empty(n)
    lon = np.empty(n)
    alt = np.empty(n)
    for i in range(n):
        lat[i], lon[i], alt[i] = geodetic_N(r_N[i], t[i], omega, r_eq, r_pol)
    return lat, lon, alt
