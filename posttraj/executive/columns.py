"""Assemble the output columns (docs/FORMATS.md) from the compiled loop's rows."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from posttraj.core import rhs as cr
from posttraj.core.canopy import canopy_rows
from posttraj.core.confluence import line_energy_rows
from posttraj.core.integrate import body_air_rows
from posttraj.core.planet import geodetic_rows
from posttraj.model.system import RowLayout, build_layout


def _block(rows_T: np.ndarray, start: int, stop: int) -> np.ndarray:
    """Columns ``start:stop`` of the rows as a C-contiguous (n_rows, stop - start) array,
    copied from the transposed rows (contiguous reads; a strided gather from the row-major
    buffer touched every row's cache lines once per block)."""
    return np.ascontiguousarray(rows_T[start:stop].T)


def _u(unit: str, frame: str = "", description: str = "") -> dict[str, str]:
    return {"unit": unit, "frame": frame, "description": description}


_AERO_ROW = {"alpha_total": cr.AR_ALPHA_T, "swing_angle": cr.AR_SWING, "aero_mach": cr.AR_MACH_REF}


class Piece(NamedTuple):
    """The output of one block of rows (one ``run_phase`` call).

    columns, units : the output columns at the kept rows (docs/FORMATS.md)
    series : the columns a run reads at *every* row, whichever rows it keeps: ``time``,
        ``phase``, each body's ``altitude``, ``mach``, ``alpha_total``, ``swing_angle``
        and ``aero_mach`` (where it has them) and each line's ``length`` (table range
        exits, the largest swing and angle of attack, the paid-out lengths); with every
        row kept, the same arrays as the columns
    """

    columns: dict
    units: dict
    series: dict


def assemble_columns(pm, P, rows: np.ndarray, phase_name: str, keep=None) -> Piece:
    """The output of the rows ``rows`` (n, row width) of one ``run_phase`` call, run in
    phase ``phase_name`` with model ``pm`` and parameters ``P``: columns at the rows
    ``keep`` (indices into ``rows``, increasing; None: every row) and the series at
    every row (see :class:`Piece`).

    A column at a kept row is the same, bit for bit, as at that row with every row kept:
    each is computed row by row."""
    system = pm.system
    rl = RowLayout.of(system)
    n_all = len(rows)
    rows_k = rows if keep is None else rows[keep]
    # one copy; every column below is a contiguous row of it
    rows_T = np.ascontiguousarray(rows_k.T)
    c_time = rl.slice("time").start
    t = rows_T[c_time]
    phase = np.full(len(t), phase_name)
    cols: dict[str, np.ndarray] = {"time": t, "phase": phase}
    units = {"time": _u("s", "", "simulation time"), "phase": _u("", "", "phase name")}
    layout = build_layout(system, {c.name: "equilibrium" for c in system.confluences})
    frames = {
        "r_BN_N": ("m", "N", "CG position from the planet centre"),
        "v_BN_N": ("m/s", "N", "inertial CG velocity"),
        "q_NB": ("1", "N<-B", "attitude quaternion, scalar first, maps B components to N"),
        "omega_BN_B": ("rad/s", "B", "body rates relative to N"),
    }
    s0 = rl.slice("state").start
    for name, start, size in layout.blocks:
        block = name.split(".", 1)[1]
        unit, frame, what = frames[block]
        for i in range(size):
            key = f"{name}[{i}]"
            cols[key] = rows_T[s0 + start + i]
            units[key] = _u(unit, frame, what)
    # what is needed at every row (geodetic position, aerodynamics, air data): from all
    # the rows, then taken at the kept ones
    if keep is None:
        t_all, state_all = t, _block(rows_T, s0, rl.slice("state").stop)
    else:
        t_all = np.ascontiguousarray(rows[:, c_time])
        state_all = np.ascontiguousarray(rows[:, s0 : rl.slice("state").stop])

    def at_kept(values: np.ndarray) -> np.ndarray:
        return values if keep is None else values[..., keep]

    series: dict[str, np.ndarray] = {
        "time": t_all,
        "phase": phase if keep is None else np.full(n_all, phase_name),
    }
    has_sound = bool(np.isfinite(P.atm_sound) or np.all(np.isfinite(P.atm_table[:, 2])))
    n_bodies = len(system.bodies)
    geo = np.empty((3, n_bodies, n_all))  # latitude, longitude [rad], altitude [m]
    positions = []  # each body's (n, 3) position rows [m, N]
    for ib, b in enumerate(system.bodies):
        sl = layout.slice(f"{b.name}.r_BN_N")
        r = np.ascontiguousarray(state_all[:, sl])
        positions.append(r)
        geo[0, ib], geo[1, ib], geo[2, ib] = geodetic_rows(
            r, t_all, P.omega_planet, P.r_eq, P.r_pol
        )
    whole = np.ones(n_all, dtype=np.bool_)  # the rows body_aero_rows computes whole
    if keep is not None:
        whole[:] = False
        whole[keep] = True
    aero = cr.body_aero_rows(state_all, t_all, P, geo[0], geo[1], whole)
    # (n_bodies, AR_WIDTH, n kept): one copy, every aerodynamic column a contiguous row of it
    aero_k = np.ascontiguousarray((aero if keep is None else aero[keep]).transpose(1, 2, 0))
    for ib, b in enumerate(system.bodies):
        vl = layout.slice(f"{b.name}.v_BN_N")
        r = positions[ib]
        v = np.ascontiguousarray(state_all[:, vl])
        lat, lon, alt = at_kept(geo[0, ib]), at_kept(geo[1, ib]), at_kept(geo[2, ib])
        air = body_air_rows(r, v, t_all, P)  # speed, dynamic pressure, Mach
        speed, qbar, mach = (at_kept(x) for x in air)
        cols[f"{b.name}.altitude"] = alt
        units[f"{b.name}.altitude"] = _u("m", "", "geodetic altitude")
        cols[f"{b.name}.latitude"] = np.degrees(lat)
        units[f"{b.name}.latitude"] = _u("deg", "", "geodetic latitude")
        cols[f"{b.name}.longitude"] = np.degrees(lon)
        units[f"{b.name}.longitude"] = _u("deg", "", "longitude")
        cols[f"{b.name}.speed"] = speed
        units[f"{b.name}.speed"] = _u("m/s", "", "air-relative speed of the CG")
        cols[f"{b.name}.dynamic_pressure"] = qbar
        units[f"{b.name}.dynamic_pressure"] = _u("Pa", "", "1/2 rho V^2")
        if has_sound:  # only when the atmosphere gives a speed of sound
            cols[f"{b.name}.mach"] = mach
            units[f"{b.name}.mach"] = _u("1", "", "Mach number")
        _aero_columns(cols, units, b, aero_k[ib])
        if any(c.body == b.name for c in system.canopies):
            _canopy_columns(cols, units, b, system.bodies.index(b), t, P, qbar, mach)
        series[f"{b.name}.altitude"] = geo[2, ib]
        if has_sound:
            series[f"{b.name}.mach"] = air[2]
        for key in ("alpha_total", "swing_angle", "aero_mach"):
            if f"{b.name}.{key}" in cols:
                series[f"{b.name}.{key}"] = (
                    cols[f"{b.name}.{key}"]
                    if keep is None
                    else np.ascontiguousarray(aero[:, ib, _AERO_ROW[key]])
                )
    c_t = rl.slice("tension").start
    c_l = rl.slice("length").start
    c_e = rl.slice("line_ends_N").start
    c_p = rl.slice("peak_strain").start
    c_taut = rl.slice("taut").start
    for i, ln in enumerate(system.lines):
        cols[f"{ln.name}.tension"] = rows_T[c_t + i]
        units[f"{ln.name}.tension"] = _u("N", "", "line tension")
        cols[f"{ln.name}.length"] = rows_T[c_l + i]
        series[f"{ln.name}.length"] = (
            rows_T[c_l + i] if keep is None else np.ascontiguousarray(rows[:, c_l + i])
        )
        units[f"{ln.name}.length"] = _u("m", "", "end-to-end length")
        cols[f"{ln.name}.taut"] = rows_k[:, c_taut + i] > 0.5
        units[f"{ln.name}.taut"] = _u(
            "", "", "L > L0 + 1 nm, at an equilibrium point that some line loads"
        )
        stretch = rows_T[c_l + i] - ln.l0
        cols[f"{ln.name}.strain"] = stretch / ln.l0
        units[f"{ln.name}.strain"] = _u("1", "", "engineering strain (L - L0) / L0")
        lf = np.ascontiguousarray(P.line_f[i])
        peak = rows_T[c_p + i]
        cols[f"{ln.name}.peak_strain"] = peak
        units[f"{ln.name}.peak_strain"] = _u(
            "1", "", "largest strain reached at an accepted step (hysteresis memory)"
        )
        cols[f"{ln.name}.energy"] = line_energy_rows(
            np.ascontiguousarray(stretch), ln.l0, P.line_f[i, 1], lf, np.ascontiguousarray(peak)
        )
        units[f"{ln.name}.energy"] = _u(
            "J", "", "work absorbed by the line's elastic law (stored + hysteresis loss)"
        )
        for end, off, ref in (("a", 0, ln.end_a), ("b", 3, ln.end_b)):
            for a in range(3):
                key = f"{ln.name}.r_end_{end}_N[{a}]"
                cols[key] = rows_T[c_e + 6 * i + off + a]
                units[key] = _u("m", "N", f"position of end {end} ({ref}) from the planet centre")
    c_c = rl.slice("conf_r_N").start
    c_it = rl.slice("ep_iterations").start
    c_res = rl.slice("ep_residual").start
    for i, conf in enumerate(system.confluences):
        for a in range(3):
            key = f"{conf.name}.r_CN_N[{a}]"
            cols[key] = rows_T[c_c + 3 * i + a]
            units[key] = _u("m", "N", "confluence point position")
        cols[f"{conf.name}.ep_iterations"] = rows_k[:, c_it].astype(np.int32)
        units[f"{conf.name}.ep_iterations"] = _u("", "", "Newton iterations at this row")
        cols[f"{conf.name}.ep_residual"] = rows_T[c_res]
        units[f"{conf.name}.ep_residual"] = _u("N", "", "|sum of line forces|")
    return Piece(cols, units, series)


def _aero_columns(cols, units, body, a) -> None:
    """Flow angles, aerodynamic force and moment, added mass of one body (a: AR_* x rows,
    each row contiguous)."""
    name = body.name
    where = "moment reference point (cp)" if body.has_coefficient_table else "CG"
    if body.dof == 6:
        for key, col, desc in (
            ("alpha_total", cr.AR_ALPHA_T, f"total angle of attack at the {where}"),
            ("aero_roll", cr.AR_ROLL, "aerodynamic roll angle atan2(v, w), aero frame"),
            ("alpha", cr.AR_ALPHA, "angle of attack atan2(w, u), aero frame"),
            ("sideslip", cr.AR_BETA, "sideslip asin(v / V), aero frame"),
            ("swing_angle", cr.AR_SWING, "angle of the body +x axis from the local up"),
        ):
            cols[f"{name}.{key}"] = a[col]
            units[f"{name}.{key}"] = _u("rad", "", desc)
    frame = "B" if body.dof == 6 else "N"
    for i in range(3):
        cols[f"{name}.aero_force_B[{i}]"] = a[cr.AR_FORCE + i]
        units[f"{name}.aero_force_B[{i}]"] = _u("N", frame, "aerodynamic force")
        cols[f"{name}.aero_moment_B[{i}]"] = a[cr.AR_MOMENT + i]
        units[f"{name}.aero_moment_B[{i}]"] = _u("N m", frame, "aerodynamic moment about the CG")
    if body.has_coefficient_table and len(body.aero_mach) > 1:
        cols[f"{name}.aero_mach"] = a[cr.AR_MACH_REF]
        units[f"{name}.aero_mach"] = _u(
            "1", "", "Mach number at the moment reference point (the coefficient tables')"
        )
    if body.added_mass_model != "none":
        cols[f"{name}.added_mass_axial"] = a[cr.AR_MA_AX]
        units[f"{name}.added_mass_axial"] = _u("kg", "B", "added mass along x_B")
        cols[f"{name}.added_mass_lateral"] = a[cr.AR_MA_LAT]
        units[f"{name}.added_mass_lateral"] = _u("kg", "B", "added mass across x_B")
        geometric = body.added_mass_model == "geometry" and body.added_inertia_coefficient > 0
        if body.dof == 6 and (body.added_inertia > 0 or geometric):
            cols[f"{name}.added_inertia"] = a[cr.AR_IA]
            units[f"{name}.added_inertia"] = _u(
                "kg m^2", "B", "apparent moment of inertia about y_B and z_B"
            )


def _canopy_columns(cols, units, b, i, t, P, qbar, mach):
    """Drag area, fill fraction, stage and drag force of a canopy body, per row."""
    cds, frac, stage = canopy_rows(np.ascontiguousarray(t), P, i)
    scale = 1.0
    if len(b.cd_mach):  # the CD(Mach) table scales the nominal-CD drag area
        scale = np.interp(mach, b.cd_mach, b.cd_values) / b.cd
    cols[f"{b.name}.cds"] = cds * scale
    units[f"{b.name}.cds"] = _u("m^2", "", "drag area CD*S in use (stages, inflation)")
    cols[f"{b.name}.fill_fraction"] = frac
    units[f"{b.name}.fill_fraction"] = _u("1", "", "CD*S / CD*S of the full open canopy")
    cols[f"{b.name}.stage"] = stage.astype(np.int32)
    units[f"{b.name}.stage"] = _u("", "", "canopy stage: 0 before line stretch, k = stage k")
    drag = qbar * cds * scale
    if b.has_coefficient_table:  # the tables' force against the air velocity
        drag = _table_drag_rows(cols, b)
    cols[f"{b.name}.drag"] = drag
    units[f"{b.name}.drag"] = _u(
        "N", "", "drag force magnitude 1/2 rho V^2 CD*S (tables: q S (CA cos a + CN sin a))"
    )


def _table_drag_rows(cols, b) -> np.ndarray:
    """Drag [N] per row of body ``b`` with coefficient tables, as ``core.integrate.
    _table_drag``: minus its aerodynamic force (``aero_force_B``) along the air-relative
    velocity of its moment reference point, whose direction in the aero frame A is
    (cos a, sin a sin phi, sin a cos phi) (a = alpha_total, phi = aero_roll; a 3DOF body
    flies along its force)."""
    f = [np.asarray(cols[f"{b.name}.aero_force_B[{k}]"]) for k in range(3)]
    if b.dof != 6:
        return np.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2)
    s = b.flight_axis
    a, phi = np.asarray(cols[f"{b.name}.alpha_total"]), np.asarray(cols[f"{b.name}.aero_roll"])
    return -(s * f[0] * np.cos(a) + np.sin(a) * (s * f[1] * np.sin(phi) + f[2] * np.cos(phi)))


