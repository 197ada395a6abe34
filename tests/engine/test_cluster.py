"""Cluster of three mains on one riser confluence (decks/cluster_3mains.deck).

Symmetry: three identical canopies placed at 120 deg about the vertical, falling
vertically over a non-rotating planet, carry equal loads.  Steady descent: the
cluster's total riser load equals that of the single-canopy equivalent (one canopy of
three times the mass and drag area, three times the riser stiffness), and both equal
the force balance of the capsule, T = m_c g - 1/2 rho V^2 CdS_c, with V from the
balance of the whole system, (sum m g) = 1/2 rho V^2 (sum CdS).
"""

from __future__ import annotations

import dataclasses as dc
from pathlib import Path

import numpy as np
import pytest

from posttraj.deck.load import load_deck
from posttraj.executive.run import simulate
from posttraj.io.results import summarize
from posttraj.model.spec import ConstantAtmosphere, Event, Phase

DECK = Path(__file__).resolve().parents[2] / "decks" / "cluster_3mains.deck"
RHO = 1.225
T_END = 60.0


@pytest.fixture(scope="module")
def cluster_and_single():
    """(cluster, single-equivalent) runs, constant density, no rotation or J2, at
    latitude 0 / longitude 0 (where the deck's north-south mirror symmetry is exact in
    floating point: ENU north is +z of N)."""
    run = load_deck(DECK).run
    s = run.system
    system = dc.replace(
        s,
        planet=dc.replace(s.planet, omega=0.0, j2=0.0),
        atmosphere=ConstantAtmosphere(RHO, speed_of_sound=340.0),
    )
    inits = tuple(
        dc.replace(bi, latitude=0.0, longitude=0.0) if bi.name == "capsule" else bi
        for bi in run.initial.bodies
    )
    phases = (
        Phase("inflation", end=Event("phase_time", 30.0)),
        Phase("descent", dt=0.01, output_dt=0.1, end=Event("time", T_END)),
    )
    cluster = dc.replace(
        run,
        system=system,
        initial=dc.replace(run.initial, bodies=inits),
        phases=phases,
        t_max=T_END + 10,
    )
    bodies = {b.name: b for b in system.bodies}
    main = dc.replace(
        bodies["main_1"], mass=3 * bodies["main_1"].mass, sref=3 * bodies["main_1"].sref
    )
    lines = tuple(
        dc.replace(ln, k=3 * ln.k, c=3 * ln.c) if ln.name == "riser_1" else ln
        for ln in system.lines
        if ln.name not in ("riser_2", "riser_3")
    )
    can = system.canopies[0]
    can = dc.replace(
        can,
        cds_initial=3 * can.cds_initial,
        stages=tuple(
            dc.replace(st, cds=None if st.cds is None else 3 * st.cds) for st in can.stages
        ),
    )
    up = inits[1].offset_enu
    single_inits = (
        inits[0] if inits[0].name == "capsule" else next(b for b in inits if b.name == "capsule"),
        dc.replace(
            next(b for b in inits if b.name == "main_1"),
            offset_enu=(
                0.0,
                0.0,
                4.098076211353316 + np.hypot(np.hypot(*up[:2]), up[2] - 4.098076211353316),
            ),
        ),
    )
    single = dc.replace(
        cluster,
        system=dc.replace(system, bodies=(main, bodies["capsule"]), lines=lines, canopies=(can,)),
        initial=dc.replace(run.initial, bodies=single_inits),
    )
    return simulate(cluster), simulate(single), system


