"""Footprint of a campaign: touchdown (or final) points in a local east/north frame,
k-sigma dispersion ellipses, and downrange/crossrange statistics.  Pure numpy.

Local frame
    East/north of the tangent plane at the reference point (the nominal run's final
    point): each geodetic point (latitude, longitude, altitude) is converted to
    planet-fixed coordinates (``core.planet.P_from_geodetic``) and projected on the
    reference's east and north unit vectors (``core.planet.dcm_PL``).

Ellipses
    For a bivariate normal with mean mu and covariance S, the region
    ``(x - mu)^T S^-1 (x - mu) <= k^2`` holds ``1 - exp(-k^2 / 2)`` of the points:
    39.35 %, 86.47 %, 98.89 % for k = 1, 2, 3 (the Mahalanobis distance squared is
    chi-square with 2 degrees of freedom).
"""

from __future__ import annotations

import math

import numpy as np

from posttraj.core.planet import P_from_geodetic, dcm_PL


def sigma_probability(k: float) -> float:
    """Fraction of a 2-D normal inside its k-sigma ellipse: ``1 - exp(-k^2/2)``."""
    return 1.0 - math.exp(-0.5 * k * k)


def local_east_north(lat_deg, lon_deg, alt, ref_lat_deg, ref_lon_deg, ref_alt, r_eq, r_pol):
    """East and north [m] of geodetic points from a reference point, in its tangent plane.

    Parameters
    ----------
    lat_deg, lon_deg : ndarray, shape (n,)
        Geodetic latitude and longitude [deg].
    alt : ndarray, shape (n,)
        Geodetic altitude [m].
    ref_lat_deg, ref_lon_deg, ref_alt : float
        The reference point (origin of the map).
    r_eq, r_pol : float
        Planet equatorial and polar radii [m].

    Returns
    -------
    east, north : ndarray, shape (n,) [m]
    """
    lat = np.radians(np.asarray(lat_deg, dtype=float))
    lon = np.radians(np.asarray(lon_deg, dtype=float))
    alt = np.asarray(alt, dtype=float)
    rlat, rlon = math.radians(ref_lat_deg), math.radians(ref_lon_deg)
    r0_P = P_from_geodetic(rlat, rlon, float(ref_alt), r_eq, r_pol)
    dcm = dcm_PL(rlat, rlon)  # columns east, north, up in P
    east = np.full(lat.shape, np.nan)
    north = np.full(lat.shape, np.nan)
    for i in range(lat.size):
        if not (np.isfinite(lat[i]) and np.isfinite(lon[i]) and np.isfinite(alt[i])):
            continue
        d_P = P_from_geodetic(lat[i], lon[i], alt[i], r_eq, r_pol) - r0_P
        east[i] = float(d_P @ dcm[:, 0])
        north[i] = float(d_P @ dcm[:, 1])
    return east, north


def ellipse(points, k: float = 1.0, n_vertices: int = 181):
    """The k-sigma ellipse of 2-D points: ``(center, axes, angle, outline)``.

    Parameters
    ----------
    points : ndarray, shape (n, 2)
        East, north [m] (finite rows only are used).

    Returns
    -------
    center : ndarray, shape (2,)
        Sample mean.
    semi_axes : ndarray, shape (2,)
        k * sqrt(eigenvalues) of the sample covariance (ddof=1), major first [m].
    angle_deg : float
        Direction of the major axis, counterclockwise from east [deg].
    outline : ndarray, shape (n_vertices, 2)
        Closed polygon of the ellipse.
    """
    p = np.asarray(points, dtype=float)
    p = p[np.all(np.isfinite(p), axis=1)]
    center = p.mean(axis=0)
    cov = np.cov(p, rowvar=False, ddof=1)
    w, v = np.linalg.eigh(cov)  # ascending
    w = np.clip(w, 0.0, None)[::-1]
    v = v[:, ::-1]
    semi = k * np.sqrt(w)
    angle = math.degrees(math.atan2(v[1, 0], v[0, 0]))
    t = np.linspace(0.0, 2.0 * math.pi, n_vertices)
    outline = center[:, None] + (v * semi) @ np.vstack([np.cos(t), np.sin(t)])
    return center, semi, angle, outline.T


def inside_ellipse(points, center, cov, k: float) -> np.ndarray:
    """Boolean mask (n,): Mahalanobis distance of each point <= k.

    A degenerate covariance (every point on one line, e.g. a campaign dispersing only
    the downrange, or all at one point: no horizontal dispersion at all) has no inverse;
    its pseudo-inverse measures the distance along the directions the points spread in
    (across a line of points the ellipse is flat and they lie on it)."""
    d = np.asarray(points, dtype=float) - center
    cov = np.asarray(cov, dtype=float)
    m2 = np.einsum("ij,jk,ik->i", d, np.linalg.pinv(cov, hermitian=True), d)
    return m2 <= k * k


def range_axes(heading_deg: float):
    """Unit vectors (east, north components) of downrange (along ``heading_deg``,
    clockwise from north) and crossrange (90 deg to the right of downrange)."""
    h = math.radians(heading_deg)
    down = np.array([math.sin(h), math.cos(h)])
    cross = np.array([math.cos(h), -math.sin(h)])
    return down, cross


def downrange_crossrange(east, north, heading_deg: float):
    """Downrange and crossrange [m] of points given in east/north [m]."""
    down, cross = range_axes(heading_deg)
    pts = np.column_stack([east, north])
    return pts @ down, pts @ cross
