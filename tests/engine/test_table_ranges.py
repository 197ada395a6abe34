"""Leaving a table's range is an event and a warning; strict makes it a failure
(issue 10 item 6).

Reference: free fall from rest in uniform gravity reaches h0 - d at t = sqrt(2 d / g).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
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


# --- coefficient tables (issue 12 item 1: range events as for the other tables) --------
def _aero_body(name, dof, alpha, mach, **kw):
    n = len(alpha) * len(mach)
    return Body(
        name,
        mass=10.0,
        dof=dof,
        sref=1.0,
        lref=1.0,
        aero_alpha=tuple(alpha),
        aero_mach=tuple(mach),
        ca=(1.0,) * n,
        cn=(0.0,) * n,
        cm=(0.0,) * n,
        **({"inertia": (4.0, 0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0, 5.0)} if dof == 6 else {}),
        **kw,
    )


def test_leaving_the_coefficient_tables_alpha_range():
    """A torque-free body spinning at w = 0.1 rad/s about y_B while it coasts along its
    initial +x_B (no gravity, no air load) has alpha_t = w t exactly, so it leaves a
    0..0.5 rad table at t = 5 s (linear between rows: exact for a linear alpha_t)."""
    from posttraj.model.spec import ConstantAtmosphere

    from .helpers import VACUUM_SMALL

    body = _aero_body("cap", 6, (0.0, 0.25, 0.5), (0.0,))
    system = System(VACUUM_SMALL, ConstantAtmosphere(0.0, speed_of_sound=300.0), (body,))
    init = BodyInitial("cap", altitude=1000.0, velocity_enu=(0.0, 0.0, 50.0), omega_B=(0, 0.1, 0))
    traj = simulate(time_run(system, [init], 8.0, 0.01, output_dt=0.1))
    assert traj.status is RunStatus.COMPLETED, traj.reason
    (ex,) = [e for e in traj.events if e.event == "cap.coefficients_range"]
    assert ex.time == pytest.approx(5.0, abs=1e-9) and ex.value == 0.5
    (w,) = traj.warnings
    assert "coefficients table's alpha_total range" in w and "28.6479 deg" in w
    strict = simulate(dataclasses.replace(time_run(system, [init], 8.0, 0.01), strict=True))
    assert strict.status is RunStatus.TABLE_RANGE and "alpha_total" in strict.reason


def test_leaving_the_coefficient_tables_mach_range_and_a_point_mass_alpha():
    """Free fall from rest (no air load, speed of sound 10 m/s): Mach = g t / 10 starts
    below a 0.5..2 table (an exit at the start) and leaves it at t = 20 / g; a 3DOF body
    flies at alpha_t = 0, outside a table from 0.1 rad (an exit at the start)."""
    from posttraj.model.spec import ConstantAtmosphere

    fast = _aero_body("fast", 3, (0.0, 0.2), (0.5, 1.0, 2.0))
    tilted = _aero_body("tilted", 3, (0.1, 0.3), (0.0,))
    system = System(FLAT, ConstantAtmosphere(0.0, speed_of_sound=10.0), (fast, tilted))
    inits = [BodyInitial("fast", altitude=1000.0), BodyInitial("tilted", altitude=1000.0)]
    traj = simulate(time_run(system, inits, 8.0, 0.01, output_dt=0.1))
    assert traj.status is RunStatus.COMPLETED, traj.reason
    # g at the start altitude (inverse square: 2e-7 below G at 1000 m); over the 54 m of
    # fall g changes by a further 1e-8 relative, so the speed is g0 t to ~1e-8
    g0 = G * (1e10 / (1e10 + 1000.0)) ** 2
    np.testing.assert_allclose(traj["fast.aero_mach"], g0 * traj.time / 10.0, rtol=3e-8)
    np.testing.assert_array_equal(traj["fast.aero_mach"], traj["fast.speed"] / 10.0)
    got = [
        (e.target, e.time, e.value) for e in traj.events if e.event.endswith(".coefficients_range")
    ]
    assert got[0] == ("fast", 0.0, 0.5) and got[1] == ("tilted", 0.0, 0.1)
    assert got[2][0] == "fast" and got[2][2] == 2.0
    assert got[2][1] == pytest.approx(20.0 / g0, rel=3e-8)
    assert len(got) == 3
    # check says so beforehand for the 3DOF body, not for the one whose grid holds 0
    from posttraj.executive.ranges import initial_range_warnings

    (warning,) = initial_range_warnings(time_run(system, inits, 8.0, 0.01))
    assert warning.startswith("tilted is a 3DOF body") and "[5.72958, 17.1887] deg" in warning


def test_landing_at_a_tables_lower_end_is_not_leaving_it():
    """A located ground event puts a body at altitude ~ -1e-9 m on Earth (rounding of
    positions at the planet's radius): landing on a table that starts at the ground must
    not be an exit (a strict drop test failed TABLE_RANGE at its touchdown)."""
    from posttraj.executive.ranges import altitude_tolerance, range_exits

    earth = Planet(mu=3.986004418e14, r_equator=6378137.0, r_polar=6356752.3142)
    table = TabulatedAtmosphere(altitude=(0.0, 1000.0), density=(1.2, 1.1))
    system = System(earth, table, (Body("b", mass=10.0, dof=3),))
    columns = {
        "time": np.array([0.0, 1.0, 1.5]),
        "phase": np.array(["p"] * 3),
        "b.altitude": np.array([20.0, 5.0, -9.313225746154785e-10]),  # a real touchdown row
    }
    assert range_exits(system, columns) == []
    columns["b.altitude"] = np.array([20.0, 5.0, -1e-3])  # a millimetre below: an exit
    (exit_,) = range_exits(system, columns)
    assert exit_.bound == 0.0 and 1.0 < exit_.time < 1.5
    assert 1e-9 < altitude_tolerance(earth.r_equator) <= 1e-6
    # end to end: a strict drop landing at the table's lower end is LANDED, no warning
    run = time_run(system, [BodyInitial("b", altitude=20.0)], 5.0, 0.01)
    traj = simulate(dataclasses.replace(run, strict=True))
    assert traj.status is RunStatus.LANDED and not traj.warnings, traj.reason
