"""From the plain-Python model (``model.spec``) to the compiled core's flat arrays.

``StateLayout`` names the blocks of the state vector; ``build_params`` makes the
``RHSParams`` of one phase; ``initial_state_vector`` turns geodetic / relative
initial conditions into the inertial state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from posttraj.core import params as cp
from posttraj.core.integrate import RowOffsets
from posttraj.core.kinematics import euler321_dcm, quat_from_dcm
from posttraj.core.planet import (
    P_from_geodetic,
    dcm_PL,
    geodetic_from_P,
    rotate_N_to_P,
    rotate_P_to_N,
)
from posttraj.model.spec import (
    DAMPING_RATES,
    ConstantAtmosphere,
    ExponentialAtmosphere,
    Line,
    RunSpec,
    StandardAtmosphere,
    System,
    TabulatedAtmosphere,
    canopy_bodies,
)


@dataclass(frozen=True)
class StateLayout:
    """Named blocks of the state vector.

    A 6DOF body is ``r_BN_N (3), v_BN_N (3), q_NB (4), omega_BN_B (3)`` (13 values),
    a 3DOF body ``r_BN_N, v_BN_N`` (6); bodies come first, in deck order, then
    point-mass confluences ``r_CN_N, v_CN_N`` (6 each).  The compiled core reads a
    block through the offsets ``core.params.S_R, S_V, S_Q, S_OMEGA`` (and
    ``BODY6_SIZE``, ``BODY3_SIZE``, ``CONF_PM_SIZE``), which this layout follows.
    """

    blocks: tuple[tuple[str, int, int], ...]  # (name, start, size)

    @property
    def size(self) -> int:
        return sum(size for _, _, size in self.blocks)

    def slice(self, name: str) -> slice:
        for key, start, size in self.blocks:
            if key == name:
                return slice(start, start + size)
        raise KeyError(name)

    def column_names(self) -> list[str]:
        out: list[str] = []
        for key, _, size in self.blocks:
            out.extend(f"{key}[{i}]" for i in range(size))
        return out


@dataclass(frozen=True)
class RowLayout:
    """Columns of one output row of the compiled recorder, in order.

    ``time`` (1); the body states (``n_state``, the body blocks of the
    equilibrium-point ``StateLayout``); ``tension`` and ``length`` (``n_lines``
    each) [N], [m]; ``conf_r_N`` (3 per confluence, N [m]); ``ep_iterations``,
    ``ep_residual`` [N] (1 each); ``line_ends_N`` (6 per line: end a, then end b,
    from the planet centre, N [m]); ``peak_strain`` (``n_lines``, the lines' hysteresis
    memory [-]).  The recorder writes it through
    :attr:`offsets`, ``executive.columns`` reads it through :meth:`slice`.
    """

    n_state: int
    n_lines: int
    n_conf: int

    @classmethod
    def of(cls, system: System) -> RowLayout:
        return cls(n_body_states(system), len(system.lines), len(system.confluences))

    @property
    def blocks(self) -> tuple[tuple[str, int, int], ...]:
        sizes = (
            ("time", 1),
            ("state", self.n_state),
            ("tension", self.n_lines),
            ("length", self.n_lines),
            ("conf_r_N", 3 * self.n_conf),
            ("ep_iterations", 1),
            ("ep_residual", 1),
            ("line_ends_N", 6 * self.n_lines),
            ("peak_strain", self.n_lines),
            ("taut", self.n_lines),
        )
        out, pos = [], 0
        for name, size in sizes:
            out.append((name, pos, size))
            pos += size
        return tuple(out)

    @property
    def width(self) -> int:
        _, start, size = self.blocks[-1]
        return start + size

    def slice(self, name: str) -> slice:
        for key, start, size in self.blocks:
            if key == name:
                return slice(start, start + size)
        raise KeyError(name)

    @property
    def offsets(self) -> RowOffsets:
        """The block starts as the compiled recorder takes them."""
        start = {name: s for name, s, _ in self.blocks}
        return RowOffsets(
            time=start["time"],
            state=start["state"],
            n_state=self.n_state,
            tension=start["tension"],
            length=start["length"],
            conf_r_N=start["conf_r_N"],
            ep_iterations=start["ep_iterations"],
            ep_residual=start["ep_residual"],
            line_ends_N=start["line_ends_N"],
            peak_strain=start["peak_strain"],
            taut=start["taut"],
            width=self.width,
        )


def build_layout(system: System, conf_models: dict[str, str] | None = None) -> StateLayout:
    blocks = []
    pos = 0
    for body in system.bodies:
        names = (
            ("r_BN_N", "v_BN_N", "q_NB", "omega_BN_B") if body.dof == 6 else ("r_BN_N", "v_BN_N")
        )
        starts = {"r_BN_N": cp.S_R, "v_BN_N": cp.S_V, "q_NB": cp.S_Q, "omega_BN_B": cp.S_OMEGA}
        for n in names:
            size = 4 if n == "q_NB" else 3
            blocks.append((f"{body.name}.{n}", pos + starts[n], size))
        pos += cp.BODY6_SIZE if body.dof == 6 else cp.BODY3_SIZE
    for conf in system.confluences:
        model = (conf_models or {}).get(conf.name, conf.model)
        if model == "point_mass":
            blocks.append((f"{conf.name}.r_CN_N", pos + cp.S_R, 3))
            blocks.append((f"{conf.name}.v_CN_N", pos + cp.S_V, 3))
            pos += cp.CONF_PM_SIZE
    return StateLayout(tuple(blocks))


def canopy_line_roles(system: System) -> list[tuple[bool, bool, bool]]:
    """Per line of ``system.lines``: does its tension count in the line load of the body
    at end a, of the body at end b, and in the canopies' total load?
    (:func:`line_load_roles` of the system's canopies, bodies and line ends.)"""
    return line_load_roles(
        canopy_bodies(system),
        [b.name for b in system.bodies],
        [(ln.end_a, ln.end_b) for ln in system.lines],
    )


def line_load_roles(canopies, bodies, ends) -> list[tuple[bool, bool, bool]]:
    """Load roles of lines with ends ``ends`` ((ref a, ref b): 'body.point' or a
    confluence) among ``bodies`` (names), ``canopies`` of them: per line, (counts in the
    load of the body at end a, at end b, in the canopies' total load).

    A canopy's load is what its riser carries toward the payload: a line from another
    canopy farther from the payload (a drogue or pilot chute on a main; distance in lines
    to the nearest body that is no canopy) pulls on it from upstream, so that line counts
    in the upstream canopy's load only, and not in the total (it is inside the canopy
    system: the total is the load the canopies deliver to the rest).  Every other line
    counts for the bodies at its ends, and in the total when it joins a canopy to the
    rest: anything but another canopy or a confluence the rest reaches only through a
    canopy (a swivel between a drogue and its main)."""
    nodes = [(a.partition(".")[0], b.partition(".")[0]) for a, b in ends]
    dist = {b: 0 for b in bodies if b not in canopies}
    frontier = list(dist)
    while frontier:  # breadth first, in lines, from the bodies that are no canopy
        nxt = []
        for x in frontier:
            for a, b in nodes:
                for u, v in ((a, b), (b, a)):
                    if u == x and v not in dist:
                        dist[v] = dist[x] + 1
                        nxt.append(v)
        frontier = nxt
    # the nodes the rest reaches without passing through a canopy (a confluence between a
    # drogue and its main is not one: its load is inside the canopy system)
    free = {b for b in bodies if b not in canopies}
    frontier = list(free)
    while frontier:
        nxt = []
        for x in frontier:
            for a, b in nodes:
                for u, v in ((a, b), (b, a)):
                    if u == x and v not in free:
                        if v not in canopies:
                            nxt.append(v)
                        free.add(v)
        frontier = nxt
    far = float("inf")

    def counts(x, y):
        return x not in canopies or y == x or not dist.get(y, far) > dist.get(x, far)

    def to_rest(x, y):  # a line from canopy x to y is part of what the canopies deliver
        return y == x or (y not in canopies and y in free)

    out = []
    for a, b in nodes:
        ca, cb = counts(a, b), counts(b, a)
        total = (a in canopies and ca and to_rest(a, b)) or (b in canopies and cb and to_rest(b, a))
        out.append((ca, cb, total))
    return out


def n_body_states(system: System) -> int:
    return sum(cp.BODY6_SIZE if b.dof == 6 else cp.BODY3_SIZE for b in system.bodies)


def _endpoint(system: System, ref: str) -> tuple[int, int, tuple[float, float, float]]:
    """(kind, index, r_B) of a line end 'body.attach' or 'confluence'."""
    conf_names = [c.name for c in system.confluences]
    if ref in conf_names:
        return cp.POINT_CONFLUENCE, conf_names.index(ref), (0.0, 0.0, 0.0)
    body_name, _, attach = ref.partition(".")
    names = [b.name for b in system.bodies]
    if body_name not in names:
        raise ValueError(f"line end {ref!r}: no body or confluence named {body_name!r}")
    body = system.bodies[names.index(body_name)]
    if not attach:
        return cp.POINT_BODY, names.index(body_name), (0.0, 0.0, 0.0)
    x, y, z = (float(v) for v in body.attach_point(attach))
    return cp.POINT_BODY, names.index(body_name), (x, y, z)


def _sound(value) -> float:
    return float("nan") if value is None else float(value)


def _atmosphere_arrays(atm) -> dict:
    f = np.array
    if isinstance(atm, ConstantAtmosphere):
        return dict(
            atm_kind=cp.ATM_CONSTANT,
            atm_rho0=float(atm.density),
            atm_scale_height=1.0,
            atm_ref_alt=0.0,
            atm_alt=f([0.0]),
            atm_log_rho=f([0.0]),
            atm_a=f([np.nan]),
            atm_sound=_sound(atm.speed_of_sound),
        )
    if isinstance(atm, ExponentialAtmosphere):
        return dict(
            atm_kind=cp.ATM_EXPONENTIAL,
            atm_rho0=float(atm.density0),
            atm_scale_height=float(atm.scale_height),
            atm_ref_alt=float(atm.reference_altitude),
            atm_alt=f([0.0]),
            atm_log_rho=f([0.0]),
            atm_a=f([np.nan]),
            atm_sound=_sound(atm.speed_of_sound),
        )
    if isinstance(atm, TabulatedAtmosphere):
        return dict(
            atm_kind=cp.ATM_TABLE,
            atm_rho0=0.0,
            atm_scale_height=1.0,
            atm_ref_alt=0.0,
            atm_alt=f(atm.altitude, dtype=float),
            atm_log_rho=np.log(f(atm.density, dtype=float)),
            atm_a=f(
                atm.speed_of_sound
                if atm.speed_of_sound is not None
                else np.full(len(atm.altitude), np.nan),
                dtype=float,
            ),
            atm_sound=float("nan"),
        )
    if isinstance(atm, StandardAtmosphere):
        # the formula is evaluated in the core; the table rows give its valid range
        lo, hi = atm.altitude_range()
        unit = StandardAtmosphere(atm.model)  # unscaled: atm_scale multiplies in the core
        ends = [unit.properties(lo), unit.properties(hi)]
        return dict(
            atm_kind=cp.ATM_US1976 if atm.model == "us1976" else cp.ATM_MARS_GRC,
            atm_rho0=0.0,
            atm_scale_height=1.0,
            atm_ref_alt=0.0,
            atm_alt=f([lo, hi]),
            atm_log_rho=np.log(f([e["density"] for e in ends])),
            atm_a=f([e["speed_of_sound"] for e in ends]),
            atm_sound=float("nan"),
        )
    raise TypeError(f"unknown atmosphere {atm!r}")


def line_rows(lines) -> np.ndarray:
    """``line_f`` (n_lines, width) of ``lines``: L0, K, C and the material (see
    ``core.params`` LF_*).  K = EA / L0 for an EA material, so it follows L0."""
    rows = []
    for ln in lines:
        mat = ln.material
        row = [float(ln.l0), float(ln.k), float(ln.c), cp.MAT_LINEAR, 0.0, 0.0, 0.0]
        if mat is not None:
            strain, load = tuple(mat.strain), tuple(mat.load)
            if mat.ea is not None and not mat.hysteretic:
                row[cp.LF_K] = float(mat.ea) / float(ln.l0)
            else:
                if mat.ea is not None:  # hysteresis runs on the table machinery
                    strain, load = (0.0, 1.0), (0.0, float(mat.ea))
                row[cp.LF_MODEL] = cp.MAT_TABLE
                row[cp.LF_K] = 0.0
                row[cp.LF_LOSS] = float(mat.loss_factor)
                row[cp.LF_NLOAD] = float(len(strain))
                row[cp.LF_NUNLOAD] = float(len(mat.unload_strain))
                row += [*strain, *load, *mat.unload_strain, *mat.unload_load]
        rows.append(row)
    width = max([cp.LF_NODES] + [len(r) for r in rows])
    out = np.zeros((len(rows), width))
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
    return out


@dataclass(frozen=True)
class PhaseModel:
    """Model state that phases change: released lines, confluence models, fills."""

    system: System
    released: frozenset[str] = frozenset()
    conf_models: tuple[tuple[str, str], ...] = ()
    fills: tuple[tuple[str, float, float, float], ...] = ()  # (body, t0, duration, frac0)
    # started canopy stages: (body, stage 1.., start time [s], fill time [s], CdS from [m^2]);
    # run state, kept unchanged across phase boundaries (executive.canopy)
    canopy_state: tuple[tuple[str, int, float, float, float], ...] = ()
    # started stages whose fill is over, (body, stage): from then on the stage's drag area
    # with rate 0 (the right limit; at the end instant itself the kernels give the left
    # limit, for the step that ends there)
    canopy_done: frozenset[tuple[str, int]] = frozenset()

    def conf_model(self, name: str) -> str:
        for key, model in self.conf_models:
            if key == name:
                return model
        return next(c.model for c in self.system.confluences if c.name == name)

    @property
    def layout(self) -> StateLayout:
        return build_layout(self.system, dict(self.conf_models))


_ADDED_CODES = {"none": cp.ADDED_NONE, "given": cp.ADDED_GIVEN, "geometry": cp.ADDED_GEOMETRY}


def _aero_arrays(bodies):
    """(aero_i, aero_f, aero_grid, aero_tab) of ``RHSParams`` for the bodies."""
    nb = len(bodies)
    aero_i = np.zeros((nb, cp.AI_WIDTH), dtype=np.int64)
    aero_f = np.zeros((nb, cp.AF_WIDTH))
    grid: list[float] = []
    tab: list[tuple[float, float, float]] = []
    for i, b in enumerate(bodies):
        if b.has_coefficient_table:
            na, nm = len(b.aero_alpha), max(1, len(b.aero_mach))
            aero_i[i] = (1, len(grid), na, nm, len(tab))
            grid.extend(b.aero_alpha)
            grid.extend(b.aero_mach or (0.0,))
            tab.extend(zip(b.ca, b.cn, b.cm, strict=True))
        f = aero_f[i]
        f[cp.AF_LREF], f[cp.AF_CMQ], f[cp.AF_CLP] = b.lref, b.cmq, b.clp
        f[cp.AF_AXIS] = float(b.flight_axis)
        f[cp.AF_MA_AX] = b.added_mass
        f[cp.AF_MA_LAT] = b.added_mass if b.added_mass_lateral is None else b.added_mass_lateral
        f[cp.AF_DIAM] = b.inflated_diameter
        f[cp.AF_K_AX] = b.added_mass_coefficient
        f[cp.AF_K_LAT] = b.added_mass_coefficient_lateral
        f[cp.AF_MODEL] = _ADDED_CODES[b.added_mass_model]
        f[cp.AF_IA] = b.added_inertia if b.dof == 6 else 0.0
        f[cp.AF_K_IA] = b.added_inertia_coefficient if b.dof == 6 else 0.0
    return (
        aero_i,
        aero_f,
        np.array(grid or [0.0], dtype=np.float64),
        np.array(tab or [(0.0, 0.0, 0.0)], dtype=np.float64).reshape(-1, 3),
    )


def build_params(pm: PhaseModel) -> cp.RHSParams:
    """Flat parameters of ``pm`` for the compiled core."""
    system = pm.system
    layout = pm.layout
    planet = system.planet
    bodies = system.bodies
    nb = len(bodies)
    inertia = np.array([np.array(b.inertia, dtype=float).reshape(3, 3) for b in bodies])
    inertia_inv = np.array(
        [
            np.linalg.inv(m) if b.dof == 6 else np.eye(3)
            for m, b in zip(inertia, bodies, strict=False)
        ]
    )
    fill_t0 = np.zeros(nb)
    fill_time = np.zeros(nb)
    fill_frac0 = np.ones(nb)
    names = [b.name for b in bodies]
    for body, t0, duration, frac0 in pm.fills:
        i = names.index(body)
        fill_t0[i], fill_time[i], fill_frac0[i] = t0, duration, frac0

    pt_kind: list[int] = []
    pt_index: list[int] = []
    pt_r_B: list[tuple[float, float, float]] = []
    pt_keys: dict = {}

    def point(ref: str) -> int:
        if ref not in pt_keys:
            kind, idx, r_B = _endpoint(system, ref)
            pt_keys[ref] = len(pt_kind)
            pt_kind.append(kind)
            pt_index.append(idx)
            pt_r_B.append(r_B)
        return pt_keys[ref]

    lines: tuple[Line, ...] = system.lines
    line_a = [point(ln.end_a) for ln in lines]
    line_b = [point(ln.end_b) for ln in lines]
    for conf in system.confluences:
        point(conf.name)  # every confluence has a point, even with no line
    conf_model, conf_offset, conf_ep_index = [], [], []
    n_ep = 0
    for conf in system.confluences:
        model = pm.conf_model(conf.name)
        if model == "equilibrium":
            conf_model.append(cp.CONF_EQUILIBRIUM)
            conf_offset.append(-1)
            conf_ep_index.append(n_ep)
            n_ep += 1
        else:
            conf_model.append(cp.CONF_POINT_MASS)
            conf_offset.append(layout.slice(f"{conf.name}.r_CN_N").start)
            conf_ep_index.append(-1)
    offsets = [layout.slice(f"{b.name}.r_BN_N").start for b in bodies]

    def ep_slot(point_id: int) -> int:
        if pt_kind[point_id] != cp.POINT_CONFLUENCE:
            return -1
        return conf_ep_index[pt_index[point_id]]

    roles = [
        cp.LOAD_A * ra + cp.LOAD_B * rb + cp.LOAD_TOTAL * rt
        for ra, rb, rt in canopy_line_roles(system)
    ]
    line_topo = np.array(
        [
            [a, b, ep_slot(a), ep_slot(b), 0 if ln.name in pm.released else 1, role]
            for a, b, ln, role in zip(line_a, line_b, lines, roles, strict=False)
        ],
        dtype=np.int64,
    ).reshape(-1, 6)
    line_f = line_rows(lines)
    wind = system.wind
    i64 = lambda v: np.array(v, dtype=np.int64)  # noqa: E731
    f64 = lambda v: np.array(v, dtype=np.float64)  # noqa: E731
    solver = system.solver
    body_f = np.zeros((nb, cp.BF_WIDTH))
    for i, b in enumerate(bodies):
        body_f[i, cp.BF_MASS] = b.mass
        body_f[i, cp.BF_CDS] = b.cd * b.sref
        body_f[i, cp.BF_CP : cp.BF_CP + 3] = b.cp
        body_f[i, cp.BF_FILL_T0] = fill_t0[i]
        body_f[i, cp.BF_FILL_TIME] = fill_time[i]
        body_f[i, cp.BF_FILL_FRAC0] = fill_frac0[i]
        body_f[i, cp.BF_SREF] = b.sref
    cd_rows: list = []
    body_cdt: list = []
    for b in bodies:
        body_cdt.append((len(cd_rows), len(b.cd_mach)))
        cd_rows.extend(zip(b.cd_mach, b.cd_values, strict=False))
    cd_table = np.array(cd_rows or [(0.0, 0.0)], dtype=np.float64).reshape(-1, 2)
    aero_i, aero_f, aero_grid, aero_tab = _aero_arrays(bodies)
    canopy_f, canopy_table, body_can = _canopy_arrays(system, pm.canopy_state, pm.canopy_done)
    atm = _atmosphere_arrays(system.atmosphere)
    atm_table = np.ascontiguousarray(
        np.column_stack([atm.pop("atm_alt"), atm.pop("atm_log_rho"), atm.pop("atm_a")])
    )
    wind_table = np.ascontiguousarray(
        np.column_stack([wind.altitude, wind.east, wind.north, wind.up]).astype(float)
    )
    gust = wind.gust
    canopies = canopy_bodies(system)
    return cp.RHSParams(
        mu=float(planet.mu),
        r_eq=float(planet.r_equator),
        r_pol=float(planet.r_polar),
        omega_planet=float(planet.omega),
        j2=float(planet.j2),
        j3=float(planet.j3),
        j4=float(planet.j4),
        atm_scale=float(system.atmosphere.density_scale),
        atm_table=atm_table,
        **atm,
        wind_table=wind_table,
        wind_scale=float(wind.scale),
        wind_on=int(wind.blows),
        gust_t0=float(gust.start_time) if gust else 0.0,
        gust_duration=float(gust.duration) if gust else 0.0,
        gust_e=float(gust.amplitude_enu[0]) if gust else 0.0,
        gust_n=float(gust.amplitude_enu[1]) if gust else 0.0,
        gust_u=float(gust.amplitude_enu[2]) if gust else 0.0,
        body_i=i64(
            [
                [b.dof, off, s0, n0, *can, int(b.name in canopies)]
                for b, off, (s0, n0), can in zip(bodies, offsets, body_cdt, body_can, strict=True)
            ]
        ).reshape(nb, cp.BI_WIDTH),
        cd_table=cd_table,
        canopy_f=canopy_f,
        canopy_table=canopy_table,
        body_f=body_f,
        body_inertia=np.ascontiguousarray(np.stack([inertia, inertia_inv], axis=1)),
        aero_i=aero_i,
        aero_f=aero_f,
        aero_grid=aero_grid,
        aero_tab=aero_tab,
        pt_i=i64([[k, i] for k, i in zip(pt_kind, pt_index, strict=False)]).reshape(-1, 2),
        pt_r_B=f64(pt_r_B).reshape(-1, 3),
        line_topo=line_topo,
        line_f=line_f,
        conf_i=i64(
            [[m, o, e] for m, o, e in zip(conf_model, conf_offset, conf_ep_index, strict=False)]
        ).reshape(-1, 3),
        conf_mass=f64([c.mass for c in system.confluences]),
        n_ep=n_ep,
        ep_f_tol=float(solver.f_tol),
        ep_f_rel=float(solver.f_rel),
        ep_x_tol=float(solver.x_tol),
        ep_max_iter=int(solver.max_iter),
        damping_onset=float(solver.damping_onset),
        damping_rate=DAMPING_RATES.index(solver.damping_rate),
        n_state=layout.size,
    )


_LAWS = {"exponent": cp.LAW_EXPONENT, "table": cp.LAW_TABLE, "instant": cp.LAW_INSTANT}


def stage_cds(system: System, body_name: str, stage) -> float:
    """Drag area [m^2] a canopy stage inflates to: its own, or the body's CD*Sref."""
    if stage.cds is not None:
        return float(stage.cds)
    body = next(b for b in system.bodies if b.name == body_name)
    return float(body.cd * body.sref)


def _canopy_arrays(system: System, state, done=frozenset()):
    """canopy_f (rows, CF_WIDTH), canopy_table (rows, 2) and (start, rows) per body; a
    stage in ``done`` (its fill is over) is written as an instant stage."""
    names = [b.name for b in system.bodies]
    body_can = [(0, 0)] * len(names)
    rows: list = []
    table: list = []
    for can in system.canopies:
        start = len(rows)
        c0 = float(can.cds_initial)
        rows.append([-np.inf, 0.0, 1.0, c0, c0, cp.LAW_INSTANT, 0, 0])
        started = {k: (t0, tf, frm) for body, k, t0, tf, frm in state if body == can.body}
        for k, stage in enumerate(can.stages, start=1):
            t0, tf, frm = started.get(k, (np.inf, 0.0, 0.0))
            inf = stage.inflation
            rows.append(
                [
                    t0,
                    tf,
                    inf.n,
                    frm,
                    stage_cds(system, can.body, stage),
                    cp.LAW_INSTANT if (can.body, k) in done else _LAWS[inf.law],
                    len(table),
                    len(inf.tau),
                ]
            )
            table.extend(zip(inf.tau, inf.cds_fraction, strict=True))
        body_can[names.index(can.body)] = (start, len(rows) - start)
    canopy_f = np.array(rows, dtype=np.float64).reshape(-1, cp.CF_WIDTH)
    canopy_table = np.array(table or [(0.0, 0.0)], dtype=np.float64).reshape(-1, 2)
    return canopy_f, canopy_table, body_can


def enu_to_N(lat: float, lon: float, t: float, omega: float) -> np.ndarray:
    """DCM (3, 3) from local east-north-up to N at time t (columns E, N, U in N)."""
    dcm = dcm_PL(lat, lon)
    return np.column_stack([rotate_P_to_N(dcm[:, i].copy(), omega, t) for i in range(3)])


def nominal_dcm_LB() -> np.ndarray:
    """Body axes in local ENU for the nominal attitude: +x up, +y east, +z north."""
    return np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def initial_state_vector(run: RunSpec, pm: PhaseModel) -> np.ndarray:
    """Inertial state vector (layout of ``pm``) from ``run.initial``."""
    system = pm.system
    planet = system.planet
    layout = pm.layout
    t0 = run.initial.time
    w = np.array([0.0, 0.0, planet.omega])
    y = np.zeros(layout.size)
    inits = {bi.name: bi for bi in run.initial.bodies}
    placed: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}  # r_N, v_N, C_NL

    def place(name: str, depth: int = 0):
        if name in placed:
            return placed[name]
        if depth > len(inits) + 1:
            raise ValueError(f"initial state: circular relative_to chain at {name!r}")
        bi = inits[name]
        if bi.relative_to:
            r_ref, v_ref, _ = place(bi.relative_to, depth + 1)
            r_P_ref = rotate_N_to_P(np.asarray(r_ref, dtype=float), planet.omega, t0)
            lat, lon, _ = geodetic_from_P(r_P_ref, planet.r_equator, planet.r_polar)
            C_NL = enu_to_N(lat, lon, t0, planet.omega)
            r_N = r_ref + C_NL @ np.array(bi.offset_enu, dtype=float)
            v_N = np.cross(w, r_N) + C_NL @ np.array(bi.velocity_enu, dtype=float)
        else:
            r_P = P_from_geodetic(
                bi.latitude, bi.longitude, bi.altitude, planet.r_equator, planet.r_polar
            )
            r_N = rotate_P_to_N(r_P, planet.omega, t0)
            C_NL = enu_to_N(bi.latitude, bi.longitude, t0, planet.omega)
            v_N = np.cross(w, r_N) + C_NL @ np.array(bi.velocity_enu, dtype=float)
        placed[name] = (r_N, v_N, C_NL)
        return placed[name]

    for body in system.bodies:
        r_N, v_N, C_NL = place(body.name)
        bi = inits[body.name]
        y[layout.slice(f"{body.name}.r_BN_N")] = r_N
        y[layout.slice(f"{body.name}.v_BN_N")] = v_N
        if body.dof == 6:
            dcm_NB = C_NL @ nominal_dcm_LB() @ euler321_dcm(*bi.euler)
            y[layout.slice(f"{body.name}.q_NB")] = quat_from_dcm(np.ascontiguousarray(dcm_NB))
            y[layout.slice(f"{body.name}.omega_BN_B")] = np.array(bi.omega_B, dtype=float)
    cinits = {ci.name: ci for ci in run.initial.confluences}
    for conf in system.confluences:
        if pm.conf_model(conf.name) != "point_mass":
            continue
        if conf.name not in cinits:
            raise ValueError(f"point-mass confluence {conf.name!r} needs an initial state")
        ci = cinits[conf.name]
        r_ref, v_ref, C_NL = place(ci.relative_to)
        r_N = r_ref + C_NL @ np.array(ci.offset_enu, dtype=float)
        v_N = v_ref + np.cross(w, r_N - r_ref) + C_NL @ np.array(ci.velocity_enu, dtype=float)
        y[layout.slice(f"{conf.name}.r_CN_N")] = r_N
        y[layout.slice(f"{conf.name}.v_CN_N")] = v_N
    return y
