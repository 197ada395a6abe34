"""The runtime instability guard (issue 10, item 3, second half): a run that becomes
numerically unstable stops with NUMERICAL_INSTABILITY, its time and the quantity, and
never ends COMPLETED; physical runs are not flagged.

References: RK4's amplification on y' = lambda y is R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24,
z = h lambda; the undamped oscillator x'' = -omega^2 x has lambda = +-i omega, so RK4 is
stable for omega h <= 2 sqrt(2) (Hairer & Wanner, *Solving ODEs II*, Sec. IV.2).  The
energy test is the work-energy theorem in the planet's frame (module core.guard).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from posttraj.core import guard as cg
from posttraj.core import integrate as ci
from posttraj.deck.load import load_deck
from posttraj.executive.result import RunStatus
from posttraj.executive.run import _instability, simulate
from posttraj.model.paths import set_system_value

DECKS = Path(__file__).resolve().parents[2] / "decks"
STIFF = {"single_riser": 6e6, "riser_1": 4.7e6, "riser_2": 4.7e6, "riser_3": 4.7e6}


def _until(run, t_end):
    phases = tuple(
        dataclasses.replace(p, end=dataclasses.replace(p.end, value=t_end)) for p in run.phases
    )
    return dataclasses.replace(run, phases=phases, t_max=t_end)


@pytest.fixture(scope="module")
def stiff_case3():
    """Paper case 3 with every line stiffness x 100 (issue 10): `check` refuses its
    dt = 0.01 s (largest stable 0.00395 s, tests/deck/test_stability_check.py); the
    RunSpec is changed directly, so the engine runs it anyway."""
    run = load_deck(DECKS / "case3_equilibrium.deck").run
    system = run.system
    for name, k in STIFF.items():
        system = set_system_value(system, f"{name}.k", k)
    return dataclasses.replace(run, system=system)


def test_stiff_risers_forced_through_stop_numerically_unstable(stiff_case3):
    """Unguarded, this run chattered (one-step snatches of 2.6-17.7 kN against 630 N
    converged) and blew up to 1.7e8 N, ending in an equilibrium-point MAX_ITER failure
    at t = 7.66 s (before the second-order damping: COMPLETED with 8297 N).  Since the
    solve resolves the points' offsets (no stall) it runs on: the guard must stop it,
    not a solver failure and not the end of the phase (60 s)."""
    traj = simulate(stiff_case3)
    assert traj.status is RunStatus.NUMERICAL_INSTABILITY and not traj.status.ok
    assert traj.reason.startswith("numerically unstable at t = "), traj.reason
    t_flag = float(traj.reason.split("t = ")[1].split(" s")[0])
    assert 1.0 < t_flag < 60.0  # after the first snatch at 1.4 s, before the phase's end
    assert traj.time[-1] == pytest.approx(t_flag, abs=1e-6)  # the flagged point is a row
    assert "reduce dt" in traj.reason
    # The bounce test fires at a snatch above the weight: the single riser taut for 0.54
    # of a step at 25 kN (5.08 s; the first snatch at 1.42 s, 0.64 of a step, carries
    # 2.6 kN < 2875 N).  Without it the chatter ran on to the energy test (7.62 s) or the
    # lander's spin oscillation (8.34 s).  The chatter is chaotic: which bounce is flagged
    # moves with any change of the steps (until loose lines read as slack, spurious
    # taut/slack events cut steps at 0.02 s and 1.10 s, and the risers were flagged at
    # 2.96 s); that the bounce test flags it, before the energy test would, does not.
    # Since the stages' loads are watched (a contact inside one step), the first snatch
    # at 1.42 s is flagged there: its stages loaded the single riser with 3638 N, above
    # the weight, while the step's ends and dense output read it slack.
    assert t_flag < 7.6
    flagged = traj.reason.split("line '")[1].split("'")[0]
    if "loaded inside one step" in traj.reason:
        load = float(traj.reason.split("at up to ")[1].split(" N")[0])
        assert load > 2875.0
    else:
        assert "bounced taut -> slack within" in traj.reason, traj.reason
        frac = float(traj.reason.split("within ")[1].split(" of a step")[0])
        assert frac < cg.BOUNCE_STEPS
        assert traj.peaks.tension[flagged].value > 2875.0
    assert traj.events[-1].event == "run_failed"


def test_stiff_risers_at_a_stable_step_are_not_flagged(stiff_case3):
    """The same model at 0.9 x the largest stable dt runs through 8 s (past the time the
    dt = 0.01 run blew up) and conserves energy: created energy <= 1e-4 of what flowed."""
    run = dataclasses.replace(_until(stiff_case3, 8.0), dt=0.0035, output_dt=0.0035)
    traj = simulate(run)
    assert traj.status is RunStatus.COMPLETED, traj.reason
    assert traj.stats["energy_excess_max"] <= 1e-4


def test_paper_case_conserves_energy_in_the_guards_budget():
    """Case 2 (equilibrium point, dt 0.01, the snatch at 0.7 s) for 10 s: the guard's
    energy E and budget B agree (E - B <= 1e-4 of the energy that flowed, and the
    dissipation of the line dampers keeps it above -1e-2): the test watches physics."""
    run = _until(load_deck(DECKS / "case2_equilibrium.deck").run, 10.0)
    traj = simulate(run)
    assert traj.status is RunStatus.COMPLETED
    assert -1e-2 < traj.stats["energy_excess_max"] <= 1e-4


def _rk4_oscillator(omega_h, n, x0=1e-3):
    """RK4 steps of x'' = -omega^2 x at omega h = ``omega_h`` (omega = 1): x (n,)."""
    h = omega_h
    a = np.array([[0.0, 1.0], [-1.0, 0.0]])
    y = np.array([x0, 0.0])
    out = np.empty(n)
    for i in range(n):
        k1 = a @ y
        k2 = a @ (y + h / 2 * k1)
        k3 = a @ (y + h / 2 * k2)
        k4 = a @ (y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[i] = y[0]
    return out


def _first_flag(series, h, floor=1.0):
    """Feed a line tension history [N] (one value per step of h) to the guard's rate
    tests: (step index of the first flag, flag kind) or (None, 0)."""
    G = cg.guard_array(1, 0, floor, 1.0)
    for i, q in enumerate(series):
        if cg._guard_one(G, 0, (i + 1) * h, h, float(q)):
            return i, int(G[0, cg.GC_FLAG])
    return None, 0


@pytest.mark.parametrize(
    ("omega_h", "kind", "within"),
    [(7.3, 1, 8), (3.2, 2, 80), (2.9, 2, 80)],
    ids=["x109-per-step", "x2.3-per-step", "x1.19-per-step"],
)
def test_rate_tests_flag_rk4_outside_its_region(omega_h, kind, within):
    """A 1e-3 m oscillation of a 1e5 N/m line about 100 N: |R| = 109 at omega h = 7.3
    (the x 100 case: fast test); 2.27 at 3.2 and 1.19 at 2.9, just outside 2.83 (the
    unresolved-oscillation test, after its 3 growing windows of 16 steps)."""
    x = _rk4_oscillator(omega_h, within + 5)  # (109^300 would overflow)
    step, flag = _first_flag(100.0 + 1e5 * x, 0.01)
    assert step is not None and step < within and flag == kind


@pytest.mark.parametrize("omega_h", [0.05, 0.6, 2.0, 2.8])
def test_rate_tests_quiet_inside_the_region(omega_h):
    """Resolved (0.05, 0.6) and unresolved-but-stable (2.0, 2.8 < 2 sqrt 2) RK4 modes."""
    x = _rk4_oscillator(omega_h, 3000, x0=0.3)
    assert _first_flag(100.0 + 1e5 * x, 0.01) == (None, 0)


def test_rate_tests_quiet_on_snatches_and_fast_fills():
    """Physical transients sampled coarsely: a canopy fill (t / t_f)^6 over 5 steps to
    20 x the weight, a 3-step half-sine snatch to 50 x the weight from slack, repeated
    slack/taut bounces, and a constant load with rounding noise."""
    w = 1000.0  # the floor: the system's weight [N]
    n = np.arange(1, 6)
    fill = np.concatenate([np.zeros(3), 20 * w * (n / 5.0) ** 6, np.full(20, 20 * w)])
    snatch = np.concatenate([np.zeros(5), 50 * w * np.sin(np.pi * np.arange(1, 4) / 4), [0.0]])
    bounces = np.tile(snatch, 10)
    rng = np.random.default_rng(1)
    noise = w + 1e-12 * w * rng.standard_normal(3000)
    for series in (fill, snatch, bounces, noise):
        assert _first_flag(series, 0.01, floor=w) == (None, 0)


def test_a_blow_up_that_outran_the_guard_names_its_cause(stiff_case3):
    """A solver failure right after a quantity's rate grew x >= 16 over >= 2 steps is
    reported as the instability, with the quantity, not as the solver's status."""
    system = stiff_case3.system
    phase = stiff_case3.phases[0]
    G = cg.guard_array(len(system.lines), len(system.bodies), 2875.0, 3.7)
    assert _instability(G, system, ci.LOOP_EP_FAILED, phase, []) == ""
    G[1, cg.GC_LAST], G[1, cg.GC_STREAK], G[1, cg.GC_GROWTH], G[1, cg.GC_T0] = 3e6, 2, 50, 7.6
    reason = _instability(G, system, ci.LOOP_EP_FAILED, phase, [])
    assert "numerically unstable" in reason and "'riser_1' tension reached 3e+06 N" in reason
    assert "x 50" in reason and "t = 7.600000 s" in reason


