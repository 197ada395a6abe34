"""The largest swing angle and total angle of attack of a 6DOF body come from every
integration step (``core.integrate._track_angles``), not from the output rows, and an
excursion beyond a coefficient table's largest angle between two rows is still an exit.

References: the analytic pitch oscillation of ``test_table_ranges._pitch`` (a force-free
body flying up its +x axis: alpha(t) = swing(t) = 4 - 2 cos(w t) deg, largest 6 deg at
t = pi / w), the rows of the same run with a row at every step, and the geodetic
latitude of the ellipsoid (the bound the swing's shortcut relies on)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from posttraj.core.integrate import SWING_TOL, swing_margin
from posttraj.core.planet import P_from_geodetic, up_N
from posttraj.executive.result import RunStatus
from posttraj.executive.run import simulate
from posttraj.io.results import summarize
from posttraj.model.spec import BodyInitial, InitialState, Planet

from .test_table_ranges import _pitch

MARS = Planet(mu=1e-20, r_equator=3396190.0, r_polar=3376200.0)


def _oblate_pitch(alpha_hi_deg, output_dt, strict=False):
    """The pitch run at geodetic latitude 45 deg of a Mars-sized ellipsoid (there the local
    up is 0.19 deg from the geocentric direction), flying up its local vertical."""
    run, w = _pitch(alpha_hi_deg, strict=strict)
    (init,) = run.initial.bodies
    init = dataclasses.replace(init, latitude=math.radians(45.0), longitude=0.3)
    system = dataclasses.replace(run.system, planet=MARS)
    run = dataclasses.replace(
        run, system=system, initial=InitialState(bodies=(init,)), output_dt=output_dt
    )
    return run, w


@pytest.fixture(scope="module")
def pitch_runs():
    fine, w = _oblate_pitch(7.0, 1e-3)  # a row at every step
    coarse, _ = _oblate_pitch(7.0, 0.25)
    return w, simulate(fine), simulate(coarse)


def test_swing_margin_bounds_the_angle_between_geodetic_and_geocentric_up():
    """Angle between up_N(lat, lon) and r / |r| over latitudes, on Mars and Earth: at most
    half the point's margin at and above the surface (tight near 45 deg), within it 5 km
    below."""
    rng = np.random.default_rng(7)
    for r_eq, r_pol in ((3396190.0, 3376200.0), (6378137.0, 6356752.314245)):
        tight = 0.0
        lats = np.concatenate([rng.uniform(-np.pi / 2, np.pi / 2, 400), [np.pi / 4, 0.0]])
        for lat in lats:
            for alt in (-5e3, 0.0, 1e4, 2e6):
                lon = rng.uniform(-np.pi, np.pi)
                r = P_from_geodetic(lat, lon, alt, r_eq, r_pol)
                up = np.array(up_N(lat, lon, 0.0, 0.0))
                u = r / np.linalg.norm(r)
                angle = float(np.arctan2(np.linalg.norm(np.cross(up, u)), up @ u))
                sc = abs(r[2]) * np.hypot(r[0], r[1]) / (r @ r)
                margin = swing_margin(r_eq, r_pol, sc)
                assert angle <= (margin if alt < 0 else margin / 2), (lat, alt)
                if alt == 0.0 and lat == np.pi / 4:
                    tight = angle / ((margin - 1e-12) / 2)
        assert tight > 0.99


def test_swing_and_alpha_peaks_are_the_rows_maxima_with_a_row_at_every_step(pitch_runs):
    """The angle of attack bit for bit; the swing a row's own value, within SWING_TOL of
    the rows' largest (a step that cannot beat the peak by more skips its latitude)."""
    _, fine, _ = pitch_runs
    t = fine.time
    x = fine.columns["b.alpha_total"]
    i = int(np.argmax(x))
    peak = fine.peaks.alpha_total["b"]
    assert peak.value == x[i] and peak.time == t[i]
    x = fine.columns["b.swing_angle"]
    peak = fine.peaks.swing["b"]
    (at,) = np.flatnonzero(t == peak.time)
    assert x[at] == peak.value and 0.0 <= x.max() - peak.value <= SWING_TOL


