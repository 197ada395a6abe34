"""An instability's reason sends the user to ``posttraj check`` only where check's estimate
refuses the phase's dt: a mode check does not model (a 100 km/s snatch's drag) says so."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from posttraj.deck.load import load_deck
from posttraj.executive.result import RunStatus
from posttraj.executive.run import CHECK_HINT, UNMODELLED_HINT, _dt_advice, simulate
from posttraj.model.paths import set_system_value
from posttraj.model.stability import stability_problems

DECKS = Path(__file__).resolve().parents[2] / "decks"


def test_a_mode_check_does_not_model_is_not_sent_to_check():
    """Case 2 with the lander rising at 1e5 m/s: check says OK (its line modes pass
    dt = 0.01 s), the run blows up at the snatch (the chute's drag rate rho V CdS / m ~
    7e3 1/s), and its reason said "posttraj check estimates the largest stable dt"."""
    deck = load_deck(
        DECKS / "case2_equilibrium.deck",
        ["initial.lander.velocity_enu[2]=1e5", "run.t_max=0.5", "phase.descent.value=0.5"],
    )
    assert stability_problems(deck.run) == []
    traj = simulate(deck.run)
    assert traj.status is RunStatus.NUMERICAL_INSTABILITY, traj.reason
    assert CHECK_HINT not in traj.reason
    assert "posttraj check's estimate of the line modes passes this dt" in traj.reason
    assert "halve dt" in traj.reason


def test_a_phase_check_refuses_keeps_the_pointer_to_check():
    run = load_deck(DECKS / "case3_equilibrium.deck").run
    system = run.system
    for name, k in {"single_riser": 6e6, "riser_1": 4.7e6, "riser_2": 4.7e6}.items():
        system = set_system_value(system, f"{name}.k", k)
    stiff = dataclasses.replace(run, system=system)
    assert stability_problems(stiff)  # refused: the run was forced past check
    assert _dt_advice(stiff, stiff.phases[0]) == CHECK_HINT
    assert _dt_advice(run, run.phases[0]) == UNMODELLED_HINT  # the nominal model passes
