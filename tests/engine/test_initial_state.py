"""The state at the run's start does not depend on the step (issue 10).

An equilibrium point joined by damped lines is a first-order system: at t0 its position
is the initial condition (the undamped balance of the line springs) and its velocity is
fixed by the balance of the damping forces with the bodies' velocities.  For paper case 2
(the parachute at rest, the lander at 20 m/s down, the single riser and the three legs
stretched) the riser and the legs are then dampers in series, and by symmetry everything
is vertical:

    T_r = K_r x_r + C_r C_e / (C_r + C_e) (v_c - v_l),   C_e = 3 cos^2(theta) C_l,

theta the legs' angle from the vertical at the static point.  The static point is solved
here by brentq from the deck's geometry, independently of the engine.  Before the fix the
memory was dated one step before t0, and the t0 state was backward Euler over a step
that never happened: 870 N at dt 0.01 s, 3306 N at 1e-3, 6896 N at 1e-4 (reference 6902 N).
"""

from __future__ import annotations

import math

import pytest
from scipy.optimize import brentq

from posttraj.deck.load import load_deck
from posttraj.executive.run import simulate

pytestmark = pytest.mark.validation

DECK = "decks/case2_equilibrium.deck"
OFFSET = 11.353415  # m: the deck's 1 cm of slack becomes ~1 cm of stretch
V_LANDER = -20.0  # m/s, up


def _reference():
    """Riser tension [N] at t0 from the deck's geometry (see the module docstring)."""
    k_r, c_r, l0_r = 60000.0, 600.0, 1.832
    k_l, c_l, l0_l = 47000.0, 470.0, 0.71524
    radius = 0.5  # the legs' attach circle on the lander, 1 m above its CG
    height = (OFFSET - 8.0) - 1.0  # riser attach above the legs' attach plane [m]

    def balance(z):  # vertical force on the point at height z above the plane
        l_l = math.hypot(z, radius)
        return k_r * (height - z - l0_r) - 3.0 * k_l * (l_l - l0_l) * z / l_l

    z = brentq(balance, 0.5, 0.6, xtol=1e-15)
    cos_t = z / math.hypot(z, radius)
    c_e = 3.0 * cos_t**2 * c_l
    return k_r * (height - z - l0_r) + c_r * c_e / (c_r + c_e) * (0.0 - V_LANDER)


def _t0_tension(dt):
    deck = load_deck(
        DECK,
        [
            f"run.dt={dt}",
            f"run.output_dt={dt}",
            "run.t_max=0.02",
            "phase.descent.value=0.02",
            f"initial.parachute.offset_enu[2]={OFFSET}",
            f"initial.lander.velocity_enu[2]={V_LANDER}",
        ],
    )
    traj = simulate(deck.run)
    assert traj.status.ok, traj.reason
    assert traj.time[0] == 0.0
    return float(traj["single_riser.tension"][0])


def test_t0_riser_tension_is_the_damped_balance_at_every_step():
    ref = _reference()
    assert 6800.0 < ref < 7000.0
    for dt in (0.01, 1e-3, 1e-4):
        tension = _t0_tension(dt)
        assert abs(tension - ref) < 1e-5 * ref, (dt, tension, ref)