def test_swing_and_alpha_peaks_do_not_depend_on_output_dt(pitch_runs):
    w, fine, coarse = pitch_runs
    s_fine, s_coarse = summarize(fine)["bodies"]["b"], summarize(coarse)["bodies"]["b"]
    for key in ("max_swing_deg", "max_alpha_total_deg", "max_alpha_total_time"):
        assert s_coarse[key] == s_fine[key], key
    # the analytic largest angle, 6 deg at t = pi / w (a step within dt / 2 of it)
    assert s_fine["max_alpha_total_deg"] == pytest.approx(6.0, abs=1e-4)
    assert s_fine["max_swing_deg"] == pytest.approx(6.0, abs=1e-4)
    assert s_fine["max_alpha_total_time"] == pytest.approx(math.pi / w, abs=0.6e-3)
    # the rows every 0.25 s alone would say 5.87 deg
    for name in ("swing_angle", "alpha_total"):
        rows = np.degrees(coarse.columns[f"b.{name}"]).max()
        assert rows < 5.9 < s_coarse["max_alpha_total_deg"], name


def test_an_excursion_beyond_the_tables_alpha_between_rows_is_an_exit():
    """alpha beyond the table's 5.9 deg for ~0.11 s around t = pi / w, between the rows at
    0.5 and 0.75 s: an exit with a warning, and a strict run fails."""
    run, w = _oblate_pitch(5.9, 0.25)
    traj = simulate(run)
    rows = np.degrees(traj.columns["b.alpha_total"])
    assert rows.max() < 5.9  # no row sees it
    (exit_,) = [e for e in traj.events if e.event == "b.coefficients_range"]
    assert exit_.value == pytest.approx(math.radians(5.9), rel=1e-12)
    assert abs(exit_.time - math.pi / w) < 0.06
    (warning,) = summarize(traj)["warnings"]
    assert "between output rows" in warning and "alpha_total" in warning
    assert traj.status is RunStatus.COMPLETED
    strict = simulate(dataclasses.replace(run, strict=True))
    assert strict.status is RunStatus.TABLE_RANGE and "between output rows" in strict.reason
    # with a row at every step the rows see the exit themselves, at its crossing
    every = simulate(dataclasses.replace(run, output_dt=run.dt))
    (crossing,) = [e for e in every.events if e.event == "b.coefficients_range"]
    assert crossing.time < exit_.time


def _toss(output_dt, strict=False):
    """A drag-free 3DOF body (a CD(Mach) table of zeros from Mach 0.02) thrown up at 50 m/s:
    its Mach number 0.147 - g t / 340 falls through 0.02 at t = (50 - 6.8) / g and to 0 at
    the apex t = 50 / g, between the rows every 2 s."""
    from posttraj.model.spec import (
        Body,
        ConstantAtmosphere,
        Event,
        Phase,
        RunSpec,
        System,
    )

    body = Body("b", mass=1.0, dof=3, sref=1.0, cd_mach=(0.02, 2.0), cd_values=(0.0, 0.0))
    planet = Planet(mu=3.986004418e14, r_equator=6378137.0, r_polar=6378137.0)
    system = System(planet, ConstantAtmosphere(1.2, speed_of_sound=340.0), (body,))
    init = BodyInitial("b", altitude=1000.0, velocity_enu=(0.0, 0.0, 50.0))
    run = RunSpec(
        system,
        InitialState(bodies=(init,)),
        (Phase("toss", end=Event("time", 10.0)),),
        t_max=11.0,
        dt=0.01,
        output_dt=output_dt,
        strict=strict,
    )
    g = planet.mu / (planet.r_equator + 1000.0) ** 2
    return run, g


