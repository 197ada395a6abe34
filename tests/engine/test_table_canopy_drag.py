"""The drag of a canopy with coefficient tables and stages is the tables' force.

Such a canopy flies with the reference area Sref times its inflated fraction
CdS(t) / CdS_full (docs/PHYSICS.md), so its drag is q Sref frac (CA cos a + CN sin a),
not 1/2 rho V^2 CdS(t) at the nominal cd: with cd = 0.5 and CA = 0.8 the ``drag`` column
and the summary's peak drag were 1/1.6 of the force that acts (5032 N for 8051 N).
Reference: the same 1-D fall, m dv/dt = -m mu / r^2 + 1/2 rho v^2 Sref frac(t) CA,
integrated by scipy's solve_ivp (DOP853) piece by piece between the fill's kinks.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from posttraj.deck.load import loads_deck
from posttraj.executive.run import simulate

MU, R, RHO, M, SREF, CD, CA = 3.986004418e14, 6378137.0, 1.0, 100.0, 100.0, 0.5, 0.8
DECK = f"""
$run  t_max = 3.0, dt = 1.0d-3, output_dt = 1.0d-2 $end
$planet  mu = {MU}, r_equator = {R} $end
$atmosphere  model = 'constant', density = {RHO} $end
$body  name = 'chute', dof = 3, mass = {M}, shape = 'canopy', cd = {CD}, sref = {SREF},
       aero_alpha = 0.0, ca = {CA} $end
$canopy  body = 'chute', cds_initial = 0.5, stretch_time = 0.2 $end
$stage  canopy = 'chute', name = 'reef', cds = 5.0, law = 'exponent', n = 2, fill_time = 0.4 $end
$stage  canopy = 'chute', name = 'full', disreef_delay = 0.8, law = 'exponent', n = 1,
        fill_time = 0.5 $end
$initial  body = 'chute', altitude = 3000.0, velocity_enu = 0.0, 0.0, -60.0 $end
$phase  name = 'fall', end = 'time', value = 2.0 $end
"""


def _cds(t):
    """The stages' drag area at nominal cd [m^2]: 0.5 -> 5 (n = 2) -> cd Sref (n = 1)."""
    if t < 0.2:
        return 0.5
    if t < 1.0:
        return 0.5 + 4.5 * min(1.0, (t - 0.2) / 0.4) ** 2
    return 5.0 + (CD * SREF - 5.0) * min(1.0, (t - 1.0) / 0.5)


def _reference_drag():
    """(t, drag) on a fine grid of the scipy solution."""

    def f(t, y):
        return [
            y[1],
            -MU / y[0] ** 2 + 0.5 * RHO * y[1] ** 2 * SREF * _cds(t) / (CD * SREF) * CA / M,
        ]

    y, ts, ds = [R + 3000.0, -60.0], [], []
    for a, b in ((0.0, 0.2), (0.2, 0.6), (0.6, 1.0), (1.0, 1.5), (1.5, 2.0)):
        sol = solve_ivp(f, (a, b), y, method="DOP853", rtol=1e-12, atol=1e-9, dense_output=True)
        t = np.linspace(a, b, 20001)
        v = sol.sol(t)[1]
        ts.append(t)
        ds.append(0.5 * RHO * v * v * SREF * np.array([_cds(x) for x in t]) / (CD * SREF) * CA)
        y = sol.y[:, -1]
    return np.concatenate(ts), np.concatenate(ds)


def test_table_canopy_drag_is_the_table_force():
    traj = simulate(loads_deck(DECK).run)
    assert traj.status.ok, traj.reason
    t_ref, d_ref = _reference_drag()
    peak = traj.peaks.drag["chute"]
    i = int(np.argmax(d_ref))
    assert abs(peak.value - d_ref[i]) < 1e-6 * d_ref[i]  # at the reef's end of fill
    assert abs(peak.time - 0.6) < 1e-9 and abs(t_ref[i] - 0.6) < 1e-9
    drag = traj["chute.drag"]
    force = np.abs(traj["chute.aero_force_B[0]"])  # 3DOF: along -V, N axes
    np.testing.assert_allclose(
        drag,
        np.hypot(force, np.hypot(*(traj[f"chute.aero_force_B[{k}]"] for k in (1, 2)))),
        rtol=1e-12,
    )
    ref_rows = np.interp(traj.time, t_ref, d_ref)
    assert np.max(np.abs(drag - ref_rows)) < 1e-6 * d_ref[i]
    assert np.all(drag > 1.59 * traj["chute.dynamic_pressure"] * traj["chute.cds"])  # CA/cd
