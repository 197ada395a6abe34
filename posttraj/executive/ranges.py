"""Table ranges: where a run leaves the range of an atmosphere, wind or aero table.

Outside its range a table holds its end values (an extrapolation nobody chose), so
every exit is reported: an event ``<body>.<table>_range`` at the time the quantity
crossed the bound (linear between the two output rows around it), with the bound
as its value, and a warning in the summary.  ``RunSpec.strict`` (``$run strict =
.true.``, ``posttraj run --strict``) makes an exit a failure (``TABLE_RANGE``).

Tables checked: a tabulated or standard atmosphere (geodetic altitude of each
body), a wind table with more than one row (altitude of each body), each body's
CD(Mach) table (its Mach number, when the atmosphere gives a speed of sound), and
each body's CA/CN/Cm coefficient table (``<body>.coefficients_range``): its total
angle of attack (``<body>.alpha_total``, at the moment reference point; a 3DOF body
flies at 0) and, when the table has a Mach axis, the Mach number it is read at
(``<body>.aero_mach``, the moment reference point's).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from posttraj.model.spec import StandardAtmosphere, System, TabulatedAtmosphere


@dataclass(frozen=True)
class TableRange:
    """The valid range [low, high] of one table for one body's ``quantity`` column."""

    table: str  # 'atmosphere' | 'wind' | 'aero' | 'coefficients'
    body: str
    quantity: str  # column suffix: 'altitude' | 'mach' | 'alpha_total' | 'aero_mach'
    low: float
    high: float


@dataclass(frozen=True)
class RangeExit:
    """A body's ``quantity`` leaving ``table``'s range at ``time`` [s] across ``bound``."""

    time: float
    phase: str
    table: str
    body: str
    quantity: str
    bound: float
    # the largest value, where the exit happened between output rows (seen at a step)
    peak: float | None = None

    @property
    def event(self) -> str:
        return f"{self.body}.{self.table}_range"

    def message(self) -> str:
        unit = {"altitude": " m", "alpha_total": " rad"}.get(self.quantity, "")
        if self.quantity == "alpha_total":
            unit += f" ({np.degrees(self.bound):.6g} deg)"
        if self.peak is not None:
            where = (
                f"between output rows (at an integration step: {self.quantity} = "
                f"{self.peak:.6g} at t = {self.time:.6f} s)"
            )
        else:
            where = f"at t = {self.time:.6f} s"
        return (
            f"{self.body} left the {self.table} table's {self.quantity} range {where}, "
            f"across its end {self.quantity} = {self.bound:.6g}{unit} "
            "(the end values are held beyond it)"
        )


# A value this close outside a table's end is at the end, not beyond it: a located ground
# event puts a body at altitude -9.3e-10 m on Earth (an altitude is the difference of
# positions at the planet's radius: a few of their roundings, 2.2e-16 R each), which must
# not count as leaving a table that starts at the ground (a strict drop test landing at
# 0 m on a wind table from 0 m failed TABLE_RANGE).  Other quantities (Mach, angle of
# attack) are formed without that cancellation: a relative 1e-12.
END_TOL_ALTITUDE = 1e-6  # m, at least
END_TOL_ALTITUDE_REL = 1e-14  # of the planet's equatorial radius (~45 roundings)


def altitude_tolerance(r_equator: float) -> float:
    """Altitude [m] below which a value computed at a planet of radius ``r_equator`` [m]
    is distinguishable from an end (or ground) it was located at."""
    return max(END_TOL_ALTITUDE, END_TOL_ALTITUDE_REL * abs(r_equator))


def end_tolerance(system: System, quantity: str, low: float, high: float) -> float:
    """How far outside [low, high] a ``quantity`` value still counts as inside."""
    if quantity == "altitude":
        return altitude_tolerance(system.planet.r_equator)
    return 1e-12 * max(1.0, abs(low), abs(high))


