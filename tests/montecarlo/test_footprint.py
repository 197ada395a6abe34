"""Footprint ellipses against the bivariate normal's chi-square(2) law, and the local
east/north map against the ellipsoid's radii of curvature (Vallado 4th ed., Eq. 3-7)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from posttraj.montecarlo import footprint as fp

MARS_EQ, MARS_POL = 3393940.0, 3376780.0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_ellipses_hold_39_86_99_percent_of_gaussian_points(seed):
    rng = np.random.default_rng(seed)
    n = 20000
    cov = np.array([[900.0, 420.0], [420.0, 250.0]])  # tilted, 2:1 axes
    pts = rng.multivariate_normal([35.0, -12.0], cov, size=n)
    fresh = rng.multivariate_normal([35.0, -12.0], cov, size=n)  # points not used to fit
    s_cov = np.cov(pts, rowvar=False)
    for k, expected in ((1, 0.3935), (2, 0.8647), (3, 0.9889)):
        assert fp.sigma_probability(k) == pytest.approx(expected, abs=1e-4)
        center, semi, angle, outline = fp.ellipse(pts, k)
        sigma = math.sqrt(expected * (1 - expected) / n)
        for sample in (pts, fresh):
            inside = fp.inside_ellipse(sample, center, s_cov, k).mean()
            assert abs(inside - expected) < 4 * sigma, (k, inside)
        # the drawn outline is the boundary: Mahalanobis distance k at every vertex
        d = outline - center
        m2 = np.einsum("ij,jk,ik->i", d, np.linalg.inv(s_cov), d)
        assert np.allclose(m2, k * k, rtol=1e-9)
    w = np.linalg.eigvalsh(cov)
    assert semi[0] / 3 == pytest.approx(math.sqrt(w[1]), rel=0.02)
    true_angle = math.degrees(math.atan2(*np.linalg.eigh(cov)[1][:, 1][::-1]))
    assert (angle - true_angle + 90) % 180 - 90 == pytest.approx(0, abs=1.0)


def test_local_east_north_matches_radii_of_curvature():
    lat0, lon0 = 20.0, 135.0
    e2 = 1 - (MARS_POL / MARS_EQ) ** 2
    s = math.sin(math.radians(lat0))
    n_rad = MARS_EQ / math.sqrt(1 - e2 * s * s)  # prime vertical
    m_rad = MARS_EQ * (1 - e2) / (1 - e2 * s * s) ** 1.5  # meridian
    d = 1e-4  # deg: ~6 m
    east, north = fp.local_east_north(
        np.array([lat0, lat0 + d, lat0]), np.array([lon0, lon0, lon0 + d]), np.zeros(3),
        lat0, lon0, 0.0, MARS_EQ, MARS_POL,
    )  # fmt: skip
    assert east[0] == pytest.approx(0, abs=1e-6) and north[0] == pytest.approx(0, abs=1e-6)
    assert north[1] == pytest.approx(m_rad * math.radians(d), rel=1e-5)
    assert abs(east[1]) < 1e-6
    assert east[2] == pytest.approx(
        n_rad * math.cos(math.radians(lat0)) * math.radians(d), rel=1e-5
    )
    assert abs(north[2]) < 1e-3  # second order: the tangent plane curves away


def test_downrange_crossrange_axes():
    down, cross = fp.downrange_crossrange(np.array([10.0, 0.0]), np.array([0.0, 5.0]), 90.0)
    assert down == pytest.approx([10.0, 0.0], abs=1e-12)  # heading east
    assert cross == pytest.approx([0.0, -5.0], abs=1e-12)  # right of east is south
    down, cross = fp.downrange_crossrange(np.array([3.0]), np.array([4.0]), 0.0)
    assert (down[0], cross[0]) == pytest.approx((4.0, 3.0))


def test_degenerate_footprints_do_not_crash_the_ellipse_test():
    """No horizontal dispersion (every run lands at one point) or a dispersion along one
    direction only gives a singular covariance: `posttraj report` raised LinAlgError."""
    same = np.zeros((5, 2))
    cov = np.cov(same, rowvar=False, ddof=1)
    assert fp.inside_ellipse(same, same.mean(axis=0), cov, 1.0).all()
    t = np.linspace(-2.0, 2.0, 9)
    line = np.column_stack([3.0 * t, -4.0 * t])  # all on one line, spread 5 |t|
    cov = np.cov(line, rowvar=False, ddof=1)
    sd = math.sqrt(np.trace(cov))  # the spread along the line
    inside = fp.inside_ellipse(line, line.mean(axis=0), cov, 1.0)
    assert list(inside) == list(5.0 * np.abs(t) <= sd)  # the 1-D k-sigma interval
    assert 0 < inside.sum() < len(t)
    center, semi, _, outline = fp.ellipse(line, 1.0)
    assert semi[1] < 1e-6 * sd and semi[0] == pytest.approx(sd)  # minor: sqrt(rounding)
    assert np.all(np.isfinite(outline))