@pytest.mark.validation
def test_symmetric_canopies_share_the_load_equally(cluster_and_single):
    traj, _, system = cluster_and_single
    assert traj.status.ok, traj.reason
    loads = np.array([traj[f"riser_{i}.tension"] for i in (1, 2, 3)])
    total = loads.sum(axis=0)
    loaded = total > 1e3
    assert loaded.sum() > 500
    # Rows in a damping ramp (a line stretched by less than the solver's damping_onset,
    # 1e-5 m: T = k x + c L_dot x / onset, so dT/dL = T / x ~ 5e7 N/m) resolve the load
    # only to dT/dL times the float64 resolution of the confluence's solved position:
    # the Newton solve stops at a few ulp of its local coordinates (~45 m from the
    # local origin, the first canopy), and the 120 deg rotation of main_1 onto main_2 is
    # not exact in floating point (main_2 and main_3, mirror images, agree exactly).
    # There, |T_i - T_mean| is bounded by T_i / x_i * 64 ulp(L) (the solver's stall
    # resolution, core/confluence.solve_ep_into; measured 8 ulp, 2.7e-6 N on 482 N at the
    # bdf2 scheme's stepped-onto ramp-end row); 1e-9 of the load would be 1.4 ulp.
    onset = system.solver.damping_onset
    x = {
        ln.name: traj[f"{ln.name}.strain"] * ln.l0
        for ln in system.lines
        if ln.name.startswith(("riser", "leg"))
    }
    in_ramp = np.zeros_like(loaded)
    for xs in x.values():
        in_ramp |= (xs > 0.0) & (xs <= onset * (1.0 + 1e-6))
    resolved = loaded & ~in_ramp
    assert resolved.sum() > 500 and (loaded & in_ramp).sum() >= 1
    share = loads[:, resolved] / total[resolved]
    assert np.max(np.abs(share - 1.0 / 3.0)) < 1e-9
    ramp = loaded & in_ramp
    ulp_l = 64.0 * np.finfo(float).eps * traj["riser_1.length"][ramp]
    for i in (1, 2, 3):
        bound = loads[i - 1, ramp] / x[f"riser_{i}"][ramp] * ulp_l
        assert np.all(np.abs(loads[i - 1, ramp] - loads[:, ramp].mean(axis=0)) <= bound)
    # the three line stretches are one event time; the summary gives the shares
    stretch = {e.time for e in traj.events if e.event.endswith(".line_stretch")}
    assert len(stretch) == 1
    summary = summarize(traj)["canopies"]
    for i in (1, 2, 3):
        rec = summary[f"main_{i}"]
        assert abs(rec["load_share_final"] - 1.0 / 3.0) < 1e-9
        assert abs(rec["load_share_at_total_peak"] - 1.0 / 3.0) < 1e-9
        assert rec["disreef_times"] == {
            "reef_2": rec["line_stretch_time"] + 10.0,
            "full": rec["line_stretch_time"] + 16.0,
        }
    assert abs(summary["total"]["final_load"] - total[-1]) < 1e-9 * total[-1]


def _steady_load(traj, system, names):
    """Capsule force balance at the last row, T = m_c (g - a) - 1/2 rho V^2 CdS_c with
    the run's V and its (tiny: g grows as it descends) acceleration a, and the speed of
    the whole system's balance (sum m g) = 1/2 rho V^2 (sum CdS)."""
    mu = system.planet.mu
    bodies = {b.name: b for b in system.bodies}

    def g(name):
        r = np.array([traj[f"{name}.r_BN_N[{a}]"][-1] for a in range(3)])
        return mu / np.dot(r, r)

    weight = sum(bodies[n].mass * g(n) for n in names)
    cds = sum(bodies[n].cd * bodies[n].sref for n in names)
    v_balance = np.sqrt(2.0 * weight / (RHO * cds))
    speed = traj["capsule.speed"]
    accel = (speed[-1] - speed[-11]) / (traj.time[-1] - traj.time[-11])
    cap = bodies["capsule"]
    load = cap.mass * (g("capsule") - accel) - 0.5 * RHO * speed[-1] ** 2 * cap.cd * cap.sref
    return load, v_balance


@pytest.mark.validation
def test_cluster_total_equals_single_canopy_equivalent_at_steady_descent(cluster_and_single):
    cluster, single, system = cluster_and_single
    assert single.status.ok, single.reason
    total = sum(cluster[f"riser_{i}.tension"][-1] for i in (1, 2, 3))
    alone = single["riser_1.tension"][-1]
    assert abs(total / alone - 1.0) < 1e-6
    want, v = _steady_load(cluster, system, ("capsule", "main_1", "main_2", "main_3"))
    assert abs(total / want - 1.0) < 1e-6
    assert abs(cluster["capsule.speed"][-1] / v - 1.0) < 1e-6
    s_sys = dc.replace(
        system,
        bodies=tuple(b for b in system.bodies if b.name in ("capsule",))
        + (
            dc.replace(
                next(b for b in system.bodies if b.name == "main_1"), mass=360.0, sref=3 * 984.2
            ),
        ),
    )
    want1, v1 = _steady_load(single, s_sys, ("capsule", "main_1"))
    assert abs(alone / want1 - 1.0) < 1e-6 and abs(single["capsule.speed"][-1] / v1 - 1.0) < 1e-6
