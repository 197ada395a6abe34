"""Output columns beyond the state: line end points, true peaks, touchdown.

References
----------
* Snatch peak: a linear spring closing at v0 reaches stretch v0 sqrt(mu/k) a quarter
  period after it comes taut (harmonic oscillator, any mechanics text).
* Drag drop: v(t) = v_t tanh(g t / v_t) for quadratic drag from rest in uniform gravity.
* Line end points: rigid-body kinematics, r_P = r_BN_N + dcm_NB(q_NB) r_PB_B, with the
  quaternion-to-DCM formula written out here independently of ``core.kinematics``
  (Diebel, "Representing Attitude", 2006, Eq. 125, scalar first).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from posttraj.cases import paper_run
from posttraj.executive.result import G0, RunStatus
from posttraj.executive.run import simulate
from posttraj.io.results import summarize
from posttraj.model.spec import Body, BodyInitial, ConstantAtmosphere, Planet, System
from posttraj.model.system import RowLayout

from .helpers import time_run, two_body_spring


def _dcm_NB(q):
    """(n, 3, 3) B -> N from scalar-first unit quaternions (n, 4)."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def _vec(traj, name):
    return np.column_stack([traj[f"{name}[{i}]"] for i in range(3)])


def test_line_end_columns_follow_the_attach_points_and_confluence():
    run = paper_run(3, t_end=1.5, output_dt=0.05)
    traj = simulate(run)
    assert traj.status.ok, traj.reason
    bodies = {b.name: b for b in run.system.bodies}
    for ln in run.system.lines:
        for end, ref in (("a", ln.end_a), ("b", ln.end_b)):
            got = _vec(traj, f"{ln.name}.r_end_{end}_N")
            assert traj.units[f"{ln.name}.r_end_{end}_N[0]"]["frame"] == "N"
            body, _, attach = ref.partition(".")
            if body in bodies:
                q = np.column_stack([traj[f"{body}.q_NB[{i}]"] for i in range(4)])
                r_B = np.array(dict(bodies[body].attach)[attach])
                want = _vec(traj, f"{body}.r_BN_N") + _dcm_NB(q) @ r_B
            else:  # a confluence
                want = _vec(traj, f"{ref}.r_CN_N")
            np.testing.assert_allclose(got, want, rtol=0, atol=2e-9)
        # and the distance between the ends is the line's length column
        d = _vec(traj, f"{ln.name}.r_end_b_N") - _vec(traj, f"{ln.name}.r_end_a_N")
        np.testing.assert_allclose(np.linalg.norm(d, axis=1), traj[f"{ln.name}.length"], atol=2e-9)


def test_row_layout_blocks_tile_the_row():
    run = paper_run(3)
    rl = RowLayout.of(run.system)
    pos = 0
    for _, start, size in rl.blocks:
        assert start == pos
        pos += size
    # + peak strain and taut flag per line
    assert rl.width == pos == 1 + 13 * 2 + 2 * 4 + 3 + 2 + 6 * 4 + 4 + 4
    off = rl.offsets
    assert off.line_ends_N == rl.slice("line_ends_N").start and off.width == rl.width


def _snatch(output_dt, dt=1e-3, v0=2.0, l0=1.0, gap=0.2):
    """Two masses, line slack by ``gap``, closing at v0: a snatch (no gravity, no air)."""
    system, init, mu_red, k = two_body_spring(l0=l0, stretch=-gap)
    a, b = init
    init = (a, dataclasses.replace(b, velocity_enu=(0.0, 0.0, v0)))
    return time_run(system, init, 1.0, dt, output_dt=output_dt), mu_red, k, v0, gap


def test_true_peak_tension_and_acceleration_of_a_snatch_match_the_closed_form():
    """Slack line of gap s closing at v0, then a linear spring: x'' = -(k/mu) x, so the
    peak stretch is v0 sqrt(mu/k) at t = s/v0 + (pi/2) sqrt(mu/k), the peak tension
    v0 sqrt(k mu), and body a's peak acceleration T/m_a.  Output every 0.5 s: the rows
    hold none of it, the tracked peaks do."""
    run, mu_red, k, v0, gap = _snatch(output_dt=0.5)
    traj = simulate(run)
    assert traj.status.ok, traj.reason
    T_peak = v0 * np.sqrt(k * mu_red)
    t_peak = gap / v0 + 0.5 * np.pi * np.sqrt(mu_red / k)
    peak = traj.peaks.tension["line"]
    assert peak.value == pytest.approx(T_peak, rel=1e-4)
    assert peak.time == pytest.approx(t_peak, abs=1e-3)
    assert np.max(traj["line.tension"]) < 0.7 * T_peak  # the rows missed it
    acc = traj.peaks.acceleration
    assert acc["a"].value == pytest.approx(T_peak / 1.0, rel=1e-4)  # m_a = 1 kg
    assert acc["b"].value == pytest.approx(T_peak / 3.0, rel=1e-4)
    assert traj.peaks.g_load("a") == pytest.approx(T_peak / G0, rel=1e-4)
    summary = summarize(traj)
    assert summary["lines"]["line"]["peak_tension"] == peak.value
    assert summary["bodies"]["a"]["peak_g_load"] == pytest.approx(T_peak / G0, rel=1e-4)


