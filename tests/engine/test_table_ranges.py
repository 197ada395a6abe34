"""Leaving a table's range is an event and a warning; strict makes it a failure
(issue 10 item 6).

Reference: free fall from rest in uniform gravity reaches h0 - d at t = sqrt(2 d / g).
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from posttraj.executive.result import RunStatus
from posttraj.executive.run import simulate
from posttraj.io.results import summarize
from posttraj.model.spec import Body, BodyInitial, Planet, System, TabulatedAtmosphere

from .helpers import time_run

G = 3.7
FLAT = Planet(mu=G * 1e10**2, r_equator=1e10, r_polar=1e10)
# a table from 200 m to 1000 m (the body has no drag: the density does not matter)
TABLE = TabulatedAtmosphere(altitude=(200.0, 600.0, 1000.0), density=(0.02, 0.015, 0.01))


def _fall(h0, t_end=20.0, **run_fields):
    system = System(FLAT, TABLE, (Body("b", mass=10.0, dof=3),))
    run = time_run(system, [BodyInitial("b", altitude=h0)], t_end, 0.01)
    return dataclasses.replace(run, **run_fields)


def test_leaving_the_atmosphere_table_is_an_event_and_a_warning():
    traj = simulate(_fall(800.0))
    assert traj.status is RunStatus.COMPLETED, traj.reason
    exits = [e for e in traj.events if e.event == "b.atmosphere_range"]
    assert len(exits) == 1
    assert exits[0].time == pytest.approx(math.sqrt(2 * 600.0 / G), abs=1e-5)
    assert exits[0].value == 200.0 and exits[0].target == "b"
    summary = summarize(traj)
    assert len(summary["warnings"]) == 1 and "atmosphere table" in summary["warnings"][0]
    assert traj.events[-1].event == "run_end"  # events stay in time order, run_end last
    times = [e.time for e in traj.events]
    assert times == sorted(times)


def test_a_start_outside_the_table_is_reported_at_the_start():
    traj = simulate(_fall(1500.0, t_end=1.0))
    exits = [e for e in traj.events if e.event == "b.atmosphere_range"]
    assert [(e.time, e.value) for e in exits] == [(0.0, 1000.0)]


def test_strict_makes_leaving_a_table_a_failure():
    traj = simulate(_fall(800.0, strict=True))
    assert traj.status is RunStatus.TABLE_RANGE and not traj.status.ok
    assert "atmosphere table" in traj.reason
    inside = simulate(_fall(800.0, t_end=2.0, strict=True))  # stays within 200..1000 m
    assert inside.status is RunStatus.COMPLETED and not inside.warnings


def test_check_warns_of_an_initial_state_outside_a_table():
    from posttraj.executive.ranges import initial_range_warnings

    (warning,) = initial_range_warnings(_fall(1500.0))
    assert "b starts at altitude 1500 m" in warning and "atmosphere" in warning
    assert initial_range_warnings(_fall(800.0)) == []


def _pitch(alpha_hi_deg, aero_mach=(), sound=None, strict=False, t_end=1.0):
    """Force-free body flying up its +x axis at 50 m/s, pitched 2 deg, trimming at 4 deg
    with a Cm table linear in alpha on [0, alpha_hi]: I theta'' = q S L Cm_a (theta - trim)
    while inside, so alpha(t) = trim - 2 deg cos(w t), w = sqrt(-q S L Cm_a / I)."""
    import numpy as np

    from posttraj.model.spec import (
        ConstantAtmosphere,
        Event,
        InitialState,
        Phase,
        RunSpec,
        inertia_tensor,
    )

    trim, cm_a = np.radians(4.0), -0.5
    alpha = np.radians([0.0, alpha_hi_deg])
    n_m = max(1, len(aero_mach))
    cm = tuple(np.repeat(cm_a * (alpha - trim), n_m))
    body = Body(
        "b",
        mass=10.0,
        inertia=inertia_tensor((10.0, 20.0, 20.0)),
        sref=1.0,
        lref=1.0,
        aero_alpha=tuple(alpha),
        aero_mach=tuple(aero_mach),
        ca=(0.0,) * len(cm),
        cn=(0.0,) * len(cm),
        cm=cm,
    )
    vacuum = Planet(mu=1e-20, r_equator=1.0, r_polar=1.0)
    system = System(vacuum, ConstantAtmosphere(1.0, speed_of_sound=sound), (body,))
    init = BodyInitial(
        "b", altitude=1000.0, velocity_enu=(0.0, 0.0, 50.0), euler=(0.0, np.radians(2.0), 0.0)
    )
    run = RunSpec(
        system,
        InitialState(bodies=(init,)),
        (Phase("fly", end=Event("time", t_end)),),
        t_max=t_end + 1,
        dt=1e-3,
        output_dt=1e-3,
        strict=strict,
    )
    w = math.sqrt(0.5 * 1.0 * 50.0**2 * 1.0 * 1.0 * -cm_a / 20.0)
    return run, w


def test_leaving_a_coefficient_tables_alpha_range_is_an_event_at_the_analytic_time():
    """alpha = 4 - 2 cos(w t) deg reaches the table's 5 deg end at w t = 2 pi / 3."""
    import numpy as np

    run, w = _pitch(5.0)
    traj = simulate(run)
    assert traj.status is RunStatus.COMPLETED, traj.reason
    exits = [e for e in traj.events if e.event == "b.coefficients_range"]
    assert exits, [e.event for e in traj.events]
    assert exits[0].time == pytest.approx(2.0 * math.pi / 3.0 / w, abs=1e-5)
    assert exits[0].value == pytest.approx(np.radians(5.0), rel=1e-12)
    (warning,) = summarize(traj)["warnings"][:1]
    assert "coefficients table's alpha_total range" in warning and "(5 deg)" in warning
    inside, _ = _pitch(30.0)  # the swing (2..6 deg) stays inside a 0..30 deg table
    assert not simulate(inside).warnings


def test_coefficient_table_mach_range_and_strict():
    # 50 m/s in air with a 340 m/s speed of sound is Mach 0.147, below a 0.2..0.8 table
    run, _ = _pitch(30.0, aero_mach=(0.2, 0.8), sound=340.0, t_end=0.1)
    traj = simulate(run)
    exits = [e for e in traj.events if e.event == "b.coefficients_range"]
    assert [(e.time, e.value) for e in exits] == [(0.0, 0.2)]
    strict = simulate(dataclasses.replace(run, strict=True))
    assert strict.status is RunStatus.TABLE_RANGE and "coefficients table" in strict.reason
