"""Canopy loads of a train: a drogue on a main on a payload (not a cluster).

A line from a canopy farther from the payload (a drogue or pilot chute pulling on the
main) is that upstream canopy's load, not the main's, and it stays inside the canopy
system: the canopies' total is what they deliver to the payload, the main riser.  At
steady vertical descent in constant density the force balances of the three bodies
give the bridle T_b = D_d - m_d g and the riser T_r = D_d + D_m - (m_d + m_m) g = m_p g
(the payload has no drag).  Before, the main's load was T_r + T_b and the total
T_r + 2 T_b (the bridle counted twice): 2.4 times the payload's weight here.
"""

from __future__ import annotations

import numpy as np
import pytest

from posttraj.executive.run import simulate
from posttraj.io.results import canopy_summary
from posttraj.model.spec import (
    Body,
    BodyInitial,
    Confluence,
    ConstantAtmosphere,
    Event,
    InitialState,
    Line,
    Phase,
    RunSpec,
    System,
)
from tests.engine.helpers import MARS_PAPER

MD, MM, MP = 2.0, 10.0, 100.0
P0 = (("p", (0.0, 0.0, 0.0)),)


def _train(swivel):
    bodies = (
        Body("drogue", mass=MD, dof=3, cd=1.0, sref=8.0, shape="canopy", attach=P0),
        Body("main", mass=MM, dof=3, cd=1.0, sref=40.0, shape="canopy", attach=P0),
        Body("payload", mass=MP, dof=3, attach=P0),
    )
    lines = (
        Line("bridle", "drogue.p", "main.p", 5.0, 2000.0, 100.0),
        Line("riser", "main.p", "payload.p", 10.0, 20000.0, 600.0),
    )
    confs = ()
    if swivel:  # the bridle in two halves through a swivel (an equilibrium point)
        lines = (
            Line("bridle", "drogue.p", "swivel", 2.5, 4000.0, 200.0),
            Line("bridle_2", "swivel", "main.p", 2.5, 4000.0, 200.0),
            lines[1],
        )
        confs = (Confluence("swivel"),)
    system = System(MARS_PAPER, ConstantAtmosphere(0.0135), bodies, lines, confs)
    init = InitialState(
        bodies=(
            BodyInitial("payload", altitude=8000.0, velocity_enu=(0.0, 0.0, -60.0)),
            BodyInitial(
                "main", relative_to="payload", offset_enu=(0, 0, 10.0), velocity_enu=(0, 0, -60.0)
            ),
            BodyInitial(
                "drogue", relative_to="payload", offset_enu=(0, 0, 15.0), velocity_enu=(0, 0, -60.0)
            ),
        )
    )
    phases = (Phase("descent", end=Event("time", 40.0)),)
    traj = simulate(RunSpec(system, init, phases, t_max=50.0, dt=0.01, output_dt=0.5))
    assert traj.status.ok, traj.reason
    return traj


@pytest.fixture(scope="module")
def train():
    return _train(swivel=False)


@pytest.mark.parametrize("swivel", [False, True])
def test_a_drogue_on_a_main_is_the_drogues_load_not_the_mains(train, swivel):
    """Directly, or through a swivel (a confluence the payload reaches only through the
    main: the drogue's line into it is inside the canopy system too)."""
    if swivel:
        train = _train(swivel=True)
    s = canopy_summary(train)
    bridle, riser = train["bridle.tension"], train["riser.tension"]
    assert s["drogue"]["final_load"] == bridle[-1]
    assert s["main"]["final_load"] == riser[-1]
    assert s["total"]["final_load"] == riser[-1]
    # every step: the total is the riser's, its peak the riser's peak (same steps)
    assert s["total"]["peak_load"] == train.peaks.tension["riser"].value
    assert s["main"]["peak_load"] == train.peaks.tension["riser"].value
    assert s["drogue"]["peak_load"] == train.peaks.tension["bridle"].value
    assert s["main"]["load_share_at_total_peak"] == 1.0


@pytest.mark.validation
def test_train_loads_at_steady_descent_balance_the_bodies(train):
    k = -2  # a row with neighbours, for the accelerations
    g = {
        b: MARS_PAPER.mu / sum(train[f"{b}.r_BN_N[{j}]"][k] ** 2 for j in range(3))
        for b in ("drogue", "payload")
    }
    # at latitude = longitude = 0 the fall is along x_N (up); the terminal speed still
    # creeps as g grows on the way down: the bodies' accelerations from the rows
    up = {b: np.gradient(train[f"{b}.v_BN_N[0]"], train.time)[k] for b in ("drogue", "payload")}
    # the riser holds the payload (no drag): m_p (g + a); the bridle the drogue's drag less
    # its weight and inertia
    weight = MP * (g["payload"] + up["payload"])
    assert abs(train["riser.tension"][k] - weight) < 1e-6 * weight
    v = train["drogue.speed"][k]
    d_drogue = 0.5 * 0.0135 * v * v * 8.0
    bridle = train["bridle.tension"][k]
    assert abs(bridle - (d_drogue - MD * (g["drogue"] + up["drogue"]))) < 1e-6 * bridle
