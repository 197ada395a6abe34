"""Event-phased executive: event location, direction, phases, determinism, failures.

References
----------
* Event location inside the step, g(t*) ~ 0, and the direction filter: scipy
  ``test_ivp.py`` (test_events) and issue 2 item 7 (never snapped to the step grid).
* Closed forms used as references: quadratic drag in uniform gravity,
  v(t) = v_t tanh(g t / v_t + atanh(v0/v_t)) for v0 < v_t and v_t coth(g t / v_t + acoth(v0/v_t))
  for v0 > v_t, with v_t = sqrt(2 m g / (rho CD S)).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from posttraj.cases import paper_run
from posttraj.core.rhs import rhs
from posttraj.executive.result import RunStatus
from posttraj.executive.run import _initial_memory, simulate
from posttraj.model.spec import (
    Body,
    BodyInitial,
    ConstantAtmosphere,
    Event,
    Phase,
    Planet,
    SolverOptions,
    System,
)
from posttraj.model.system import PhaseModel, build_params, initial_state_vector

from .helpers import MARS_PAPER, grid_rows, nonfinite_columns, time_run

G = 3.7
# a planet so large that gravity is uniform to 1e-7 over a few km: g = mu / R^2 = 3.7 m/s^2
FLAT = Planet(mu=G * 1e10**2, r_equator=1e10, r_polar=1e10)


def _drop(altitude=100.0, cd=0.0, sref=1.0, planet=MARS_PAPER, rho=0.0):
    body = Body("b", mass=10.0, dof=3, cd=cd, sref=sref)
    return System(planet, ConstantAtmosphere(rho), (body,)), [BodyInitial("b", altitude=altitude)]


def test_altitude_event_located_inside_the_step():
    system, init = _drop()
    phases = (
        Phase("fall", end=Event("altitude", 50.0, "b", -1)),
        Phase("after", end=Event("phase_time", 0.5)),
    )
    traj = simulate(time_run(system, init, 10.0, 0.01, phases=phases))
    assert traj.status.ok, traj.reason
    ends = [e for e in traj.events if e.event == "phase_end"]
    t_star = ends[0].time
    assert abs(t_star / 0.01 - round(t_star / 0.01)) > 1e-3  # not on the step grid
    row = np.nonzero(traj["time"] == t_star)[0]
    assert len(row) >= 1
    assert np.all(np.abs(traj["b.altitude"][row] - 50.0) < 1e-6)
    g = MARS_PAPER.mu / (MARS_PAPER.r_equator + 75.0) ** 2
    assert t_star == pytest.approx(math.sqrt(2 * 50.0 / g), rel=1e-4)  # free fall from 100 m
    assert traj["time"][-1] == pytest.approx(
        t_star + 0.5, abs=1e-12
    )  # phase_time counts from the event


def test_direction_filter():
    system, init = _drop()
    rising = (Phase("fall", end=Event("altitude", 50.0, "b", +1)),)
    run = dataclasses.replace(time_run(system, init, 7.0, 0.01, phases=rising), t_max=7.0)
    traj = simulate(run)
    assert traj.status is RunStatus.MAX_TIME  # the falling body never rises through 50 m
    assert not [e for e in traj.events if e.event == "phase_end"]
    assert traj["b.altitude"][-1] < 20.0  # although it did cross 50 m, falling
    either = (Phase("fall", end=Event("altitude", 50.0, "b", 0)),)
    assert simulate(time_run(system, init, 5.0, 0.01, phases=either)).status.ok


def _v_drag(t, v0, cds, mass=10.0, rho=1.0):
    v_t = math.sqrt(2 * mass * G / (rho * cds))
    if v0 < v_t:
        return v_t * np.tanh(G * t / v_t + math.atanh(v0 / v_t))
    return v_t / np.tanh(G * t / v_t + 0.5 * math.log((v0 / v_t + 1) / (v0 / v_t - 1)))


def test_phase_changing_cd_follows_the_piecewise_closed_form():
    system, init = _drop(altitude=5000.0, cd=0.5, sref=2.0, planet=FLAT, rho=1.0)
    phases = (
        Phase("small", end=Event("time", 4.0)),
        Phase("big", end=Event("time", 8.0), set=(("b.cd", 2.0),)),
    )
    traj = simulate(time_run(system, init, 8.0, 0.01, output_dt=0.1, phases=phases))
    assert traj.status.ok, traj.reason
    rows = grid_rows(traj, 0.1)
    t, v = traj["time"][rows], traj["b.speed"][rows]
    v4 = float(_v_drag(4.0, 0.0, 1.0))
    expected = np.where(t <= 4.0, _v_drag(t, 0.0, 1.0), _v_drag(np.maximum(t - 4.0, 0.0), v4, 4.0))
    assert np.max(np.abs(v - expected)) < 1e-6 * expected.max()
    assert v[-1] < v4  # the bigger chute slows the body


def test_fill_grows_the_drag_area_linearly():
    system, init = _drop(altitude=5000.0, cd=1.0, sref=4.0, planet=FLAT, rho=1.0)
    t_fill, frac0, t0 = 1.5, 0.2, 2.0
    phases = (
        Phase("packed", end=Event("time", t0), set=(("b.cd", 0.0),)),
        Phase(
            "fill",
            end=Event("time", 6.0),
            set=(("b.cd", 1.0),),
            fill=("b",),
            fill_time=t_fill,
            fill_initial_fraction=frac0,
        ),
    )
    traj = simulate(time_run(system, init, 6.0, 0.001, output_dt=0.05, phases=phases))
    assert traj.status.ok, traj.reason

    def cds(t):
        if t < t0:
            return 0.0
        return 4.0 * (frac0 + (1 - frac0) * min(1.0, (t - t0) / t_fill))

    ref = solve_ivp(
        lambda t, y: [G - 0.5 * cds(t) * y[0] ** 2 / 10.0],
        (0.0, 6.0),
        [0.0],
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        t_eval=np.arange(0.0, 6.0001, 0.05),
        max_step=0.01,
    )
    rows = grid_rows(traj, 0.05)
    assert np.allclose(traj["time"][rows], ref.t)
    assert np.max(np.abs(traj["b.speed"][rows] - ref.y[0])) < 1e-5
    # without the fill the speed would drop faster right after t0
    assert traj["b.speed"][rows][ref.t == 2.5][0] > float(
        _v_drag(0.5, ref.y[0][ref.t == 2.0][0], 4.0)
    )


def test_line_release_changes_the_frequency():
    """Two masses on two parallel lines (stiffness 2K) from a stretch at rest; at t = 0.1 s one
    line is released and the motion continues at sqrt(K/mu): the slack time follows."""
    from posttraj.model.spec import Line

    from .helpers import two_body_spring

    system, init, mu_red, k = two_body_spring(m1=1.0, m2=3.0)
    system = dataclasses.replace(
        system, lines=system.lines + (Line("extra", "a.p", "b.p", 1.0, k),)
    )
    phases = (
        Phase("both", end=Event("time", 0.1)),
        Phase("one", end=Event("time", 0.6), release=("extra",)),
    )
    traj = simulate(time_run(system, init, 0.6, 0.001, phases=phases))
    assert traj.status.ok, traj.reason
    w1, w2 = math.sqrt(2 * k / mu_red), math.sqrt(k / mu_red)
    x1, v1 = 0.1 * math.cos(w1 * 0.1), -0.1 * w1 * math.sin(w1 * 0.1)
    tau = math.atan2(x1 * w2, -v1) / w2  # x1 cos(w2 tau) + v1/w2 sin(w2 tau) = 0
    assert traj.events_named("line.slack")[0].time == pytest.approx(0.1 + tau, abs=1e-8)
    assert np.all(traj["extra.tension"][traj["time"] > 0.1 + 1e-9] == 0.0)
    assert not [e for e in traj.events if e.target == "extra" and e.time > 0.1]


def test_line_release_in_paper_case():
    """Releasing riser_2 at 2 s: the lander drops, every line goes slack and comes taut again
    (the regression of an EP_FAILED found before commit c3dcc2c), then two risers carry it."""
    run = paper_run(2, t_end=4.0)
    phases = (
        Phase("all", end=Event("time", 2.0)),
        Phase("two", end=Event("time", 4.0), release=("riser_2",)),
    )
    traj = simulate(dataclasses.replace(run, phases=phases))
    assert traj.status.ok, traj.reason
    after = traj["time"] > 2.0 + 1e-9
    assert np.all(traj["riser_2.tension"][after] == 0.0)
    late = traj["time"] > 3.5
    assert np.all(traj["riser_1.tension"][late] > 10.0) and np.all(
        traj["riser_3.tension"][late] > 10.0
    )
    # two risers now carry what the single riser passes down (their axial components sum to it)
    assert np.all(
        traj["riser_1.tension"][late] + traj["riser_3.tension"][late]
        > traj["single_riser.tension"][late]
    )
    assert not [e for e in traj.events if e.target == "riser_2" and e.time > 2.0]
    # asymmetric support: the lander starts to rotate, which it never does with all three risers
    w = np.linalg.norm(np.column_stack([traj[f"lander.omega_BN_B[{i}]"] for i in range(3)]), axis=1)
    assert np.max(w[~after]) < 1e-9 and np.max(w[after]) > 1e-3


def test_switch_equilibrium_to_point_mass_keeps_state_continuous():
    run = paper_run(2, t_end=2.3)
    phases = (
        Phase("ep", end=Event("time", 2.0)),
        Phase(
            "pm",
            end=Event("time", 2.3),
            dt=1e-4,
            set=(("confluence.model", "point_mass"), ("confluence.mass", 1.0)),
        ),
    )
    traj = simulate(dataclasses.replace(run, phases=phases, output_dt=0.01))
    assert traj.status.ok, traj.reason
    t = traj["time"]
    ref = simulate(paper_run(2, t_end=2.3))
    i_ep = np.nonzero(np.isclose(t, 2.0) & (traj["phase"] == "ep"))[0][-1]
    i_pm = np.nonzero(traj["phase"] == "pm")[0]
    nxt = i_pm[np.argmin(np.abs(t[i_pm] - 2.01))]
    conf = np.column_stack([traj[f"confluence.r_CN_N[{a}]"] for a in range(3)])
    assert (
        np.linalg.norm(conf[nxt] - conf[i_ep]) < 0.8
    )  # moved with the system (~0.7 m in 0.01 s) ...
    j = np.nonzero(np.isclose(ref["time"], 2.01))[0][0]
    conf_ref = np.column_stack([ref[f"confluence.r_CN_N[{a}]"] for a in range(3)])
    assert np.linalg.norm(conf[nxt] - conf_ref[j]) < 1e-3  # ... exactly as the EP would have moved
    tension = traj["single_riser.tension"]
    assert (
        abs(tension[nxt] - ref["single_riser.tension"][j]) < 0.01 * ref["single_riser.tension"][j]
    )


def _columns_equal(a, b, rows_a=slice(None), rows_b=slice(None)):
    for name in a.columns:
        if name == "phase":
            continue
        if not np.array_equal(a[name][rows_a], b[name][rows_b], equal_nan=True):
            return name
    return None


def test_identity_transition_equals_uninterrupted_run_bit_for_bit():
    """A second phase with no model change, starting at a time event on the step grid."""
    one = simulate(paper_run(3, t_end=3.0))
    run = paper_run(3, t_end=3.0)
    two = simulate(
        dataclasses.replace(
            run, phases=(Phase("a", end=Event("time", 1.0)), Phase("b", end=Event("time", 3.0)))
        )
    )
    assert one.status.ok and two.status.ok
    ra, rb = grid_rows(one, 0.01), grid_rows(two, 0.01)
    assert len(ra) == len(rb)
    assert _columns_equal(one, two, ra, rb) is None


def test_identity_transition_at_an_off_grid_event_is_close():
    """Ending a phase at an off-grid altitude event splits one step in two: the result differs
    from the uninterrupted run only by RK4 truncation (smooth drag fall, relative 1e-10)."""
    system, init = _drop(altitude=2000.0, cd=1.0, sref=1.0, planet=FLAT, rho=0.5)
    one = simulate(time_run(system, init, 6.0, 0.01, output_dt=0.1))
    phases = (
        Phase("a", end=Event("altitude", 1990.0, "b", -1)),
        Phase("b", end=Event("time", 6.0)),
    )
    two = simulate(time_run(system, init, 6.0, 0.01, output_dt=0.1, phases=phases))
    ra, rb = grid_rows(one, 0.1), grid_rows(two, 0.1)
    assert (
        np.max(np.abs(one["b.speed"][ra] - two["b.speed"][rb])) < 1e-10 * one["b.speed"][ra].max()
    )


def test_same_run_twice_gives_identical_bits():
    a = simulate(paper_run(3, t_end=2.0))
    b = simulate(paper_run(3, t_end=2.0))
    assert _columns_equal(a, b) is None
    assert [(e.time, e.event, e.phase, e.target) for e in a.events] == [
        (e.time, e.event, e.phase, e.target) for e in b.events
    ]


def test_rhs_is_pure():
    run = paper_run(3)
    pm = PhaseModel(run.system)
    P = build_params(pm)
    y = initial_state_vector(run, pm)
    y[pm.layout.slice("parachute.r_BN_N")] *= 1.0 + 2e-8  # stretch the lines
    mem = _initial_memory(P, 0.0, y, 0.01)
    inputs = [y.copy(), mem.lengths.copy(), mem.points.copy()]
    first = rhs(0.005, y, P, mem)
    second = rhs(0.005, y, P, mem)
    for x1, x2 in zip(first, second, strict=True):
        assert np.array_equal(np.asarray(x1), np.asarray(x2), equal_nan=True)
    for before, now in zip(inputs, [y, mem.lengths, mem.points], strict=True):
        assert np.array_equal(before, now)
    assert np.max(first.tensions) > 0.0  # the lines are taut: the solve did work


def test_quaternions_stay_unit():
    traj = simulate(paper_run(3, t_end=10.0))
    for body in ("parachute", "lander"):
        q = np.column_stack([traj[f"{body}.q_NB[{i}]"] for i in range(4)])
        assert np.max(np.abs(np.linalg.norm(q, axis=1) - 1.0)) < 1e-14


def test_ground_impact_ends_the_run_with_a_partial_trajectory():
    """Where the deck says touchdown is a failure (a landing is LANDED otherwise)."""
    system, init = _drop(altitude=30.0)
    run = dataclasses.replace(time_run(system, init, 100.0, 0.01), touchdown="failure")
    traj = simulate(run)
    assert traj.status is RunStatus.GROUND_IMPACT
    assert "b" in traj.reason and "ground" in traj.reason
    assert traj["time"][-1] < 100.0 and len(traj["time"]) > 10
    assert abs(traj["b.altitude"][-1]) < 1e-6
    g = MARS_PAPER.mu / (MARS_PAPER.r_equator + 15.0) ** 2
    assert traj.events_named("ground")[0].time == pytest.approx(math.sqrt(2 * 30.0 / g), rel=1e-4)


@pytest.mark.parametrize("max_iter", [1, 2])
def test_impossible_equilibrium_point_ends_with_ep_failed(max_iter):
    run = paper_run(2, t_end=5.0)
    system = dataclasses.replace(run.system, solver=SolverOptions(max_iter=max_iter))
    traj = simulate(dataclasses.replace(run, system=system))
    assert traj.status is RunStatus.EP_FAILED
    assert "t = " in traj.reason and "confluence" in traj.reason
    assert nonfinite_columns(traj) == []


def test_ep_failure_reason_reports_the_real_residual():
    """A solve that fails inside an RK stage reports that solve's residual (was 0 N)."""
    run = paper_run(2, t_end=5.0)
    system = dataclasses.replace(run.system, solver=SolverOptions(max_iter=2))
    traj = simulate(dataclasses.replace(run, system=system))
    assert traj.status is RunStatus.EP_FAILED
    residual = float(traj.reason.split("residual ")[1].split(" N")[0])
    assert residual > 1e-6, traj.reason