def deployment_columns(system, cols, units, series, keep=None) -> None:
    """``<line>.paid_out`` [m] for the lines of a deployed bag: the free length paid out
    so far, the running maximum of min(L, L0) over every row (``series``; slack lines pay
    out), at the kept rows ``keep`` (indices into the run's rows; None: every row)."""
    bags = {d.bag for d in system.deployments}
    for ln in system.lines:
        ends = {ln.end_a.partition(".")[0], ln.end_b.partition(".")[0]}
        if ends & bags and f"{ln.name}.length" in series:
            paid = np.maximum.accumulate(np.minimum(series[f"{ln.name}.length"], ln.l0))
            cols[f"{ln.name}.paid_out"] = paid if keep is None else paid[keep]
            units[f"{ln.name}.paid_out"] = _u("m", "", "line paid out: running max of min(L, L0)")


def concat_pieces(pieces: list[Piece]) -> Piece:
    """Join the Pieces of successive blocks of rows into one."""
    if len(pieces) == 1:
        return pieces[0]
    first = pieces[0]
    cols = {name: np.concatenate([p.columns[name] for p in pieces]) for name in first.columns}
    series = {
        # a series that is a column (every row kept) stays that column
        name: cols[name]
        if all(p.series[name] is p.columns.get(name) for p in pieces)
        else np.concatenate([p.series[name] for p in pieces])
        for name in first.series
    }
    return Piece(cols, first.units, series)