def test_a_mach_number_below_the_table_between_rows_is_an_exit():
    run, g = _toss(2.0)
    traj = simulate(run)
    assert np.all(traj.columns["b.mach"] > 0.02)  # no row sees it
    (exit_,) = [e for e in traj.events if e.event == "b.aero_range"]
    assert exit_.value == 0.02
    assert exit_.time == pytest.approx(50.0 / g, abs=0.02)  # the step nearest the apex
    (warning,) = summarize(traj)["warnings"]
    assert "between output rows" in warning and "mach" in warning
    strict = simulate(_toss(2.0, strict=True)[0])
    assert strict.status is RunStatus.TABLE_RANGE
    every = simulate(_toss(0.01)[0])  # the rows find the crossing themselves
    (crossing,) = [e for e in every.events if e.event == "b.aero_range"]
    assert crossing.time == pytest.approx((50.0 - 0.02 * 340.0) / g, abs=1e-3)


# --- altitude tables: an excursion beyond an end between two output rows -------------
def _ballistic(system, init, t_end, output_dt, strict=False):
    from posttraj.model.spec import Event, Phase, RunSpec

    return RunSpec(
        system,
        InitialState(bodies=(init,)),
        (Phase("fly", end=Event("time", t_end)),),
        t_max=t_end + 1.0,
        dt=0.01,
        output_dt=output_dt,
        strict=strict,
    )


def test_an_altitude_above_the_tables_top_between_rows_is_an_exit():
    """A drag-free body thrown up at 50 m/s from 1000 m on the rotating WGS-84 ellipsoid
    (45 deg latitude) peaks near 1000 + 50^2 / (2 g) = 1127.5 m at 50 / g, above a table
    ending at 1100 m between the rows at 0 and 8 s (1086 m): an exit at the apex step.
    With a row at every step the peak is the altitude column's largest value, bit for
    bit, and the rows find the crossing themselves."""
    from posttraj.model.spec import Body, System, TabulatedAtmosphere

    planet = Planet(mu=3.986004418e14, r_equator=6378137.0, r_polar=6356752.3142, omega=7.292115e-5)
    table = TabulatedAtmosphere(altitude=(0.0, 1100.0), density=(1.2, 1.1))
    system = System(planet, table, (Body("b", mass=1.0, dof=3),))
    init = BodyInitial(
        "b", altitude=1000.0, latitude=math.radians(45.0), velocity_enu=(0.0, 0.0, 50.0)
    )
    g = 9.806  # about 45 deg latitude, 1 km up
    traj = simulate(_ballistic(system, init, 8.0, 8.0))
    assert np.all(traj.columns["b.altitude"] < 1100.0)  # no row sees it
    (exit_,) = [e for e in traj.events if e.event == "b.atmosphere_range"]
    assert exit_.value == 1100.0 and exit_.time == pytest.approx(50.0 / g, abs=0.02)
    peak = traj.peaks.altitude_high["b"]
    assert peak.value == pytest.approx(1000.0 + 50.0**2 / (2 * g), abs=0.3)
    (warning,) = summarize(traj)["warnings"]
    assert "between output rows" in warning and "altitude" in warning
    strict = simulate(_ballistic(system, init, 8.0, 8.0, strict=True))
    assert strict.status is RunStatus.TABLE_RANGE
    every = simulate(_ballistic(system, init, 8.0, 0.01))
    alt = every.columns["b.altitude"]
    i = int(np.argmax(alt))
    assert every.peaks.altitude_high["b"].value == alt[i]
    assert every.peaks.altitude_high["b"].time == every.columns["time"][i]
    assert every.peaks.altitude_high["b"].value == peak.value  # the same steps
    (crossing,) = [e for e in every.events if e.event == "b.atmosphere_range"]
    assert crossing.time < exit_.time and crossing.time == pytest.approx(
        (50.0 - math.sqrt(50.0**2 - 2 * g * 100.0)) / g, abs=0.01
    )
    # a table from 1050 m: the start below it is an exit at the first row, and the
    # excursion above its top between rows is one too (each end on its own)
    low_table = dataclasses.replace(table, altitude=(1050.0, 1100.0))
    both = simulate(_ballistic(dataclasses.replace(system, atmosphere=low_table), init, 8.0, 8.0))
    got = [(e.time, e.value) for e in both.events if e.event == "b.atmosphere_range"]
    assert got == [(0.0, 1050.0), (exit_.time, 1100.0)]