def test_a_solver_failure_at_millinewtons_is_not_called_an_instability():
    """Run 241 of a 1000-run case-3 campaign (lander released at ~2.8 m/s): a line just
    coming taut carries 3 mN when the equilibrium-point solve stalls.  Its tension's rate
    grew x 1e13 from ~0 over two steps, which is not a blow-up: the run must report the
    solver's own failure (or complete), never NUMERICAL_INSTABILITY with 'reduce dt'.
    The stall itself (a sliver step's damping stiffness ~1e11 N/m against the float64
    resolution of 10 m coordinates) is gone since the solve's unknowns are the points'
    offsets (core.confluence.ep_forces_into): the run now completes."""
    from pathlib import Path

    from posttraj.deck.load import load_deck
    from posttraj.executive.result import RunStatus
    from posttraj.executive.run import simulate

    deck = load_deck(Path(__file__).parent / "data" / "case3_mc_run241.deck")
    run = _until(deck.run, 0.5)
    traj = simulate(run)
    assert traj.status is not RunStatus.NUMERICAL_INSTABILITY, traj.reason
    assert traj.status is RunStatus.COMPLETED, traj.reason
    assert traj.stats["ep_residual_max"] <= 1e-6 * (1 + 1e-9)


def _tension_only_bounce(zeta):
    """Duration [1/omega] of a linear line's tension-only bounce x'' + 2 zeta x' + x = 0,
    x(0) = 0, x'(0) = 1, until T = x + 2 zeta x' = 0 (scipy, event-located)."""
    from scipy.integrate import solve_ivp

    def tension(t, y):
        return y[0] + 2.0 * zeta * y[1] if t > 1e-9 else 1.0

    tension.terminal = True
    sol = solve_ivp(
        lambda t, y: [y[1], -2.0 * zeta * y[1] - y[0]],
        (0.0, 50.0),
        [0.0, 1.0],
        rtol=1e-10,
        atol=1e-12,
        events=tension,
    )
    return float(sol.t_events[0][0])