def test_switch_point_mass_to_equilibrium_starts_from_the_point_masss_motion():
    """Back from a point mass to an equilibrium point: the point's damping-rate memory was
    left from before the point-mass phase (tens of metres and seconds stale), so the first
    solve predicted a point velocity of ~1e5 m/s and the phase began with every line slack
    (tension 0 at stretched lengths).  It must start from the point mass's own motion."""
    run = paper_run(2, t_end=2.4)
    confs = tuple(dataclasses.replace(c, mass=1.0) for c in run.system.confluences)
    phases = (
        Phase("ep", end=Event("time", 1.0)),
        Phase("pm", end=Event("time", 2.0), dt=1e-4, set=(("confluence.model", "point_mass"),)),
        Phase("ep2", end=Event("time", 2.4), set=(("confluence.model", "equilibrium"),)),
    )
    run = dataclasses.replace(
        run, phases=phases, system=dataclasses.replace(run.system, confluences=confs)
    )
    traj = simulate(run)
    assert traj.status.ok, traj.reason
    t, phase = traj["time"], traj["phase"]
    i_pm = np.flatnonzero((np.abs(t - 2.0) < 1e-12) & (phase == "pm"))[0]
    i_ep = np.flatnonzero((np.abs(t - 2.0) < 1e-12) & (phase == "ep2"))[0]
    riser = traj["single_riser.tension"]
    assert traj["single_riser.length"][i_ep] > 1.832  # stretched ...
    # ... so loaded: the massless point passes on what the 1 kg point mass carried (the
    # riser above it held the risers below plus its weight, 3.7 N on Mars)
    assert riser[i_pm] > riser[i_ep] > 0.9 * riser[i_pm]
    assert traj["confluence.ep_iterations"][i_ep] > 0
    # and the phase goes on as an equilibrium point from the start would (within the
    # 1 kg point mass's effect): no snatch or slack spell from a bad first rate
    ref = simulate(paper_run(2, t_end=2.4))
    after = (t >= 2.0) & (phase == "ep2")
    ref_riser = np.interp(t[after], ref["time"], ref["single_riser.tension"])
    assert np.max(np.abs(riser[after] - ref_riser)) < 0.005 * np.max(ref_riser)  # 4e-4 seen