def test_peaks_do_not_depend_on_output_dt():
    """Issue 10 item 2: identical to 1e-9 relative between output_dt = dt and 10 dt,
    and with output rows between the steps (output_dt = dt / 4)."""
    runs = [paper_run(2, t_end=3.0, output_dt=o) for o in (0.01, 0.1, 0.0025)]
    trajs = [simulate(r) for r in runs]
    sums = [summarize(tr) for tr in trajs]
    ref = sums[0]
    for s in sums[1:]:
        for name, rec in ref["lines"].items():
            assert s["lines"][name]["peak_tension"] == pytest.approx(rec["peak_tension"], rel=1e-9)
            assert s["lines"][name]["peak_tension_time"] == pytest.approx(
                rec["peak_tension_time"], abs=1e-9
            )
        for name, rec in ref["bodies"].items():
            for key in ("peak_acceleration", "peak_dynamic_pressure"):
                assert s["bodies"][name][key] == pytest.approx(rec[key], rel=1e-9)
    # the peak is at least every row's value on the step grid
    for tr in trajs[:2]:
        for name in ref["lines"]:
            assert tr.peaks.tension[name].value >= np.max(tr[f"{name}.tension"])
    # a canopy's load (the sum of its lines' tensions) is a true peak too: the parachute
    # hangs on the single riser alone, so its load peak is that line's, bit for bit
    for s in sums:
        chute = s["canopies"]["parachute"]
        riser = s["lines"]["single_riser"]
        assert (chute["peak_load"], chute["peak_load_time"]) == (
            riser["peak_tension"],
            riser["peak_tension_time"],
        )
    # the lander's line load (three risers) is independent of the rows and bounds them
    loads = [tr.peaks.line_load["lander"] for tr in trajs]
    for p in loads[1:]:
        assert p.value == pytest.approx(loads[0].value, rel=1e-9)
    for tr in trajs:
        rows = sum(tr[f"riser_{i}.tension"] for i in (1, 2, 3))
        assert tr.peaks.line_load["lander"].value >= np.max(rows)


def test_peak_dynamic_pressure_and_acceleration_of_a_drag_drop():
    """Quadratic drag from rest in uniform gravity: v(t) = v_t tanh(g t / v_t), so at
    t_end the dynamic pressure 1/2 rho v^2 and the drag deceleration g (v/v_t)^2 are
    the peaks (both rise monotonically)."""
    g, rho, cd, sref, m = 3.7, 0.02, 1.2, 2.0, 10.0
    planet = Planet(mu=g * 1e10**2, r_equator=1e10, r_polar=1e10)
    body = Body("b", mass=m, dof=3, cd=cd, sref=sref)
    system = System(planet, ConstantAtmosphere(rho), (body,))
    traj = simulate(time_run(system, [BodyInitial("b", altitude=5000.0)], 8.0, 0.01))
    assert traj.status.ok, traj.reason
    v_t = np.sqrt(2 * m * g / (rho * cd * sref))
    v = v_t * np.tanh(g * 8.0 / v_t)
    # 1e-5: gravity falls by 2 h / R = 1e-6 over the 5 km above this planet's surface
    assert traj.peaks.dynamic_pressure["b"].value == pytest.approx(0.5 * rho * v * v, rel=1e-5)
    assert traj.peaks.dynamic_pressure["b"].time == pytest.approx(8.0)
    assert traj.peaks.acceleration["b"].value == pytest.approx(g * (v / v_t) ** 2, rel=1e-5)