def test_an_orbit_below_the_tables_bottom_between_rows_is_an_exit():
    """A body at 1000 m above a 1000 m sphere (mu = 2e7 m^3/s^2) moving east at 90 m/s,
    below circular speed, is at the apoapsis of a Kepler orbit: periapsis altitude
    2 a - r_a - R (a = -mu / (2 E)) at half the period pi sqrt(a^3 / mu), and back at
    1000 m after a period.  Rows at 0 and one period: the dip below a table from 400 m
    is an exit at the periapsis step, its least altitude the periapsis's within a step."""
    from posttraj.model.spec import Body, System, TabulatedAtmosphere

    mu, radius, v = 2e7, 1000.0, 90.0
    r_a = radius + 1000.0
    a = -mu / (2.0 * (v**2 / 2.0 - mu / r_a))
    period = 2.0 * math.pi * math.sqrt(a**3 / mu)
    periapsis = 2.0 * a - r_a - radius
    planet = Planet(mu=mu, r_equator=radius, r_polar=radius)
    table = TabulatedAtmosphere(altitude=(400.0, 3000.0), density=(1.2, 1.1))
    system = System(planet, table, (Body("b", mass=1.0, dof=3),))
    init = BodyInitial("b", altitude=1000.0, velocity_enu=(v, 0.0, 0.0))
    traj = simulate(_ballistic(system, init, period, period))
    assert len(traj.columns["time"]) == 2
    np.testing.assert_allclose(traj.columns["b.altitude"], 1000.0, atol=1e-6)
    (exit_,) = [e for e in traj.events if e.event == "b.atmosphere_range"]
    assert exit_.value == 400.0 and exit_.time == pytest.approx(period / 2, abs=0.006)
    # the least altitude at a step: within 1/2 h'' (dt / 2)^2 above the periapsis, h''
    # = v_p^2 / r_p - mu / r_p^2 its second derivative there (v_p = r_a v / r_p)
    r_p = periapsis + radius
    h_dd = (r_a * v / r_p) ** 2 / r_p - mu / r_p**2
    low = traj.peaks.altitude_low["b"]
    assert periapsis - 1e-7 <= low.value <= periapsis + 0.5 * h_dd * 0.005**2
    assert low.time == exit_.time
    assert "b" not in traj.peaks.altitude_high  # never above the table's top


def test_no_flow_has_no_angle_of_attack():
    """A body at rest in still air has no flow direction: its angles of attack are nan
    at that instant, not arctan2 of zeros (0 or 180 deg by the sign of a zero).  The
    canopy of paper case 2, dropped from rest, read 180 deg at t = 0 and the summary's
    largest total angle of attack was that 180 deg (afterwards it falls at ~1e-15 rad);
    a coefficient-table canopy dropped from rest also 'left the table's range at t = 0'."""
    from pathlib import Path

    from posttraj.cases import paper_run
    from posttraj.deck.load import load_deck

    tr = simulate(paper_run(2, "equilibrium", t_end=0.3))
    for col in ("alpha_total", "aero_roll", "alpha", "sideslip"):
        x = np.asarray(tr.columns[f"parachute.{col}"])
        assert np.isnan(x[0]) and np.all(np.isfinite(x[1:])), col
    rec = summarize(tr)["bodies"]["parachute"]
    assert rec["max_alpha_total_deg"] < 1e-9 and rec["max_alpha_total_time"] > 0.0
    deck = Path(__file__).resolve().parents[2] / "decks" / "mars_dgb_aero.deck"
    rest = ("initial.lander.velocity_enu=0,0,0", "initial.parachute.velocity_enu=0,0,0")
    tr = simulate(load_deck(deck, overrides=(*rest, "run.t_max=0.1")).run)
    s = summarize(tr)
    alpha = np.asarray(tr.columns["parachute.alpha_total"])
    assert np.isnan(alpha[0]) and s["warnings"] == []
    rec = s["bodies"]["parachute"]  # the canopy tilted 10 deg from up: ~10 deg once falling
    assert rec["max_alpha_total_time"] > 0.0
    assert np.nanmax(alpha) <= math.radians(rec["max_alpha_total_deg"]) < math.radians(11.0)