def _rk4_edge(zeta):
    """Largest |h omega| for which RK4 is stable on both roots of s^2 + 2 zeta s + 1."""
    from scipy.optimize import brentq

    roots = np.roots([1.0, 2.0 * zeta, 1.0])

    def worst(h):
        z = h * roots
        return np.max(np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)) - 1.0

    hs = np.linspace(0.05, 4.0, 800)
    bad = hs[np.array([worst(h) for h in hs]) > 1e-12]
    return brentq(worst, bad[0] - (hs[1] - hs[0]), bad[0])


@pytest.mark.parametrize("zeta", [0.0, 0.2, 0.5, 0.9, 1.0, 1.5, 3.0])
def test_bounce_threshold_lies_below_every_stable_linear_bounce(zeta):
    """The bounce test's 0.7 step: at RK4's stability edge a linear line mode's bounce lasts
    1.11 steps undamped (pi / 2.83), 0.92 at zeta 0.5, 0.72 near critical damping, more when
    overdamped (the fast root limits h): never below BOUNCE_STEPS, so the test cannot flag
    a mode the integrator can hold."""
    if zeta == 0.0:
        bounce, edge = np.pi, 2.0 * np.sqrt(2.0)
    else:
        bounce, edge = _tension_only_bounce(zeta), _rk4_edge(zeta)
    assert bounce / edge > cg.BOUNCE_STEPS