@pytest.mark.parametrize("deck", ["mars_dgb_aero.deck", "case3_montecarlo.deck"])
def test_peak_dynamic_pressure_is_the_columns_quantity(deck):
    """A body's peak dynamic pressure is 1/2 rho V^2 at its CG, the quantity of its
    ``dynamic_pressure`` column, for a body with coefficient tables too (whose forces see
    the moment reference point's velocity: its peak was taken there, 1.3e-4 below the
    column's maximum): with a row at every step the peak is the column's maximum, bit for
    bit, at that row's time."""
    import dataclasses
    from pathlib import Path

    from posttraj.deck.load import load_deck

    path = Path(__file__).resolve().parents[2] / "decks" / deck
    run = load_deck(path, overrides=("phase.descent.value=3.0", "run.t_max=4.0")).run
    run = dataclasses.replace(run, output_dt=run.dt)
    run = dataclasses.replace(
        run, phases=tuple(dataclasses.replace(p, output_dt=None) for p in run.phases)
    )
    traj = simulate(run)
    assert traj.status.ok, traj.reason
    assert traj.peaks.dynamic_pressure
    for body, peak in traj.peaks.dynamic_pressure.items():
        col = traj[f"{body}.dynamic_pressure"]
        i = int(np.argmax(col))
        assert peak.value == col[i] and peak.time == traj.time[i], body


def _canopy_run(deck, phase, output_dt):
    """The first 8 s of a bundled canopy deck, every phase at the run's step, rows every
    ``output_dt`` [s] (None: a row at every step)."""
    from pathlib import Path

    from posttraj.deck.load import load_deck

    path = Path(__file__).resolve().parents[2] / "decks" / deck
    run = load_deck(path, overrides=(f"phase.{phase}.value=8.0", "run.t_max=8.0")).run
    run = dataclasses.replace(run, output_dt=output_dt or run.dt)
    return dataclasses.replace(
        run, phases=tuple(dataclasses.replace(p, output_dt=None, dt=None) for p in run.phases)
    )


def _row_loads(traj, canopies):
    """Each canopy's load at the rows, the sum of its lines' tension columns [N]."""
    out = {}
    for name in canopies:
        lines = [
            ln["name"]
            for ln in traj.meta["lines"]
            if name in (ln["end_a"].partition(".")[0], ln["end_b"].partition(".")[0])
        ]
        out[name] = sum((traj[f"{ln}.tension"] for ln in lines), np.zeros(len(traj.time)))
    return out


@pytest.mark.parametrize(
    "deck, phase", [("cluster_3mains.deck", "inflation"), ("earth_droptest.deck", "deployment")]
)
def test_canopy_total_load_and_drag_peaks_come_from_every_step(deck, phase):
    """The canopies' total load, each canopy's share of it at its peak and each canopy's
    peak drag come from every step and event (they were the output rows' maxima: the
    cluster's total 2.2 % and the drop test's 6.2 % low with rows every 0.25 s).  With a
    row at every step they are the rows' largest sums and columns' maxima, or the maxima
    between those rows (core.integrate._refine_peaks: within a step of the row and a
    fraction of (omega dt)^2 above it); with rows every 0.25 s they are the same numbers,
    above what the rows show."""
    from posttraj.io.results import canopy_summary

    fine = simulate(_canopy_run(deck, phase, None))
    coarse = simulate(_canopy_run(deck, phase, 0.25))
    assert fine.status == coarse.status == RunStatus.MAX_TIME  # stopped at 8 s, no failure
    cs_fine, cs_coarse = canopy_summary(fine), canopy_summary(coarse)
    canopies = [k for k in cs_fine if k != "total"]
    assert canopies
    loads = _row_loads(fine, canopies)
    total = sum(loads.values(), np.zeros(len(fine.time)))
    i = int(np.argmax(total))
    step = float(np.max(np.diff(fine.time)))
    assert total[i] <= cs_fine["total"]["peak_load"] <= total[i] * (1 + 1e-3)
    assert abs(cs_fine["total"]["peak_load_time"] - fine.time[i]) <= step
    for name in canopies:
        share = loads[name][i] / total[i]
        assert cs_fine[name]["load_share_at_total_peak"] == pytest.approx(share, rel=1e-3)
        drag = fine[f"{name}.drag"]
        j = int(np.argmax(drag))
        assert drag[j] * (1 - 1e-12) <= cs_fine[name]["peak_drag"] <= drag[j] * (1 + 1e-3)
        assert abs(cs_fine[name]["peak_drag_time"] - fine.time[j]) <= step
    # the output grid changes the rows, never the peaks
    for name in [*canopies, "total"]:
        assert cs_coarse[name] == cs_fine[name] | {"final_load": cs_coarse[name]["final_load"]}
    coarse_total = sum(_row_loads(coarse, canopies).values(), np.zeros(len(coarse.time)))
    assert np.max(coarse_total) < cs_coarse["total"]["peak_load"]