def table_ranges(system: System) -> list[TableRange]:
    """Every (table, body) range that applies to ``system``."""
    out: list[TableRange] = []
    atm = system.atmosphere
    atm_range: tuple[float, float] | None = None
    if isinstance(atm, TabulatedAtmosphere):
        atm_range = (float(atm.altitude[0]), float(atm.altitude[-1]))
    elif isinstance(atm, StandardAtmosphere):
        lo, hi = atm.altitude_range()
        atm_range = (float(lo), float(hi))
    wind = system.wind
    wind_range = None
    if len(wind.altitude) > 1:
        wind_range = (float(wind.altitude[0]), float(wind.altitude[-1]))
    for b in system.bodies:
        if atm_range is not None:
            out.append(TableRange("atmosphere", b.name, "altitude", *atm_range))
        if wind_range is not None:
            out.append(TableRange("wind", b.name, "altitude", *wind_range))
        if b.has_coefficient_table:  # replaces the CD(Mach) table
            alpha, mach = b.aero_alpha, b.aero_mach
            if len(alpha) > 1:  # a 3DOF body flies at alpha_t = 0 (range_exits)
                lo, hi = float(alpha[0]), float(alpha[-1])
                out.append(TableRange("coefficients", b.name, "alpha_total", lo, hi))
            if len(mach) > 1:  # read at the moment reference point
                lo, hi = float(mach[0]), float(mach[-1])
                out.append(TableRange("coefficients", b.name, "aero_mach", lo, hi))
        elif len(b.cd_mach) > 1:
            out.append(
                TableRange("aero", b.name, "mach", float(b.cd_mach[0]), float(b.cd_mach[-1]))
            )
    return out


def range_exits(system: System, columns: dict, peaks=None) -> list[RangeExit]:
    """Every exit from a table's range in the output rows (``columns`` of a run).

    A run starting outside a range exits at its first row.  With the run's ``peaks``
    (``executive.result.Peaks``), a 6DOF body's total angle of attack, a Mach number or
    an altitude outside its table at an integration step but at no output row (an
    excursion between rows) exits at the step of that extreme (``RangeExit.peak``).
    """
    t = np.asarray(columns["time"], dtype=float)
    phase = columns["phase"]
    exits: list[RangeExit] = []
    if not len(t):
        return exits
    dof = {b.name: b.dof for b in system.bodies}
    for rng in table_ranges(system):
        key = f"{rng.body}.{rng.quantity}"
        if rng.quantity == "alpha_total" and dof[rng.body] == 3:
            x = np.zeros(len(t))  # a point mass flies at zero angle of attack
        elif key not in columns:  # no Mach number without a speed of sound
            continue
        else:
            x = np.asarray(columns[key], dtype=float)
        tol = end_tolerance(system, rng.quantity, rng.low, rng.high)
        # nan is not an exit: an angle of attack without flow (speed 0), where the
        # coefficients are not read (no load)
        inside = ~((x < rng.low - tol) | (x > rng.high + tol))
        if not inside[0]:
            bound = rng.low if x[0] < rng.low else rng.high
            exits.append(
                RangeExit(float(t[0]), str(phase[0]), rng.table, rng.body, rng.quantity, bound)
            )
        for i in np.flatnonzero(inside[:-1] & ~inside[1:]) + 1:
            bound = rng.low if x[i] < rng.low else rng.high
            # linear between the rows on each side of the bound
            w = (bound - x[i - 1]) / (x[i] - x[i - 1]) if x[i] != x[i - 1] else 1.0
            if not np.isfinite(w):
                w = 1.0  # from a row without a value (nan): the first row outside
            t_exit = float(t[i - 1] + w * (t[i] - t[i - 1]))
            exits.append(RangeExit(t_exit, str(phase[i]), rng.table, rng.body, rng.quantity, bound))
        if peaks is not None:  # each end the rows never passed
            above, below = bool((x > rng.high + tol).any()), bool((x < rng.low - tol).any())
            exits.extend(_exits_between_rows(rng, peaks, tol, dof[rng.body], above, below))
    exits.sort(key=lambda e: e.time)
    return exits


