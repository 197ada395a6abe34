"""The event-phased executive: ``simulate(run) -> Trajectory``.

A run is a sequence of phases; each phase integrates the compiled loop
(``core.integrate.run_phase``) until its end event, then the next phase's model
changes are applied (new parameters, never mutation) and integration restarts
from the same state.  Every line's slack/taut transition is logged as an event
in every phase; the integrator steps exactly onto it.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time as _time

import numpy as np

from posttraj.core import guard as cg
from posttraj.core import integrate as ci
from posttraj.core.confluence import DAMP_BDF2, EP_CONVERGED, EP_STATUS_NAMES
from posttraj.core.kinematics import dcm_NB
from posttraj.core.params import (
    MP_DR0_B,
    MP_DT_B,
    MP_KINK,
    MP_R0_A,
    MP_RATE,
    MP_REL_A,
    MP_REL_B,
    MP_WIDTH,
    S_R,
    S_V,
    TAUT_STRETCH,
)
from posttraj.core.planet import (
    dcm_PL,
    geodetic_from_P,
    geodetic_N,
    rotate_N_to_P,
    rotate_P_to_N,
)
from posttraj.core.rhs import RESTART_DT, TRAPEZOID, Memory, advance_memory, rhs
from posttraj.executive import canopy, interrupt
from posttraj.executive.ranges import altitude_tolerance, range_exits
from posttraj.executive.result import (
    EventRecord,
    Peak,
    Peaks,
    RunStatus,
    Touchdown,
    Trajectory,
)
from posttraj.model.checks import (
    GUST_STEPS,
    check_phase_added_mass,
    check_run_choices,
    check_run_steps,
    require_valid,
)
from posttraj.model.paths import set_system_value
from posttraj.model.spec import Phase, RunSpec
from posttraj.model.system import (
    PhaseModel,
    RowLayout,
    build_params,
    canopy_bodies,
    initial_state_vector,
    n_body_states,
)

log = logging.getLogger(__name__)

_KIND_CODES = {
    "phase_time": ci.EV_PHASE_TIME,
    "altitude": ci.EV_ALTITUDE,
    "speed": ci.EV_SPEED,
    "dynamic_pressure": ci.EV_DYNAMIC_PRESSURE,
    "tension": ci.EV_TENSION,
    "taut": ci.EV_LINE_LENGTH,
    "slack": ci.EV_LINE_LENGTH,
}


def _apply_phase(pm: PhaseModel, phase: Phase, t_start: float) -> PhaseModel:
    system = pm.system
    conf_models = dict(pm.conf_models)
    conf_names = {c.name for c in system.confluences}
    for path, value in phase.set:
        name, _, key = path.partition(".")
        if name in conf_names and key == "model":
            conf_models[name] = str(value)
        else:
            system = set_system_value(system, path, value)
    fills = dict((b, (t0, d, f)) for b, t0, d, f in pm.fills)
    for body in phase.fill:
        fills[body] = (t_start, phase.fill_time, phase.fill_initial_fraction)
    return PhaseModel(
        system=system,
        released=pm.released | frozenset(phase.release),
        conf_models=tuple(sorted(conf_models.items())),
        fills=tuple((b, *v) for b, v in sorted(fills.items())),
        canopy_state=pm.canopy_state,  # run state: carried over phase boundaries
        canopy_done=pm.canopy_done,
    )


def _event_row(system, ev) -> tuple[int, int, float, int]:
    """(kind code, target index, value, direction) of an event that is not a time."""
    code = _KIND_CODES[ev.kind]
    direction = ev.direction
    if ev.kind == "taut":
        direction = 1
    elif ev.kind == "slack":
        direction = -1
    if code in (ci.EV_TENSION, ci.EV_LINE_LENGTH):
        names = [ln.name for ln in system.lines]
    else:
        names = [b.name for b in system.bodies]
    target = names.index(ev.target) if code != ci.EV_PHASE_TIME else 0
    # a line's taut/slack event: g = stretch - the threshold of the side it comes from
    # (core.integrate._line_thresholds; the loop sets it from the side at its start)
    value = TAUT_STRETCH if code == ci.EV_LINE_LENGTH else float(ev.value)
    return code, target, value, direction


def _events(pm: PhaseModel, phase: Phase, ground_altitude: float = 0.0, triggers=()):
    """Event arrays for one phase: [phase end?] + ground per body + line state per line
    + recontacts + the armed canopy triggers that are events (``triggers``, last).

    Returns (``core.integrate.Events``, labels) where labels[i] is
    (name_rising, name_falling, role, target, value); a trigger's role is its index in
    ``triggers``.
    """
    system = pm.system
    body_names = [b.name for b in system.bodies]
    line_names = [ln.name for ln in system.lines]
    rows: list[tuple] = []
    end = phase.end
    if end.kind in _KIND_CODES:
        code = _KIND_CODES[end.kind]
        direction = end.direction
        if end.kind == "taut":
            direction = 1
        elif end.kind == "slack":
            direction = -1
        names = line_names if code in (ci.EV_TENSION, ci.EV_LINE_LENGTH) else body_names
        target = names.index(end.target) if code != ci.EV_PHASE_TIME else 0
        rows.append(
            (
                code,
                target,
                float(end.value),
                direction,
                True,
                ("phase_end", "phase_end", "phase_end", end.target, float(end.value)),
            )
        )
    for i, name in enumerate(body_names):
        rows.append(
            (
                ci.EV_ALTITUDE,
                i,
                float(ground_altitude),
                -1,
                True,
                ("ground", "ground", "ground", name, float(ground_altitude)),
            )
        )
    for i, ln in enumerate(system.lines):
        if ln.name in pm.released:
            continue
        rows.append(
            (
                ci.EV_LINE_LENGTH,
                i,
                0.0,
                0,
                False,
                (f"{ln.name}.taut", f"{ln.name}.slack", "line", ln.name, float("nan")),
            )
        )
    # the end of the damping ramp of a damped line, where its tension rises by C L_dot
    # within ~1e-5 m of stretch: stepped onto (not logged), so that no step straddles
    # the jump (docs/PHYSICS.md).  Every damped line whose rate is kinematic: a line
    # between bodies or point-mass confluences always (its L_dot is exact), a line at
    # an equilibrium point with the BDF2 rate (not the paper's backward difference)
    eps = {c.name for c in system.confluences if pm.conf_model(c.name) == "equilibrium"}
    kinematic_ep = system.solver.damping_rate == "bdf2"
    for i, ln in enumerate(system.lines):
        if ln.name in pm.released or not ln.c > 0:
            continue
        if kinematic_ep or not ({ln.end_a, ln.end_b} & eps):
            rows.append((ci.EV_DAMPING_ONSET, i, 0.0, 1, False, ("", "", "onset", ln.name, 0.0)))
    nb = len(body_names)
    for rc in system.recontacts:
        a, b = body_names.index(rc.body_a), body_names.index(rc.body_b)
        lab = (rc.name, rc.name, "recontact", f"{rc.body_a}-{rc.body_b}", float(rc.distance))
        rows.append((ci.EV_DISTANCE, a * nb + b, float(rc.distance), -1, False, lab))
    for j, trig in enumerate(triggers):
        rows.append((*_event_row(system, trig.event), True, ("", "", j, trig.body, math.nan)))
    table = np.zeros((len(rows), 4), dtype=np.int64)
    table[:, ci.EVC_KIND] = [r[0] for r in rows]
    table[:, ci.EVC_TARGET] = [r[1] for r in rows]
    table[:, ci.EVC_DIRECTION] = [r[3] for r in rows]
    table[:, ci.EVC_TERMINAL] = [int(r[4]) for r in rows]
    value = np.array([r[2] for r in rows], dtype=np.float64)
    return ci.Events(table, value), [r[5] for r in rows]


def _switch_layout(y, old: PhaseModel, new: PhaseModel, t, mem: Memory, pc, prel, rate=None):
    """Map the state between layouts when a confluence changes model.  ``rate`` (n_conf, 3):
    confluence velocities relative to body 0 [m/s] (None: backward difference)."""
    if old.layout == new.layout:
        return y
    nbs = n_body_states(new.system)
    y_new = np.zeros(new.layout.size)
    y_new[:nbs] = y[:nbs]
    names = [c.name for c in new.system.confluences]
    for ci_, name in enumerate(names):
        if new.conf_model(name) != "point_mass":
            continue
        sl_r = new.layout.slice(f"{name}.r_CN_N")
        sl_v = new.layout.slice(f"{name}.v_CN_N")
        if old.conf_model(name) == "point_mass":
            y_new[sl_r] = y[old.layout.slice(f"{name}.r_CN_N")]
            y_new[sl_v] = y[old.layout.slice(f"{name}.v_CN_N")]
        else:  # from an equilibrium point: position, and its velocity (see advance_memory)
            y_new[sl_r] = pc[ci_]
            dt = t - mem.t
            v0 = y[old.layout.slice(f"{old.system.bodies[0].name}.v_BN_N")]
            if rate is not None:
                y_new[sl_v] = v0 + rate[ci_]
            else:  # the paper's backward difference
                y_new[sl_v] = v0 + ((prel[ci_] - mem.points[ci_, :3]) / dt if dt > 0 else 0.0)
    return y_new


def _seed_new_equilibrium_points(points, t_a, t, y, old: PhaseModel, new: PhaseModel) -> None:
    """Memory rows (``points`` (n_conf, MP_WIDTH), written in place) of the confluences
    that ``new`` makes equilibrium points and ``old`` had as point masses (state ``y``,
    old layout, at time t; the memory's point A is at ``t_a``).

    A point mass's row is not kept up to date (only an equilibrium point's history feeds
    the damping rate): left stale from before the point-mass phase, the first solve
    predicted the point tens of metres away and a velocity of ~1e5 m/s, and the phase
    started with every one of its lines slack (tension 0 with the lines stretched).  The
    history written here is the point mass's own motion, straight at its velocity (and
    body 0's at its own), through point A and, if the memory has one, point B
    (core.rhs.ep_prediction), so the first rate is the point mass's velocity.
    """
    tau = t - t_a
    if not (math.isfinite(tau) and tau > 0.0):
        return
    b0 = old.system.bodies[0].name
    origin = y[old.layout.slice(f"{b0}.r_BN_N")]
    v0 = y[old.layout.slice(f"{b0}.v_BN_N")]
    r0_a = origin - tau * v0
    b = points[0, MP_DT_B] if len(points) else -1.0  # ep_prediction reads row 0's
    for c, conf in enumerate(new.system.confluences):
        if old.conf_model(conf.name) != "point_mass" or new.conf_model(conf.name) == "point_mass":
            continue
        r_c = y[old.layout.slice(f"{conf.name}.r_CN_N")]
        v_c = y[old.layout.slice(f"{conf.name}.v_CN_N")]
        p_a = r_c - tau * v_c  # N position at t_a
        points[c, MP_REL_A : MP_REL_A + 3] = p_a - r0_a
        points[c, MP_RATE : MP_RATE + 3] = v_c - v0  # warm start: rel. position at t
        points[c, MP_R0_A : MP_R0_A + 3] = r0_a
        if b == TRAPEZOID:  # MP_REL_B then holds the velocity at A
            points[c, MP_REL_B : MP_REL_B + 3] = v_c
        elif b > 0.0:
            points[c, MP_REL_B : MP_REL_B + 3] = (p_a - b * v_c) - (r0_a - b * v0)
            points[c, MP_DR0_B : MP_DR0_B + 3] = -b * v0


def _initial_memory(P, t0, y0, h) -> Memory:
    """Memory for the evaluations from t0: lengths and points of the solve with no
    damping (L_dot = 0), dated ``lag`` before t0.

    An equilibrium point joined by damped lines is a first-order system: its position
    at t0 is the initial condition (the undamped solve's), its velocity there follows
    from the balance with the bodies' velocities.  With the kinematic rate the point's
    velocity is ``c0 (p - p_hat)``, ``c0 ~ 1 / lag`` from this memory, so the state at t0
    is that of backward Euler over ``lag``: the run's start is a kink, whose right-hand
    velocity is found as at every kink (``core.rhs.step_memory``), over RESTART_DT.
    Dated one step ``h`` before t0 (as it was) the t0 state was the point's relaxation
    over a step that never happened: a riser stretched 1 cm, lander at 20 m/s, read
    870 N at dt 0.01 s, 3306 N at 1e-3 and 6896 N at 1e-4 against the balance's ~6.9 kN.
    The paper's backward difference keeps one step ``h`` (its rate reads lengths, and
    at t0 the bodies' velocities do not enter it either way).
    """
    lag = RESTART_DT if P.damping_rate == DAMP_BDF2 and P.n_ep > 0 else h
    nl = P.line_topo.shape[0]
    nc = P.conf_i.shape[0]
    from posttraj.core.rhs import body_dcms, point_positions

    o0 = P.body_offset[0]
    origin = y0[o0 + S_R : o0 + S_R + 3].copy()
    pos, _ = point_positions(
        y0, P.pt_i, P.pt_r_B, P.body_i, P.conf_i, body_dcms(y0, P.body_i), origin
    )
    known = [
        pos[i]
        for i in range(len(P.pt_kind))
        if not (P.pt_kind[i] == 1 and P.conf_model[P.pt_index[i]] == 0)
    ]
    guess = np.mean(known, axis=0) if known else np.zeros(3)
    mem_p = np.zeros((nc, MP_WIDTH))
    mem_p[:, :3] = guess
    out = rhs(t0, y0, P, Memory(-math.inf, np.zeros(nl), mem_p, np.zeros(nl)))
    mem_p[:, :3] = out.conf_rel_N
    # the points moved with body 0 over the last step (the all-slack rule's motion)
    mem_p[:, MP_R0_A : MP_R0_A + 3] = origin - lag * y0[o0 + S_V : o0 + S_V + 3]
    mem_p[:, MP_KINK] = 1.0
    # a line starts virgin: its peak strain is its initial strain (0 if slack)
    return Memory(t0 - lag, out.lengths.copy(), mem_p, out.peaks.copy())


def _start(run: RunSpec):
    """The run's start as :func:`simulate` begins it: (pm, P, y, mem, marked, pending)
    after the first phase's changes, the deployments and the canopy stages whose timers
    are due at t0 (their records in ``pending``), with the memory at t0."""
    t = float(run.initial.time)
    pm = _apply_phase(PhaseModel(run.system), run.phases[0], t)
    y = initial_state_vector(run, pm)
    _check_above_ground(run, pm, y, t)
    P = build_params(pm)
    y = canopy.apply_deployments(run.system, P, y)
    marked: frozenset = frozenset()  # (body, stage) whose end of fill is logged
    pending: list[EventRecord] = []  # canopy events at the run start
    pm, P, marked = _fire_due(pm, P, t, y, t, marked, run.phases[0].name, pending)
    mem = _initial_memory(P, t, y, run.phases[0].dt or run.dt)
    return pm, P, y, mem, marked, pending


def start_events(run: RunSpec, events) -> tuple[list[float] | None, set[tuple[str, int]]]:
    """``events`` (``model.spec.Event``, not 'time') at the run's start, as the first
    phase's loop sees them: after its changes, the deployments, and the canopy stages
    that start at t0.

    Returns ``(g, started)``: g = quantity - value of each event at t0 (for 'taut' and
    'slack', the line's stretch past taut [m]; an altitude the exact geodetic one, not the
    loop's far-away bound), None if the equilibrium points' solve fails there; and the
    ``(body, stage)`` of the canopy stages the run starts at t0 (:func:`_fire_due`).
    """
    t = float(run.initial.time)
    pm, P, y, mem, marked, _ = _start(run)
    pm, P, marked = _fire_due(pm, P, t, y, t, marked, run.phases[0].name, [], mem, t)
    started = {(body, k) for body, k, t0, *_ in pm.canopy_state if t0 == t}
    if not events:
        return [], started
    rows = [_event_row(pm.system, ev) for ev in events]
    g = _event_g(pm, P, t, y, mem, t, rows)
    if g is None:
        return None, started
    out = []
    for ev, r, gi in zip(events, rows, g, strict=True):
        if ev.kind == "altitude":
            o = int(P.body_offset[r[1]]) + S_R
            gi = geodetic_N(y[o : o + 3].copy(), t, P.omega_planet, P.r_eq, P.r_pol)[2] - ev.value
        out.append(float(gi))
    return out, started


def start_distances(run: RunSpec) -> dict[str, float]:
    """The CG distance [m] of each recontact's two bodies at the run's start, by name."""
    pm, _, y, *_ = _start(run)
    r = {b.name: y[pm.layout.slice(f"{b.name}.r_BN_N")] for b in run.system.bodies}
    return {
        rc.name: float(np.linalg.norm(r[rc.body_a] - r[rc.body_b])) for rc in run.system.recontacts
    }


def start_triggers(run: RunSpec) -> tuple[list[tuple[str, int, float]], set[tuple[str, int]]]:
    """The canopy trigger events of ``run`` that already hold at its start.

    Returns ``(held, started)``: ``held`` lists ``(body, stage, g)`` for each trigger event
    (stage 1: line stretch; later stages: disreef) whose g (:func:`start_events`) is on
    the side its direction crosses to; ``started`` the ``(body, stage)`` the run starts
    at t0 (a trigger that holds fires as soon as it is armed: :func:`_holding`).  Events
    that wait for their next crossing (:func:`waits_for_crossing`) are never held; a
    'time' trigger (a timer) is held when its time is before the start (g = t0 - time).
    """
    t0 = float(run.initial.time)
    triggers, held = [], []
    for can in run.system.canopies:
        events = [can.line_stretch] + [st.event for st in can.stages[1:]]
        for k, ev in enumerate(events, start=1):
            if ev is not None and ev.kind == "time":
                if ev.value < t0:  # a timer already past: due as soon as it is armed
                    held.append((can.body, k, t0 - float(ev.value)))
            elif ev is not None and not waits_for_crossing(ev):
                triggers.append((can.body, k, ev))
    g, started = start_events(run, [ev for _, _, ev in triggers])
    held += [
        (body, k, gi)
        for (body, k, ev), gi in zip(triggers, g or [], strict=False)
        if _event_row(run.system, ev)[3] * gi > 0.0
    ]
    return held, started


@interrupt.deferred_interrupts
def simulate(
    run: RunSpec,
    *,
    max_steps: int = 50_000_000,
    on_chunk=None,
    chunk_s: float = 1.0,
    keep_rows=None,
) -> Trajectory:
    """Run ``run`` (a ``RunSpec``) through its phases and return its ``Trajectory``.

    ``on_chunk(columns, units, meta)``, if given, is called with each block of about
    ``chunk_s`` seconds of output rows as soon as it is computed (live viewers).

    ``keep_rows(time)``, if given, chooses the output rows the trajectory keeps: from
    the times (n,) [s] of every output row, the indices (increasing) of those to keep
    (a Monte Carlo campaign's coarse grid).  The columns are then built at those rows
    only, each the same bit for bit as with every row kept, and what is read from the
    rows (table range exits, the largest swing and angle of attack, paid-out lengths)
    is still read from every row.  Not with ``on_chunk``.

    Raises ValueError for a physically impossible model (mass <= 0, L0 <= 0, ...).
    Never raises for a failure during the run: the status and reason say what
    happened, and the trajectory holds everything computed until then.
    """
    wall0 = _time.perf_counter()
    if keep_rows is not None and on_chunk is not None:
        raise ValueError("simulate: keep_rows and on_chunk do not go together")
    system = run.system
    t = float(run.initial.time)
    phases = run.phases
    _check_phases(run)
    pm, P, y, mem, marked, pending = _start(run)
    dt = phases[0].dt or run.dt
    t_run0 = t

    from posttraj.executive.columns import (
        assemble_columns,
        concat_pieces,
        deployment_columns,
    )

    meta = describe(run)
    pieces = []  # assembled columns of each block of rows, with the parameters it ran with
    blocks = []  # with keep_rows: each block's (model, parameters, rows, phase), assembled last
    events: list[EventRecord] = list(pending)
    stats = dict(steps=0, rhs_evals=0, ep_iterations=0, ep_iterations_max=0, ep_residual_max=0.0)
    status, reason = RunStatus.COMPLETED, ""
    touchdown = None
    t_start = t
    # running peaks: value, time, phase of every line tension, then per body
    # |specific force|, dynamic pressure, ... (the rows of core.integrate._track_peaks)
    n_peaks = ci.peak_rows(len(system.lines), len(system.bodies)).n
    peaks = [(-math.inf, math.nan, "")] * n_peaks
    altitude_ends = _altitude_ends(system)
    integrator = run.integrator
    output_dt = run.output_dt
    y_start = y.copy()
    guard = _guard_array(run, pm, y)
    carried_sides: dict[tuple[str, str], int] = {}  # (role, target) -> sign of g
    for iphase, phase in enumerate(phases):
        record_start = True  # a row at every phase start: the state after its set/release
        if iphase > 0:
            new_pm = _apply_phase(pm, phase, t)
            for line in sorted(new_pm.released - pm.released):
                events.append(EventRecord(t, f"{line}.release", phase.name, line))
            # the confluence positions of the last accepted point
            out = rhs(t, y, P, mem)  # P: the ending phase's parameters
            rate = None
            if P.damping_rate == DAMP_BDF2 and P.n_ep > 0:
                adv = advance_memory(t, y, out.lengths, out.conf_rel_N, out.peaks, P, mem)
                rate = adv.points[:, MP_RATE : MP_RATE + 3]
            y_old = y
            y = _switch_layout(y, pm, new_pm, t, mem, out.conf_r_N, out.conf_rel_N, rate)
            if new_pm != pm:  # a model change is a kink: the damping rate restarts
                points = mem.points.copy()
                _seed_new_equilibrium_points(points, mem.t, t, y_old, pm, new_pm)
                points[:, MP_KINK] = 1.0
                mem = Memory(mem.t, mem.lengths, points, mem.peaks)
            pm = new_pm
            P = build_params(pm)
            cg.restart_energy(guard)
        dt = phase.dt or dt
        integrator = phase.integrator or integrator
        output_dt = phase.output_dt or output_dt
        method = ci.METHOD_RK4 if integrator == "rk4" else ci.METHOD_DP54
        pm, P, marked = _fire_due(
            pm, P, t, y, t_run0, marked, phase.name, events, mem, t, _line_sides(carried_sides)
        )
        trig = canopy.armed(pm.system, pm.canopy_state, t_run0, marked)
        ev_trig = [a for a in trig if a.event is not None]
        events_table, labels = _events(pm, phase, run.ground_altitude, ev_trig)
        n_events = len(labels)
        t_stop = run.t_max
        time_end = None
        if phase.end.kind == "time":
            time_end = float(phase.end.value)
        elif phase.end.kind == "phase_time":
            time_end = t + float(phase.end.value)
        if phase.end.kind == "time" and time_end is not None and not time_end > t:
            # an absolute end time already past (an earlier phase ended later than the
            # check could know): integrating "to" it would step backwards in time
            status = RunStatus.ERROR
            reason = (
                f"phase {phase.name!r} starts at t = {t:.6f} s, at or after its end time "
                f"t = {time_end!r} s (end = 'time' is absolute; 'phase_time' gives a duration)"
            )
            break
        if time_end is not None and time_end < t_stop:
            t_stop = time_end
        # the side of each ground and line event carries over from the previous phase
        # (core.integrate.run_phase keeps it unless the new model moved g clearly across)
        side = np.array([carried_sides.get((lab[2], lab[3]), 0) for lab in labels], dtype=np.int64)
        t_phase0 = t
        log.info("phase %s starts at t = %.6f s", phase.name, t)
        cap = int(min(2_000_000, max(64, (t_stop - t) / output_dt + 16)))
        if on_chunk is not None:
            cap = int(max(64, min(cap, chunk_s / output_dt + 16)))
        row_layout = RowLayout.of(pm.system)
        control = ci.StepControl(
            h=float(dt),
            method=method,
            atol=float(system.solver.atol),
            rtol=float(system.solver.rtol),
            t_stop=float(t_stop),
            out_dt=float(output_dt),
            max_steps=0,
        )
        gust_reason = ""  # set if the run stopped where it would step over the gust
        while True:
            # a filling body with added mass: its d(m_a)/dt jumps at the fill's end, so
            # the integration stops there and goes on without the fill (core/aero.py)
            seg_stop = min([t_stop, *(e for e in _added_mass_fill_ends(pm) if e > t)])
            buffers = ci.Buffers(
                rows=np.empty((cap, row_layout.width)),
                ev_t=np.empty(256 + n_events),
                ev_i=np.empty(256 + n_events, dtype=np.int64),
            )
            timers = [a.time for a in trig if a.event is None and a.time > t]
            t_call = min([seg_stop, *timers])
            gust_stop = _unresolved_gust(system, phase.name, float(dt), t, t_call)
            if gust_stop is not None:
                t_call = gust_stop[0]  # stop where the step would start stepping over it
            control = control._replace(
                max_steps=int(max_steps - stats["steps"]), t_stop=float(t_call)
            )
            phase_peaks = _phase_peaks(system, peaks, altitude_ends)
            res = ci.run_phase(
                P,
                y,
                t,
                t_phase0,
                mem,
                control,
                events_table,
                side,
                record_start,
                buffers,
                row_layout.offsets,
                phase_peaks,
                guard,
            )
            interrupt.check()  # a Ctrl-C during the call: raised here, not inside it
            code, t, y, mem, side, st, fail = (
                res.code,
                res.t,
                res.y,
                res.mem,
                res.side,
                res.stats,
                res.failure,
            )
            n_rows, n_ev = res.n_rows, res.n_ev
            rows, ev_t, ev_i = buffers
            record_start = False
            if keep_rows is None:
                piece = assemble_columns(pm, P, rows[:n_rows], phase.name)
                pieces.append(piece)
                if on_chunk is not None and n_rows:
                    on_chunk(piece.columns, piece.units, meta)
            else:
                blocks.append((pm, P, rows[:n_rows], phase.name))
            fired = []  # armed canopy triggers whose event happened in this call
            ended = False  # the phase's end event (or the ground) happened
            for k in range(n_ev):
                idx = abs(int(ev_i[k])) - 1
                rising = ev_i[k] > 0
                lab = labels[idx]
                if lab[2] == "onset":
                    continue
                d = int(events_table.i[idx, ci.EVC_DIRECTION])
                crossed = d == 0 or (d > 0) == rising
                if isinstance(lab[2], int):
                    if crossed and float(ev_t[k]) == t:
                        fired.append(ev_trig[lab[2]])
                    continue
                if lab[2] in ("phase_end", "ground") and not crossed:
                    # a phase ending on 'taut' or 'slack' watches a line-length g, which
                    # the loop logs in both directions: the other one is no phase end
                    continue
                if lab[2] in ("phase_end", "ground") and float(ev_t[k]) == t:
                    ended = True
                name = lab[0] if rising else lab[1]
                events.append(EventRecord(float(ev_t[k]), name, phase.name, lab[3], lab[4]))
            _merge_peaks(peaks, phase_peaks, phase.name, len(system.lines), len(system.bodies))
            stats["steps"] += st.n_steps
            stats["rhs_evals"] += st.n_rhs
            stats["ep_iterations"] += st.ep_iterations
            stats["ep_iterations_max"] = max(stats["ep_iterations_max"], st.ep_iterations_max)
            stats["ep_residual_max"] = max(stats["ep_residual_max"], float(st.ep_residual_max))
            if code == ci.LOOP_ROWS_FULL:
                continue
            if code not in (ci.LOOP_STOP_TIME, ci.LOOP_TERMINAL_EVENT):
                break  # a failure
            gust_reason = _stopped_at_gust(gust_stop, code, t)
            if gust_reason:
                break
            # canopy stages that start (or fills that end) now: new parameters
            for a in fired:
                pm, recs = canopy.start_stage(pm, P, t, y, a, phase.name)
                events.extend(recs)
                P = build_params(pm)
            sides = {(lab[2], lab[3]): int(s) for lab, s in zip(labels, side, strict=True)}
            pm, P, marked = _fire_due(
                pm, P, t, y, t_run0, marked, phase.name, events, mem, t_phase0, _line_sides(sides)
            )
            if code == ci.LOOP_STOP_TIME and seg_stop < t_stop and t_call == seg_stop:
                pm = _end_fills(pm, t)  # an added-mass fill ended: full size from now
                P = build_params(pm)
            if ended or (code == ci.LOOP_STOP_TIME and t_call >= t_stop):
                break
            trig = canopy.armed(pm.system, pm.canopy_state, t_run0, marked)
            ev_trig = [a for a in trig if a.event is not None]
            n_keep = sum(1 for lab in labels if not isinstance(lab[2], int))
            events_table, labels = _events(pm, phase, run.ground_altitude, ev_trig)
            n_events = len(labels)
            side = np.concatenate([side[:n_keep], np.zeros(len(ev_trig), np.int64)])
        for lab, sign in zip(labels, side, strict=True):
            if lab[2] in ("ground", "line"):
                carried_sides[(lab[2], lab[3])] = int(sign)
        if gust_reason:
            status, reason = RunStatus.ERROR, gust_reason
            break
        if code == ci.LOOP_TERMINAL_EVENT:  # the phase's end event, or a body at the ground
            ground = [e for e in events if e.event == "ground" and e.time == t]
            if ground:
                body = ground[0].target
                touchdown = touchdown_conditions(run, pm, body, t, y, y_start, t_start)
                if run.touchdown == "expected":
                    status = RunStatus.LANDED
                    reason = (
                        f"{body} touched down at t = {t:.6f} s in phase {phase.name!r}: "
                        f"{touchdown.vertical_speed:.3g} m/s vertical, "
                        f"{touchdown.horizontal_speed:.3g} m/s horizontal"
                    )
                else:
                    status = RunStatus.GROUND_IMPACT
                    reason = (
                        f"{body} reached the ground at t = {t:.6f} s in phase {phase.name!r} "
                        f"(the deck says touchdown = 'failure')"
                    )
                break
        elif code == ci.LOOP_STOP_TIME:
            if time_end is None or t < time_end - 1e-12:
                status = RunStatus.MAX_TIME
                reason = (
                    f"t_max = {run.t_max} s reached in phase {phase.name!r} before its end event"
                )
                break
            events.append(EventRecord(t, "phase_end", phase.name, "", float(phase.end.value)))
        else:
            status, reason = _failure(code, fail, phase, P, pm)
            unstable = _instability(guard, system, code, phase, peaks, _dt_advice(run, phase))
            if unstable:
                status, reason = RunStatus.NUMERICAL_INSTABILITY, unstable
            break
        log.info("phase %s ends at t = %.6f s", phase.name, t)
    if status is RunStatus.COMPLETED:
        events.append(EventRecord(t, "run_end", phases[-1].name))
    elif status is RunStatus.LANDED:
        events.append(EventRecord(t, "run_end", phase.name))
    else:
        events.append(EventRecord(t, "run_failed", phase.name, "", float("nan")))
    keep = None
    if keep_rows is not None:
        times = [
            rows[:, RowLayout.of(b_pm.system).slice("time").start] for b_pm, _, rows, _ in blocks
        ]
        keep = np.asarray(keep_rows(np.concatenate(times)), dtype=np.int64)
        start = 0
        for b_pm, b_P, rows, name in blocks:
            local = keep[(keep >= start) & (keep < start + len(rows))] - start
            pieces.append(assemble_columns(b_pm, b_P, rows, name, keep=local))
            start += len(rows)
    columns, units, series = concat_pieces(pieces)
    deployment_columns(system, columns, units, series, keep)
    run_peaks = _peaks_of(system, peaks)
    exits = range_exits(system, series, run_peaks)
    warnings = tuple(e.message() for e in exits) + canopy.never_filling(pm)
    if status.ok:  # a failed run stopped early: its later stages are not news
        warnings += canopy.stages_never_started(pm)
    if exits:
        last = events.pop()  # run_end / run_failed stays last
        for e in exits:
            events.append(EventRecord(e.time, e.event, e.phase, e.body, e.bound))
        events.sort(key=lambda e: e.time)  # stable: the loop's order at equal times
        events.append(last)
        if run.strict and status.ok:
            status = RunStatus.TABLE_RANGE
            reason = f"strict run: {exits[0].message()}"
    excess = float(guard[-1, cg.EC_MAX_RATIO])
    stats["energy_excess_max"] = excess if math.isfinite(excess) else float("nan")
    stats["wall_time_s"] = _time.perf_counter() - wall0
    return Trajectory(
        columns,
        units,
        tuple(events),
        status,
        reason,
        stats,
        meta,
        run_peaks,
        touchdown,
        warnings,
    )


def touchdown_conditions(run, pm, body, t, y, y0, t0) -> Touchdown:
    """The conditions of ``body`` at the ground at time t (state y), and its drift from
    its position at the run's start (state y0 at t0), on the start's local level."""
    planet = run.system.planet
    omega = float(planet.omega)
    layout = pm.layout
    r_N = y[layout.slice(f"{body}.r_BN_N")]
    v_N = y[layout.slice(f"{body}.v_BN_N")]
    w = np.array([0.0, 0.0, omega])
    r_P = rotate_N_to_P(np.ascontiguousarray(r_N), omega, t)
    v_P = rotate_N_to_P(np.ascontiguousarray(v_N - np.cross(w, r_N)), omega, t)
    lat, lon, alt = geodetic_from_P(r_P, planet.r_equator, planet.r_polar)
    C_PL = dcm_PL(lat, lon)  # local east, north, up -> P
    v_enu = C_PL.T @ v_P
    tilt = None
    if any(name == f"{body}.q_NB" for name, _, _ in layout.blocks):
        q_NB = np.ascontiguousarray(y[layout.slice(f"{body}.q_NB")])
        x_N = dcm_NB(q_NB / np.linalg.norm(q_NB))[:, 0]  # body +x (up at zero Euler angles)
        up_N = rotate_P_to_N(np.ascontiguousarray(C_PL[:, 2]), omega, t)
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(x_N @ up_N)))))
    start_layout = PhaseModel(run.system).layout
    r0_P = rotate_N_to_P(np.ascontiguousarray(y0[start_layout.slice(f"{body}.r_BN_N")]), omega, t0)
    lat0, lon0, _ = geodetic_from_P(r0_P, planet.r_equator, planet.r_polar)
    drift = dcm_PL(lat0, lon0).T @ (r_P - r0_P)
    return Touchdown(
        body=body,
        time=float(t),
        vertical_speed=float(-v_enu[2]),
        horizontal_speed=float(math.hypot(v_enu[0], v_enu[1])),
        tilt_deg=tilt,
        latitude_deg=math.degrees(lat),
        longitude_deg=math.degrees(lon),
        altitude=float(alt),
        drift_east=float(drift[0]),
        drift_north=float(drift[1]),
        drift=float(math.hypot(drift[0], drift[1])),
    )


def _unresolved_gust(system, phase: str, dt: float, t: float, t_call: float):
    """(t_stop, reason) if the integration from t to t_call would reach into the gust with
    a step dt longer than its duration / ``GUST_STEPS`` (it could step over it: a run
    that says nothing of a gust it never felt); t_stop is where to stop (the gust's
    start, or t inside it).  None if the gust is resolved or not reached."""
    gust = system.wind.gust
    if gust is None or not gust.duration > 0 or dt <= gust.duration / GUST_STEPS:
        return None
    g0, g1 = gust.start_time, gust.start_time + gust.duration
    if t_call <= g0 or t >= g1:
        return None
    return max(t, g0), (
        f"phase {phase!r} steps at dt = {dt!r} s into the gust at t = {g0!r}-{g1!r} s, "
        f"which lasts {gust.duration!r} s: it needs dt <= {gust.duration / GUST_STEPS:.3g} s "
        f"({GUST_STEPS} steps a gust) or it can be stepped over; stopped at its start"
    )


def _stopped_at_gust(gust_stop, code: int, t: float) -> str:
    """The reason if a ``run_phase`` call ended (code) at the gust's stop of
    :func:`_unresolved_gust`, else ''."""
    if gust_stop is not None and code == ci.LOOP_STOP_TIME and t >= gust_stop[0]:
        return gust_stop[1]
    return ""


def _altitude_ends(system) -> tuple[float, float]:
    """The altitudes [m] beyond which a body leaves an altitude table (atmosphere, wind):
    (the highest bottom, the lowest top), each a tolerance outside; -inf, inf: none."""
    from posttraj.executive.ranges import end_tolerance, table_ranges

    low, high = -math.inf, math.inf
    for rng in table_ranges(system):
        if rng.quantity == "altitude":
            tol = end_tolerance(system, "altitude", rng.low, rng.high)
            low, high = max(low, rng.low - tol), min(high, rng.high + tol)
    return low, high


def _phase_peaks(system, peaks: list, altitude_ends: tuple[float, float]) -> np.ndarray:
    """The peaks array of one ``run_phase`` call: -inf, but for the rows of altitude
    beyond the tables' ends, which start at those ends or at the run's extremes so far
    (``core.integrate._track_altitude`` solves an altitude only where it could pass them)."""
    nb = len(system.bodies)
    pk = ci.peak_rows(len(system.lines), nb)
    out = np.full((pk.n, 2), -np.inf)
    low, high = altitude_ends
    for b in range(nb):
        out[pk.altitude_high + b, 0] = max(high, peaks[pk.altitude_high + b][0])
        out[pk.altitude_low + b, 0] = max(-low, peaks[pk.altitude_low + b][0])
    return out


def _merge_peaks(peaks: list, phase_peaks: np.ndarray, phase: str, nl: int, nb: int) -> None:
    """Raise the run's peaks (in place) with those of one ``run_phase`` call (rows it
    raised: with a time).  The rows of each body's load at the canopies' total peak
    follow that total's row."""
    pk = ci.peak_rows(nl, nb)
    shares = range(pk.load_at_total, pk.load_at_total + nb)
    for i, (value, time) in enumerate(phase_peaks):
        if i in shares or not math.isfinite(time):
            continue
        if value > peaks[i][0]:
            peaks[i] = (float(value), float(time), phase)
            if i == pk.canopy_total:
                for b in shares:
                    peaks[b] = (float(phase_peaks[b, 0]), float(phase_peaks[b, 1]), phase)


def _peaks_of(system, peaks: list) -> Peaks:
    pk = ci.peak_rows(len(system.lines), len(system.bodies))

    def pick(offset, names):
        return {
            name: Peak(*peaks[offset + i])
            for i, name in enumerate(names)
            if math.isfinite(peaks[offset + i][0])
        }

    def low(picked):  # the rows of minus the least value
        return {name: Peak(-p.value, p.time, p.phase) for name, p in picked.items()}

    bodies = [b.name for b in system.bodies]
    total = pick(pk.canopy_total, ["total"]).get("total")
    canopies = canopy_bodies(system)
    at_total = pick(pk.load_at_total, bodies) if total else {}
    return Peaks(
        tension=pick(pk.tension, [ln.name for ln in system.lines]),
        acceleration=pick(pk.acceleration, bodies),
        dynamic_pressure=pick(pk.dynamic_pressure, bodies),
        line_load=pick(pk.line_load, bodies),
        canopy_load=total,
        canopy_load_at_peak={b: v.value for b, v in at_total.items() if b in canopies},
        drag=pick(pk.drag, bodies),
        swing=pick(pk.swing, bodies),
        alpha_total=pick(pk.alpha_total, bodies),
        table_alpha_low=low(pick(pk.table_alpha_low, bodies)),
        table_mach=pick(pk.table_mach, bodies),
        table_mach_low=low(pick(pk.table_mach_low, bodies)),
        altitude_high=pick(pk.altitude_high, bodies),
        altitude_low=low(pick(pk.altitude_low, bodies)),
    )


def _added_mass_fill_ends(pm: PhaseModel) -> list[float]:
    """End times [s] of the fills of bodies that have added mass."""
    model = {b.name: b.added_mass_model for b in pm.system.bodies}
    return [t0 + d for b, t0, d, _ in pm.fills if d > 0 and model.get(b, "none") != "none"]


def _end_fills(pm: PhaseModel, t: float) -> PhaseModel:
    """``pm`` without the added-mass fills that have ended by ``t`` (full size from now)."""
    model = {b.name: b.added_mass_model for b in pm.system.bodies}
    keep = tuple(
        f for f in pm.fills if not (model.get(f[0], "none") != "none" and f[1] + f[2] <= t)
    )
    return dataclasses.replace(pm, fills=keep)


def _line_sides(sides: dict) -> dict[str, int]:
    """{line name: +1 taut, -1 slack} from the loop's event sides {(role, target): sign}
    (the lines' taut/slack events; 0, no side yet, left out)."""
    return {target: int(s) for (role, target), s in sides.items() if role == "line" and s}


def _holding(pm, P, t, y, mem, t_phase0, trig, line_sides=None) -> list:
    """The armed event triggers of ``trig`` whose condition already holds at (t, y): a
    directed event with g = quantity - value already on the far side of zero, e.g. a
    disreef 'altitude' falling through 2990 m armed at 2980 m, or a stretch line taut
    when the run starts.  Its crossing is over, so its event would never come; like a
    timer already past, it fires at once.  Not a line load's way down ('slack', or a
    'tension' falling): a line is slack and unloaded before its load comes, so there the
    trigger waits for the crossing after it (a disreef once the opening load has
    decayed below a value).

    ``line_sides`` ({line name: +1 taut, -1 slack}, the loop's logged state): a 'taut'
    trigger on such a line holds if the line is taut as its events see it.  With their
    hysteresis (``core.params.SLACK_STRETCH``) a taut line stays taut down to 0.1 nm of
    stretch, below the 1 nm a slack line needs to come taut: read from the stretch alone,
    such a line would be slack here while the loop, which sees it taut, would wait for a
    slack fall and a new contact before it fired the trigger."""
    ev_trig = [a for a in trig if a.event is not None and not waits_for_crossing(a.event)]
    rows = [_event_row(pm.system, a.event) for a in ev_trig]
    if not any(r[3] for r in rows):
        return []
    g = _event_g(pm, P, t, y, mem, t_phase0, rows)
    if g is None:  # the loop reports the failed solve at its start
        return []
    sides = line_sides or {}
    due = []
    for a, r, gi in zip(ev_trig, rows, g, strict=True):
        side = sides.get(a.event.target, 0) if a.event.kind == "taut" else 0
        if side > 0 or (side == 0 and r[3] * gi > 0.0):
            due.append(a)
    return due


def waits_for_crossing(ev) -> bool:
    """True if a trigger event whose condition holds when it is armed waits for its next
    crossing instead of firing at once (:func:`_holding`): a line's way down ('slack', a
    'tension' falling) and an event in either direction ('taut' is always rising)."""
    if ev.kind in ("taut", "slack"):
        return ev.kind == "slack"
    return ev.direction == 0 or (ev.kind == "tension" and ev.direction < 0)


def _event_g(pm, P, t, y, mem, t_phase0, rows) -> np.ndarray | None:
    """g = quantity - value of each event row (:func:`_event_row`) at (t, y), as the
    compiled loop evaluates it; None if the equilibrium points' solve fails there."""
    table = np.zeros((len(rows), 4), dtype=np.int64)
    table[:, ci.EVC_KIND] = [r[0] for r in rows]
    table[:, ci.EVC_TARGET] = [r[1] for r in rows]
    table[:, ci.EVC_DIRECTION] = [r[3] for r in rows]
    value = np.array([r[2] for r in rows], dtype=np.float64)
    out = rhs(t, y, P, mem)
    if out.status != EP_CONVERGED:
        return None
    return ci._all_events(
        ci.Events(table, value),
        t,
        t_phase0,
        y,
        P,
        out.tensions,
        out.lengths,
        out.points_rel_N,
        np.empty(len(rows)),
    )


def _fire_due(
    pm, P, t, y, t_run0, marked, phase_name, events, mem=None, t_phase0=0.0, line_sides=None
):
    """Start every canopy stage (and mark every end of fill) whose timer is due at t,
    and, given the line memory ``mem``, every stage whose trigger event's condition
    already holds (:func:`_holding`, with the lines' logged taut/slack ``line_sides``).

    Returns (pm, P, marked); the records go to ``events``.  Loops, because a stage that
    starts may arm a timer that is already due (a disreef delay shorter than the time
    its predecessor took to start).
    """
    while True:
        trig = canopy.armed(pm.system, pm.canopy_state, t_run0, marked)
        due = [a for a in trig if a.event is None and a.time <= t]
        if not due and mem is not None:
            due = _holding(pm, P, t, y, mem, t_phase0, trig, line_sides)
        if not due:
            return pm, P, marked
        a = due[0]
        pm, recs = canopy.start_stage(pm, P, t, y, a, phase_name)
        events.extend(recs)
        if a.marker:
            marked = marked | {(a.body, a.stage)}
            # the fill is over: from now on its right limit (d(CdS)/dt = 0), which the
            # added mass's rate needs for the step that starts here
            pm = dataclasses.replace(pm, canopy_done=pm.canopy_done | {(a.body, a.stage)})
        P = build_params(pm)


def _check_above_ground(run: RunSpec, pm: PhaseModel, y: np.ndarray, t: float) -> None:
    """Raise ValueError if a body starts below ``run.ground_altitude``: its ground event
    (falling through the ground) could never happen, so the run would go on underground
    and end OK (a dispersed or ``--set`` ground level above the start, or an offset)."""
    planet = pm.system.planet
    for body in pm.system.bodies:
        r_N = np.ascontiguousarray(y[pm.layout.slice(f"{body.name}.r_BN_N")])
        alt = float(geodetic_N(r_N, t, planet.omega, planet.r_equator, planet.r_polar)[2])
        if alt < run.ground_altitude - altitude_tolerance(planet.r_equator):
            raise ValueError(
                f"body {body.name!r} starts at altitude {alt:.6g} m, "
                f"{run.ground_altitude - alt:.6g} m below the ground "
                f"(ground_altitude = {run.ground_altitude!r} m)"
            )


def _check_phases(run: RunSpec) -> None:
    """Raise ValueError if any phase's model is physically impossible (before running)."""
    choices = check_run_choices(run) + check_run_steps(run) + check_phase_added_mass(run)
    if choices:
        raise ValueError("; ".join(msg for _, msg in choices))
    pm = PhaseModel(run.system)
    canopy_bodies = {c.body for c in run.system.canopies}
    for phase in run.phases:
        both = sorted(canopy_bodies.intersection(phase.fill))
        if both:
            raise ValueError(
                f"phase {phase.name!r}: fill of {', '.join(both)}, which has a canopy model "
                "(its stages give the drag area and added mass); give the inflation as a "
                "CanopyStage instead"
            )
        pm = _apply_phase(pm, phase, 0.0)
        require_valid(pm.system)
        for conf in pm.system.confluences:
            if pm.conf_model(conf.name) == "point_mass" and not conf.mass > 0:
                raise ValueError(
                    f"phase {phase.name!r}: point-mass confluence {conf.name!r} needs mass > 0, "
                    f"not {conf.mass!r} kg (set it with ('{conf.name}.mass', value))"
                )


def _guard_array(run: RunSpec, pm: PhaseModel, y) -> np.ndarray:
    """The instability guard's state (``core.guard``): its floors are the system's weight
    [N] and the gravity [m/s^2] at body 0's start (mu / r^2, at least
    ``core.guard.MIN_FLOOR_GRAVITY``)."""
    system = run.system
    o = pm.layout.slice(f"{system.bodies[0].name}.r_BN_N")
    r = math.hypot(*(float(v) for v in y[o]))  # no overflow warning on absurd states
    try:
        g = float(system.planet.mu) / r**2 if r > 0 else 9.80665
    except OverflowError:
        g = 9.80665
    if not (math.isfinite(g) and g > 0):
        g = 9.80665
    g = max(g, cg.MIN_FLOOR_GRAVITY)  # weightless: the floors keep a load scale
    mass = sum(float(b.mass) for b in system.bodies)
    return cg.guard_array(len(system.lines), len(system.bodies), mass * g, g)


def _guard_quantity(system, j: int) -> tuple[str, str]:
    """Name and unit of the guard's row j: a line tension, a body's specific force or
    angular speed."""
    nl, nb = len(system.lines), len(system.bodies)
    if j < nl:
        return f"line {system.lines[j].name!r} tension", "N"
    if j < nl + nb:
        return f"body {system.bodies[j - nl].name!r} specific force", "m/s^2"
    return f"body {system.bodies[j - nl - nb].name!r} angular speed", "rad/s"


# the advice ending an instability's reason where check's estimate refuses the phase's dt
CHECK_HINT = "posttraj check estimates the largest stable dt"
# ... and where it passes it (the run would say to ask check, and check says OK)
UNMODELLED_HINT = (
    "posttraj check's estimate of the line modes passes this dt, so the mode is one it "
    "does not model (aerodynamic drag at high speed, a fast rotation, a material "
    "stiffening beyond its table): halve dt until the run completes, or use "
    "integrator = 'dp54'"
)


def _dt_advice(run: RunSpec, phase) -> str:
    """What an instability of ``phase`` advises after "reduce dt": :data:`CHECK_HINT` if
    check's line-mode estimate refuses the phase's dt, else :data:`UNMODELLED_HINT` (a
    100 km/s snatch's drag, ~rho V CdS / m = 7e3 1/s on case 2's chute, is such a mode)."""
    from posttraj.model.stability import stability_problems

    try:
        problems = stability_problems(run)
    except (ArithmeticError, ValueError, KeyError, TypeError):
        return CHECK_HINT
    refused = any(m.startswith(f"phase {phase.name!r}:") for _, m in problems)
    return CHECK_HINT if refused else UNMODELLED_HINT


def _instability(guard, system, code, phase, peaks, advice: str = CHECK_HINT) -> str:
    """The reason of a run the guard stopped (``LOOP_UNSTABLE``), or of a solver
    failure or non-finite state that a geometric blow-up caused (a quantity whose rate
    grew x >= ``core.guard.FAILURE_GROWTH`` over >= 2 consecutive steps just before);
    '' otherwise.  ``advice`` ends it, after "reduce dt" (:func:`_dt_advice`)."""
    if code == ci.LOOP_UNSTABLE:
        j = int(np.argmax(guard[:, cg.GC_FLAG] > 0))
        if j == guard.shape[0] - 1:  # the energy test
            e = guard[j]
            nl = len(system.lines)
            worst = ""
            if nl:  # the line that carried the largest load so far
                i = max(range(nl), key=lambda i: peaks[i][0])
                if math.isfinite(peaks[i][0]):
                    worst = (
                        f"; largest line tension {peaks[i][0]:.4g} N in {system.lines[i].name!r}"
                        f" at t = {peaks[i][1]:.6f} s (the system weighs "
                        f"{guard[0, cg.GC_FLOOR]:.4g} N)"
                    )
            return (
                f"numerically unstable at t = {e[cg.GC_FLAG_T]:.6f} s in phase "
                f"{phase.name!r}: energy from nowhere: the bodies' kinetic and the lines' "
                f"elastic energy ({e[cg.GC_FLAG_Q]:.4g} J of it) is {e[cg.EC_LAST]:.4g} J, "
                f"{e[cg.EC_LAST] - e[cg.EC_BUDGET]:.4g} J more than the start, gravity and "
                f"the aerodynamic forces can have left ({e[cg.EC_BUDGET]:.4g} J; "
                f"{e[cg.EC_SCALE]:.4g} J flowed){worst} (the step is outside the "
                f"integrator's stability region for a mode of the model: reduce dt; "
                f"{advice})"
            )
        what, unit = _guard_quantity(system, j)
        t, q, growth = guard[j, cg.GC_FLAG_T], guard[j, cg.GC_FLAG_Q], guard[j, cg.GC_FLAG_R]
        if guard[j, cg.GC_FLAG] == 4:
            return (
                f"numerically unstable at t = {t:.6f} s in phase {phase.name!r}: {what} "
                f"bounced taut -> slack within {growth:.2f} of a step (from t = "
                f"{guard[j, cg.GC_T0]:.6f} s) at up to {q:.4g} {unit}, above the system's "
                f"weight ({guard[j, cg.GC_FLOOR]:.4g} N): a line mode inside RK4's stability "
                f"region bounces for at least 0.72 of a step (1.11 undamped), so this one is "
                f"outside it and its load is not resolved (reduce dt; {advice})"
            )
        if guard[j, cg.GC_FLAG] == 5:
            return (
                f"numerically unstable at t = {guard[j, cg.GC_T0]:.6f} s in phase "
                f"{phase.name!r}: {what} was loaded inside one step (to t = {t:.6f} s) at "
                f"up to {q:.4g} {unit} by the integrator's stages, above the system's weight "
                f"({guard[j, cg.GC_FLOOR]:.4g} N), while slack at both ends of the step: a "
                f"contact shorter than the step, which no event, peak or row would show "
                f"(reduce dt; {advice})"
            )
        if guard[j, cg.GC_FLAG] == 1:
            how = (
                f"its rate of change grew x {growth:.3g} over {int(guard[j, cg.GC_STREAK])} "
                f"consecutive steps since t = {guard[j, cg.GC_T0]:.6f} s"
            )
        else:
            how = (
                f"it oscillates faster than the step resolves, its amplitude grown "
                f"x {growth:.3g} since t = {guard[j, cg.GC_WIN_T0]:.6f} s"
            )
        return (
            f"numerically unstable at t = {t:.6f} s in phase {phase.name!r}: {what} "
            f"{q:.4g} {unit}, {how} (the step is outside the integrator's stability region "
            f"for a mode of the model: reduce dt; {advice})"
        )
    if code not in (ci.LOOP_EP_FAILED, ci.LOOP_NONFINITE):
        return ""
    # a blow-up is a large quantity growing: a rate grown from ~0 (a line just coming
    # taut, carrying mN) is no instability, so the quantity must reach the guard's floor
    # (the system's weight for a tension, gravity for a specific force, 1 rad/s)
    growing = (
        (guard[:-1, cg.GC_STREAK] >= 2)
        & (guard[:-1, cg.GC_GROWTH] >= cg.FAILURE_GROWTH)
        & (np.abs(guard[:-1, cg.GC_LAST]) >= guard[:-1, cg.GC_FLOOR])
    )
    if not growing.any():
        return ""
    j = int(np.argmax(np.where(growing, guard[:-1, cg.GC_GROWTH], 0.0)))
    what, unit = _guard_quantity(system, j)
    return (
        f"numerically unstable in phase {phase.name!r}: {what} reached "
        f"{guard[j, cg.GC_LAST]:.4g} {unit}, its rate of change grown "
        f"x {guard[j, cg.GC_GROWTH]:.3g} over {int(guard[j, cg.GC_STREAK])} consecutive steps "
        f"since t = {guard[j, cg.GC_T0]:.6f} s, then the step failed "
        f"({'non-finite state' if code == ci.LOOP_NONFINITE else 'equilibrium-point solve'}) "
        f"(reduce dt; {advice})"
    )


def _failure(code, fail, phase, P, pm):
    if code == ci.LOOP_EP_FAILED:
        name = (
            EP_STATUS_NAMES[int(fail.status)]
            if 0 <= int(fail.status) < len(EP_STATUS_NAMES)
            else str(fail.status)
        )
        eps = [c.name for c in pm.system.confluences if pm.conf_model(c.name) == "equilibrium"]
        return RunStatus.EP_FAILED, (
            f"equilibrium-point solve failed ({name}) at t = {fail.t:.6f} s for "
            f"{', '.join(eps)}; residual {fail.residual:.3g} N, phase {phase.name!r}"
        )
    if code == ci.LOOP_NONFINITE:
        return (
            RunStatus.NONFINITE,
            f"non-finite state at t = {fail.t:.6f} s in phase {phase.name!r}",
        )
    if code == ci.LOOP_MAX_STEPS:
        return RunStatus.MAX_STEPS, f"step limit reached in phase {phase.name!r}"
    if code == ci.LOOP_STEP_TOO_SMALL:
        return RunStatus.STEP_TOO_SMALL, f"adaptive step collapsed in phase {phase.name!r}"
    return RunStatus.ERROR, f"loop code {code}"


def describe(run: RunSpec) -> dict:
    """JSON-able description of the vehicle for result files and viewers."""
    s = run.system
    return {
        "title": run.title,
        "planet": dataclasses.asdict(s.planet),
        "bodies": [
            {
                "name": b.name,
                "dof": b.dof,
                "mass": b.mass,
                "shape": b.shape,
                "cp": list(b.cp),
                "cd": b.cd,
                "sref": b.sref,
                "attach": {k: list(v) for k, v in b.attach},
            }
            for b in s.bodies
        ],
        "confluences": [{"name": c.name, "model": c.model, "mass": c.mass} for c in s.confluences],
        "lines": [dataclasses.asdict(ln) for ln in s.lines],
        "phases": [p.name for p in run.phases],
    }