@pytest.mark.parametrize("zeta", [0.0, 0.2, 0.5, 1.0, 1.5, 3.0])
def test_bounce_table_is_the_stable_edge_bounce(zeta):
    """core.guard's table of the edge bounce by damping ratio (closed form, bisection)
    equals scipy's event-located bounce over RK4's edge step."""
    i = int(np.argmin(np.abs(cg.BOUNCE_ZETA - zeta)))
    assert cg.BOUNCE_ZETA[i] == pytest.approx(zeta, abs=1e-12)
    if zeta == 0.0:
        bounce, edge = np.pi, 2.0 * np.sqrt(2.0)
    else:
        bounce, edge = _tension_only_bounce(zeta), _rk4_edge(zeta)
    assert cg.BOUNCE_EDGE[i] == pytest.approx(bounce / edge, rel=1e-4)


def test_an_undamped_bounce_of_one_step_is_flagged():
    """Two free masses (1000 kg, 100 kg) on an undamped 8e6 N/m line in vacuum at dt 0.01
    s: omega dt = 2.97, just outside RK4's region (check refuses it; forced here).  Its
    bounces last 0.92-1.06 steps, above the 0.7 that damped lines allow, below the 1.11 an
    undamped mode has at the edge; and the guard timed each to the step after the slack
    event (at which the line rests 1 nm short, K x 1 nm of tension: 'taut').  The run
    ended COMPLETED with the relative speed 35 m/s against 20 m/s conserved (elastic
    bounces); it now stops at the first snatch above the weight."""
    from posttraj.model.spec import Body, BodyInitial, Line, System

    from .helpers import NO_AIR, time_run

    earth = load_deck(DECKS / "earth_droptest.deck").run.system.planet
    anchor = Body("anchor", mass=1000.0, dof=3, attach=(("p", (0.0, 0.0, 0.0)),))
    puller = Body("puller", mass=100.0, dof=3, attach=(("p", (0.0, 0.0, 0.0)),))
    lines = (Line("tether", "anchor.p", "puller.p", 10.0, k=8e6),)
    system = System(earth, NO_AIR, (anchor, puller), lines, ())
    init = (
        BodyInitial("anchor", altitude=100000.0),
        BodyInitial(
            "puller", relative_to="anchor", offset_enu=(9.99, 0.0, 0.0), velocity_enu=(20, 0, 0)
        ),
    )
    traj = simulate(time_run(system, init, 2.0, 0.01))
    assert traj.status is RunStatus.NUMERICAL_INSTABILITY, (traj.status, traj.reason)
    # Its first contact (0.5 ms) used to be hidden inside the first step (slack at both
    # its ends); since a contact inside one step is located (the step cut at its stage
    # node), that snatch is on record and the energy test stops it at its end (0.01 s),
    # before any later bounce could be timed.
    bounce = "bounced taut -> slack within" in traj.reason
    assert bounce or ("energy from nowhere" in traj.reason and traj.time[-1] <= 0.02), traj.reason
    assert cg.bounce_steps(8e6, 0.0, 0.01) > 1.07  # undamped: 0.97 of 1.11
    assert cg.bounce_steps(6e4, 600.0, 0.01) == cg.BOUNCE_STEPS  # the paper's riser