def _exits_between_rows(
    rng: TableRange, peaks, tol: float, dof: int, above: bool, below: bool
) -> list[RangeExit]:
    """The exits of ``rng`` that the run's every-step extremes of what the tables were
    read at (``peaks``, ``executive.result.Peaks``) show and its rows did not: a 6DOF
    body's total angle of attack, a Mach number, an altitude; each at the step of its
    extreme, past an end no row was beyond (``above``, ``below``: a row was)."""
    if rng.quantity == "alpha_total" and dof == 6:
        high, low = peaks.alpha_total.get(rng.body), peaks.table_alpha_low.get(rng.body)
    elif rng.quantity in ("mach", "aero_mach"):
        high, low = peaks.table_mach.get(rng.body), peaks.table_mach_low.get(rng.body)
    elif rng.quantity == "altitude":  # the CG's, beyond the tightest ends (those looked at)
        high, low = peaks.altitude_high.get(rng.body), peaks.altitude_low.get(rng.body)
    else:  # a 3DOF body flies at alpha_t = 0: its rows say all
        return []
    out = []
    if high is not None and high.value > rng.high + tol and not above:
        out.append(
            RangeExit(
                high.time, high.phase, rng.table, rng.body, rng.quantity, rng.high, high.value
            )
        )
    if low is not None and low.value < rng.low - tol and not below:
        out.append(
            RangeExit(low.time, low.phase, rng.table, rng.body, rng.quantity, rng.low, low.value)
        )
    return out


def initial_altitudes(run) -> dict[str, float]:
    """Geodetic altitude [m] of each body's CG in ``run``'s initial state, by name."""
    from posttraj.core.planet import geodetic_N
    from posttraj.model.system import PhaseModel, initial_state_vector

    pm = PhaseModel(run.system)
    y0 = initial_state_vector(run, pm)
    pl = run.system.planet
    out = {}
    for b in run.system.bodies:
        r_N = np.ascontiguousarray(y0[pm.layout.slice(f"{b.name}.r_BN_N")])
        h = geodetic_N(r_N, run.initial.time, pl.omega, pl.r_equator, pl.r_polar)[2]
        out[b.name] = float(h)
    return out


def initial_range_warnings(run) -> list[str]:
    """Warnings for bodies that start outside a table's range (``posttraj check``; the
    run then reports an exit at its start): an initial altitude outside an atmosphere or
    wind table, or a 3DOF body (it flies at zero angle of attack) whose coefficient
    table's angle-of-attack grid excludes 0."""
    system = run.system
    out = []
    dof = {b.name: b.dof for b in system.bodies}
    altitudes = initial_altitudes(run)
    for rng in table_ranges(system):
        if rng.quantity == "alpha_total" and dof[rng.body] == 3:
            tol = end_tolerance(system, rng.quantity, rng.low, rng.high)
            if not rng.low - tol <= 0.0 <= rng.high + tol:
                out.append(
                    f"{rng.body} is a 3DOF body (it flies at zero angle of attack), outside "
                    f"its coefficient table's angle-of-attack range [{np.degrees(rng.low):.6g}, "
                    f"{np.degrees(rng.high):.6g}] deg (the end values are used throughout)"
                )
            continue
        if rng.quantity != "altitude":
            continue
        alt = altitudes[rng.body]
        tol = end_tolerance(system, rng.quantity, rng.low, rng.high)
        if not rng.low - tol <= alt <= rng.high + tol:
            out.append(
                f"{rng.body} starts at altitude {alt:.6g} m, outside the {rng.table} table's "
                f"range [{rng.low:.6g}, {rng.high:.6g}] m (its end values are held there)"
            )
    return out
