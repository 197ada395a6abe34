"""The instability guard on a very lossy line (loss factor 0.8): reloading on its
unloading branch T_m u^p (p = (1 + eta) / (1 - eta) = 9 for a linear material, docs/PHYSICS.md
Lines) raises the tension as the 9th power of the time since the line came taut, which
the fast-growth test (x 4 at 4 consecutive steps) took for an unstable mode.

Reference: the peak-memory model returns (1 - eta) of the loading work on every later
cycle below the first peak, so every snatch of two free masses on one such line in vacuum
reaches the first peak T_m = sqrt(2 E K), E the relative kinetic energy (18182 J, K 1e4 N/m:
19069 N).
"""

from __future__ import annotations

import pytest

from posttraj.core import guard as cg
from posttraj.deck.load import load_deck
from posttraj.executive.result import RunStatus
from posttraj.executive.run import simulate

DECK = """
$run  title = 'lossy tether in vacuum', t_max = 6.0, dt = 0.04, output_dt = 0.04 $end
$planet name = 'earth', mu = 3.986004418e14, r_equator = 6378137.0 $end
$atmosphere model = 'constant', density = 0.0 $end
$body name = 'anchor', dof = 3, mass = 1000.0, attach = 'p', 0.0, 0.0, 0.0 $end
$body name = 'puller', dof = 3, mass = 100.0, attach = 'p', 0.0, 0.0, 0.0 $end
$line name = 'tether', from = 'anchor.p', to = 'puller.p', l0 = 10.0, ea = 1.0e5,
      loss_factor = 0.8 $end
$initial body = 'anchor', altitude = 100000.0 $end
$initial body = 'puller', relative_to = 'anchor', offset_enu = 9.99, 0.0, 0.0,
         velocity_enu = 20.0, 0.0, 0.0 $end
$phase name = 'coast', end = 'time', value = 6.0 $end
"""
T_M = (2 * 0.5 * (1000.0 * 100.0 / 1100.0) * 20.0**2 * 1e4) ** 0.5


@pytest.fixture(scope="module")
def lossy_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("lossy") / "lossy.deck"
    path.write_text(DECK)
    return load_deck(path).run  # check passes it: stable to dt 0.0899 s


def test_a_reload_on_a_lossy_line_is_not_an_instability(lossy_run):
    """dt 0.04 s, inside RK4's region for the unloading branch (9 K): the second snatch
    (2.4 s, after the line went slack and the puller crossed to the other side) used to
    stop the run NUMERICAL_INSTABILITY ('rate of change grew x 1.78e+06 over 4
    consecutive steps'); it completes, every snatch near the first peak."""
    traj = simulate(lossy_run)
    assert traj.status is RunStatus.COMPLETED, traj.reason
    taut = [e.time for e in traj.events if e.event == "tether.taut"]
    assert len(taut) >= 2  # a second snatch, on the reloading branch
    assert traj.peaks.tension["tether"].value == pytest.approx(T_M, rel=0.05)


def test_fast_steps_cover_the_reloading_power_law():
    """The steps the fast test waits for (core.guard.fast_steps) exceed the streak a
    power law (n - 1 + a)^p sampled after a sliver a makes, and stay 4 for a linear line."""
    assert cg.fast_steps(1.0) == cg.FAST_STEPS
    for p in (3.0, 6.0, 9.0, 19.0):
        a = 1e-6
        q = [(n - 1 + a) ** p for n in range(1, 60)]
        r = [q[0] / a] + [(q[i] - q[i - 1]) for i in range(1, len(q))]
        streak = best = 0
        for i in range(1, len(r)):
            streak = streak + 1 if r[i] >= cg.FAST_RATIO * r[i - 1] else 0
            best = max(best, streak)
        assert best < cg.fast_steps(p)