def _tether_run(k, c, offset, t_end, dt=0.01):
    """Two free masses (1000 kg, 100 kg) in vacuum on one line of free length 10 m, the
    lighter one leaving at 20 m/s from ``offset`` [m] (check is not run: forced)."""
    from posttraj.model.spec import Body, BodyInitial, Line, System

    from .helpers import NO_AIR, time_run

    earth = load_deck(DECKS / "earth_droptest.deck").run.system.planet
    anchor = Body("anchor", mass=1000.0, dof=3, attach=(("p", (0.0, 0.0, 0.0)),))
    puller = Body("puller", mass=100.0, dof=3, attach=(("p", (0.0, 0.0, 0.0)),))
    lines = (Line("tether", "anchor.p", "puller.p", 10.0, k=k, c=c),)
    system = System(earth, NO_AIR, (anchor, puller), lines, ())
    init = (
        BodyInitial("anchor", altitude=100000.0),
        BodyInitial(
            "puller", relative_to="anchor", offset_enu=(offset, 0.0, 0.0), velocity_enu=(20, 0, 0)
        ),
    )
    return simulate(time_run(system, init, t_end, dt))


def test_a_contact_inside_one_step_is_not_a_quiet_zero():
    """An undamped 3e7 N/m tether at dt 0.01 s (omega dt 5.7, forced past check) bounces
    for 0.55 of a step (pi / omega): 1 cm short of taut at the start, it came taut and
    went slack inside the first step, both ends slack.  The run ended COMPLETED with no
    taut event, a 0 N peak and the bodies closing at ~180 m/s (20 m/s apart before, an
    elastic bounce; the energy test then started after the first step).  The RK stages loaded
    the line with MN; the step's dense output shows it slack at their node, so the step
    cannot carry that contact: NUMERICAL_INSTABILITY, nothing after the step's start."""
    traj = _tether_run(3e7, 0.0, 9.99, 0.05)
    assert traj.status is RunStatus.NUMERICAL_INSTABILITY, (traj.status, traj.reason)
    assert "'tether'" in traj.reason and "inside one step" in traj.reason
    assert traj.time[-1] == 0.0


def test_energy_created_by_the_first_step_is_flagged():
    """A heavily damped tether (1e7 N/m, 1e6 N s/m: its damping mode's h lambda is -110 at
    dt 0.01 s, forced past check), stretched 0.2 m, the lighter mass leaving at 20 m/s.
    RK4's first step (cut onto the line's slack event at 1.7 ms) threw the masses apart
    and they coasted: the energy budget started at that first accepted point, so it held
    the 1.25 MJ the step created, and the run ended COMPLETED.  Started at the phase's
    start point (0.22 MJ: the line's 0.2 MJ and the 20 m/s) it flags that step."""
    traj = _tether_run(1e7, 1e6, 10.2, 0.05)
    assert traj.status is RunStatus.NUMERICAL_INSTABILITY, (traj.status, traj.reason)
    assert "energy from nowhere" in traj.reason
    assert traj.time[-1] < 0.005
