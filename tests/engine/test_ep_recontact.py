"""An equilibrium point's solve at a re-contact after a slack fall needs more than 50
Newton iterations (the default was 50, now 200: ``SolverOptions.max_iter``).

The case: paper case 3 with a soft undamped single riser (2062 N/m) over three stiff
damped legs (40.9 kN/m, 334 N s/m), the lander tilted by ~18 and ~14 deg, the chain
stretched at the start.  It goes slack at 0.13 s and 0.80 s; at the second re-contact
(0.96 s) the point sits in a curved valley at the edge of the all-slack region: the two
legs coming taut hold ~0.1 N against their damping's stiffness C / dt_restart (7e8 N/m)
while the soft riser pulls along the valley, and Newton with its line search creeps
along it (the residual falls by ~6 % an iteration: 0.43 N at 15 iterations, 0.057 N at
50), reaching the all-slack point, the solution, in 75.  With 50 the run ended
EP_FAILED (MAX_ITER) there; a random variant of the bundled case-3 geometry
(scratch fuzz over stiffness, damping, slack, tilt and speeds) found it.  Each
converged solve of the bundled decks takes at most 9 iterations, so their results are
bit for bit the same with either budget.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from posttraj.deck.load import loads_deck
from posttraj.executive.run import simulate
from posttraj.model.spec import SolverOptions

CASE3 = Path(__file__).resolve().parents[2] / "decks" / "case3_equilibrium.deck"


def _deck() -> str:
    text = CASE3.read_text()
    for old, new in (
        ("l0 = 1.832,   k = 60000.0, c = 600.0", "l0 = 1.832, k = 2062.309269613265, c = 0.0"),
        ("k = 47000.0, c = 470.0", "k = 40860.53583444283, c = 333.73731785823253"),
        ("offset_enu = 0.0, 0.0, 11.333415", "offset_enu = 0.0, 0.0, 12.301357893457496"),
        ("velocity_enu = 0.0, 0.0, 0.0", "velocity_enu = 0.0, 0.0, -1.049807847935631"),
        ("euler_deg = 0.0, 0.0, 0.0", "euler_deg = 0.0, 17.56719834763524, 13.721002673663449"),
        ("velocity_enu = 1.0, 0.0, 0.0", "velocity_enu = 1.662694854319092, 0.0, 0.0"),
    ):
        assert old in text, old
        text = text.replace(old, new)
    return text


def _run(*overrides):
    over = ("run.t_max=1.0", "phase.descent.value=1.0", *overrides)
    return simulate(loads_deck(_deck(), source="case3_recontact", overrides=over).run)


def test_default_newton_budget_carries_the_recontact():
    assert SolverOptions().max_iter == 200
    traj = _run()
    assert traj.status.ok, traj.reason
    assert traj.stats["ep_iterations_max"] > 50  # the solve the old budget could not finish
    slack = [e.time for e in traj.events if e.event == "single_riser.slack"]
    assert len(slack) >= 2 and slack[1] == pytest.approx(0.8003, abs=1e-3)


def test_fifty_iterations_fail_there():
    """The cause, shown: the same run with the old budget."""
    traj = _run("solver.max_iter=50")
    assert traj.status.name == "EP_FAILED"
    assert "MAX_ITER" in traj.reason and "t = 0.96" in traj.reason
