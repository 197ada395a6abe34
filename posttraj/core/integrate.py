"""Explicit Runge-Kutta stepping, event location and the compiled phase loop.

Integrators are Butcher tableaux run by one generic explicit step
(``rk_step``): classical RK4 (fixed step, POST's workhorse) and Dormand-Prince
5(4) with an embedded error estimate (adaptive, for reference runs).

Events: ``g(t, y) = quantity - value``.  A crossing is a sign change of g over an
accepted step, filtered by direction; it is located by the Illinois method on
the step length h' in (0, h], each trial being a real integrator step from the
step's start, so the run then steps *exactly* onto the event: a line's
slack/taut kink never falls inside a step (located to 1e-9 s).

The phase loop (``run_phase``) is a driver over small kernels, after scipy's
``solve_ivp`` (``integrate/_ivp/ivp.py``): ``rk_step`` tries a step (``StepTry``),
``_evaluate`` evaluates its end (a ``Point``: RHS, memory, event functions),
``_find_active`` marks the crossings to locate (scipy ``find_active_events``),
``_locate_earliest`` finds the earliest (``solve_event_equation``),
``_log_crossings`` logs them (``handle_events``), and ``_record`` /
``_emit_dense_rows`` write output rows in the ``RowOffsets`` layout.  Every
argument group and result is a NamedTuple (``StepControl``, ``Events``,
``Buffers``, ``Memory``, ``PhaseResult``...).

Hooks for the executive (phase machinery): a phase is one ``run_phase`` call.
It stops at ``StepControl.t_stop``, at a terminal event of ``Events`` (any kind,
with its direction), or with ``LOOP_ROWS_FULL`` (call again with the returned
state, memory and ``side``, which carry the sign of every g across calls).  The
executive then changes the model (new ``RHSParams``, a new layout) and calls
again: an event-triggered model change (a canopy fill starting when a line comes
taut, a release at a dynamic pressure) is a terminal event ending one phase and
the change applied at the next phase's start.

References
----------
Hairer, Norsett, Wanner, *Solving ODEs I*, Table 5.2 (Dormand-Prince 5(4)) and
Sec. II.4 (step-size control).  Dowell & Jarratt (1971), the Illinois method.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from posttraj.core import rhs as core_rhs
from posttraj.core._jit import borrowed, jit, jit_inline
from posttraj.core.confluence import DAMP_BDF2, EP_CONVERGED
from posttraj.core.environment import density, speed_of_sound
from posttraj.core.guard import (
    GC_FLAG,
    GC_FLAG_Q,
    GC_FLAG_R,
    GC_FLAG_T,
    GC_FLOOR,
    GC_T0,
    guard_step,
    start_energy,
)
from posttraj.core.kinematics import dcm_NB
from posttraj.core.params import (
    AF_AXIS,
    AI_TABLE,
    BI_CAN_LEN,
    BI_CANOPY,
    BI_CDT_LEN,
    BI_DOF,
    BI_OFFSET,
    LF_L0,
    LOAD_A,
    LOAD_B,
    LOAD_TOTAL,
    LT_A,
    LT_B,
    LT_LOAD,
    MP_KINK,
    PI_INDEX,
    PI_KIND,
    POINT_BODY,
    S_Q,
    S_R,
    S_V,
    SLACK_STRETCH,
    TAUT_STRETCH,
)
from posttraj.core.planet import geodetic_N, geodetic_N_xyz, up_N
from posttraj.core.rhs import (
    AO_ALPHA_T,
    AO_MACH,
    AO_QBAR,
    LOOSE_TENSION,
    Memory,
    RHSOut,
    air_velocity,
    air_velocity_N,
    angle_from,
    body_dcms_into,
    cg_air_B,
    drag_area,
    line_is_loose,
    memory_after_step,
    rhs,
    rhs_into,
    rhs_work_size,
    step_memory,
    total_angle,
)

# ---- tableaux (data, not code) ---------------------------------------------
RK4_A = np.array([[0.0, 0, 0, 0], [0.5, 0, 0, 0], [0.0, 0.5, 0, 0], [0.0, 0, 1.0, 0]])
RK4_B = np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6])
RK4_C = np.array([0.0, 0.5, 0.5, 1.0])
RK4_E = np.zeros(4)

DP54_A = np.array(
    [
        [0, 0, 0, 0, 0, 0, 0],
        [1 / 5, 0, 0, 0, 0, 0, 0],
        [3 / 40, 9 / 40, 0, 0, 0, 0, 0],
        [44 / 45, -56 / 15, 32 / 9, 0, 0, 0, 0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0, 0, 0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0, 0],
        [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0],
    ],
    dtype=np.float64,
)
DP54_B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0])
DP54_C = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
# b - b_hat (5th minus 4th order weights)
DP54_E = DP54_B - np.array(
    [5179 / 57600, 0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40]
)

METHOD_RK4 = 0
METHOD_DP54 = 1

# ---- event kinds --------------------------------------------------------------
EV_TIME = 0
EV_PHASE_TIME = 1
EV_ALTITUDE = 2
EV_SPEED = 3
EV_DYNAMIC_PRESSURE = 4
EV_TENSION = 5
EV_LINE_LENGTH = 6  # g = L - L0 - value: taut (rising, value TAUT_STRETCH), slack (falling,
# value SLACK_STRETCH once taut: the loop sets it from the side, _line_thresholds)
EV_DAMPING_ONSET = 7  # g = L - L0 - damping_onset: the end of the damping ramp (rising)
EV_DISTANCE = 8  # g = |r_a - r_b| - value, CGs of bodies a, b; target = a * n_bodies + b

# A side carried over a phase boundary survives a change of g smaller than this (SI of
# the event's quantity: 1e-7 m for a line, 6 mN at 6e4 N/m): what a model switch moves by
# rounding (a point-mass confluence holds its position to 5e-10 m at a planet radius)
# plus the event bracket (1e-9 s at metres per second).
SIDE_CARRY_TOL = 1e-7

# ---- phase loop return codes --------------------------------------------------
LOOP_STOP_TIME = 1
LOOP_TERMINAL_EVENT = 2
LOOP_ROWS_FULL = 3
LOOP_EP_FAILED = 4
LOOP_NONFINITE = 5
LOOP_MAX_STEPS = 6
LOOP_STEP_TOO_SMALL = 7
LOOP_UNSTABLE = 8  # the instability guard flagged a quantity (core.guard)


# ---- compiled-loop data: every argument and result is named ---------------------
# event table columns (Events.i)
EVC_KIND, EVC_TARGET, EVC_DIRECTION, EVC_TERMINAL = 0, 1, 2, 3
# the loop's counters, in the order of LoopStats
_ST_STEPS, _ST_RHS, _ST_EP_ITER, _ST_EP_ITER_MAX, _ST_EP_RES_MAX, _ST_H_LAST = range(6)


class Tableau(NamedTuple):
    """Butcher tableau: ``a`` (s, s), ``b`` (s,), ``c`` (s,), ``e`` = b - b_hat (s,)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    e: np.ndarray


class Events(NamedTuple):
    """The events watched in one phase, g = quantity - value.

    ``i`` (n_events, 4) int: kind (``EV_*``), target (body or line index), direction
    (+1 rising, -1 falling, 0 both), terminal (1: the phase ends there), columns
    ``EVC_*``; ``value`` (n_events,) the criterion value (SI).
    """

    i: np.ndarray
    value: np.ndarray


class StepControl(NamedTuple):
    """How one phase is stepped."""

    h: float  # nominal (fixed, or largest adaptive) step [s]
    method: int  # METHOD_RK4 | METHOD_DP54
    atol: float  # adaptive: absolute tolerance (state units)
    rtol: float  # adaptive: relative tolerance
    t_stop: float  # the phase stops here at the latest [s]
    out_dt: float  # output grid spacing (absolute grid k * out_dt) [s]
    max_steps: int


class Buffers(NamedTuple):
    """Output buffers the loop fills: ``rows`` (n_cap, RowOffsets.width), the event
    log ``ev_t`` (n_ev_cap,) [s] and ``ev_i`` (n_ev_cap,) (+/-(event index + 1),
    the sign that of g after the crossing)."""

    rows: np.ndarray
    ev_t: np.ndarray
    ev_i: np.ndarray


class RowOffsets(NamedTuple):
    """Column offsets of one output row (built by ``model.system.RowLayout``).

    A row is: time; the body states (n_state); tensions (n_lines); lengths
    (n_lines); confluence positions (3 n_conf, N [m]); Newton iterations; residual
    [N]; each line's two end points (6 n_lines: end a then end b, N [m]); each line's
    peak strain (n_lines, the hysteresis memory including this point); each line's taut
    flag (n_lines: 1 if stretched by more than ``TAUT_STRETCH`` and not loose, as its
    taut/slack event reads it; ``core.rhs.line_is_loose``).
    """

    time: int
    state: int
    n_state: int
    tension: int
    length: int
    conf_r_N: int
    ep_iterations: int
    ep_residual: int
    line_ends_N: int
    peak_strain: int
    taut: int
    width: int


class StepWork(NamedTuple):
    """Scratch of an explicit RK step (:func:`rk_step`): the stage slopes ``k``
    (n_stages, n_state), the stage state ``yi`` (n_state,) and the stages' RHS buffer
    ``w`` (``core.rhs.rhs_work_size``); per line (n_lines,) the largest tension [N] of
    the stages after the first, ``stage_q``, and that stage's node c (a fraction of the
    step), ``stage_c`` (:func:`_hidden_contact` reads them)."""

    k: np.ndarray
    yi: np.ndarray
    w: np.ndarray
    stage_q: np.ndarray
    stage_c: np.ndarray


class Slot(NamedTuple):
    """The buffers of one evaluated point of the loop (a ``Point``'s arrays live there):
    state ``y`` (n_state,), RHS buffer ``w`` (``core.rhs.rhs_work_size``), event
    functions ``g`` (n_events,)."""

    y: np.ndarray
    w: np.ndarray
    g: np.ndarray


class StepTry(NamedTuple):
    """One explicit RK step: the new state, the scaled error norm (0 without an
    embedded pair), and the status and residual [N] of a stage whose
    equilibrium-point solve failed (else EP_CONVERGED, 0)."""

    y: np.ndarray
    error_norm: float
    status: int
    residual: float


class Point(NamedTuple):
    """An evaluated point: time, state, its RHS evaluation, event functions, and
    the memory the evaluation used."""

    t: float
    y: np.ndarray
    f: RHSOut
    g: np.ndarray
    mem: Memory


class Crossings(NamedTuple):
    """What logging one accepted step's crossings found."""

    n_ev: int  # entries now in the event log
    logged: bool  # an event was logged (a row is recorded there)
    terminal: bool  # a terminal event fired
    kink: bool  # a line went slack or taut, or a damping ramp ended (the rate restarts)


class LoopStats(NamedTuple):
    n_steps: int
    n_rhs: int
    ep_iterations: int
    ep_iterations_max: int
    ep_residual_max: float  # N
    h_last: float  # s


class Failure(NamedTuple):
    """Where the loop failed: time [s], EP status, residual [N] (zeros if it did not)."""

    t: float
    status: int
    residual: float


class PhaseResult(NamedTuple):
    code: int  # LOOP_*
    t: float  # s, the last accepted point
    y: np.ndarray
    mem: Memory
    n_rows: int
    n_ev: int
    side: np.ndarray  # (n_events,) int: sign of each g at t
    stats: LoopStats
    failure: Failure


@jit
def _tableau(method):
    if method == METHOD_RK4:
        return Tableau(RK4_A, RK4_B, RK4_C, RK4_E)
    return Tableau(DP54_A, DP54_B, DP54_C, DP54_E)


@jit_inline
def normalize_quaternions(y, P):
    """Project the 6DOF attitude blocks of y back onto |q| = 1 (in place)."""
    y, P = borrowed((y, P))
    for i in range(P.body_i.shape[0]):
        if P.body_i[i, BI_DOF] == 6:
            o = P.body_i[i, BI_OFFSET] + S_Q
            n = np.sqrt(y[o] ** 2 + y[o + 1] ** 2 + y[o + 2] ** 2 + y[o + 3] ** 2)
            for a in range(4):
                y[o + a] /= n


@jit
def rk_step(t, y, h, k1, P, mem, tab, atol, rtol, sw, y_new):
    """One explicit RK step of length h from (t, y), first stage k1 given -> StepTry.

    ``sw`` is the step's scratch (``StepWork``); the new state is written into ``y_new``
    (n_state,), which the StepTry's ``y`` is (the stage state ``sw.yi`` if a stage's
    equilibrium-point solve failed)."""
    y, k1, P, mem, tab, sw, y_new = borrowed((y, k1, P, mem, tab, sw, y_new))
    A, B, C, E = tab.a, tab.b, tab.c, tab.e
    s = B.shape[0]
    n = y.shape[0]
    K = sw.k
    for m in range(n):
        K[0, m] = k1[m]
    yi = sw.yi
    sq, sc_ = sw.stage_q, sw.stage_c
    sq[:] = 0.0
    sc_[:] = 0.0
    for i in range(1, s):
        for m in range(n):
            acc = y[m]
            for j in range(i):
                acc += (h * A[i, j]) * K[j, m]
            yi[m] = acc
        out = rhs_into(t + C[i] * h, yi, P, mem, sw.w)
        for li in range(sq.shape[0]):
            if out.tensions[li] > sq[li]:
                sq[li] = out.tensions[li]
                sc_[li] = C[i]
        yd = out.y_dot
        for m in range(n):
            K[i, m] = yd[m]
        if out.status != EP_CONVERGED:
            return StepTry(yi, 0.0, out.status, out.ep_residual)
    for m in range(n):
        acc = y[m]
        for i in range(s):
            acc += (h * B[i]) * K[i, m]
        y_new[m] = acc
    err = 0.0
    embedded = False  # np.any(E != 0.0) without its temporary
    for i in range(s):
        embedded = embedded or E[i] != 0.0
    if embedded:
        acc = 0.0
        for m in range(n):
            e = 0.0
            for i in range(s):
                e += E[i] * K[i, m]
            sc = atol + rtol * max(abs(y[m]), abs(y_new[m]))
            acc += (h * e / sc) ** 2
        err = np.sqrt(acc / n)
    return StepTry(y_new, err, EP_CONVERGED, 0.0)


@jit
def _air_event_value(kind, target, value, t, y, P):
    """g of a speed or dynamic-pressure event of body ``target``."""
    y, P = borrowed((y, P))
    o = P.body_i[target, BI_OFFSET]
    v_air, alt = air_velocity_N(y[o + S_R : o + S_R + 3], y[o + S_V : o + S_V + 3], t, P)
    speed = np.sqrt(np.sum(v_air * v_air))
    if kind == EV_SPEED:
        return speed - value
    return 0.5 * density(alt, P) * speed * speed - value  # EV_DYNAMIC_PRESSURE


@jit_inline
def taut_stretch(li, P, lengths, tensions, points):
    """Line li's stretch L - L0 [m] as its taut/slack event and ``taut`` column read it:
    0 for a loose line (``core.rhs.line_is_loose``; never one that itself holds more than
    ``LOOSE_TENSION`` times the solve's force tolerance: no check in a loaded descent)."""
    stretch = lengths[li] - P.line_f[li, LF_L0]
    held = tensions[li] > LOOSE_TENSION * P.ep_f_tol
    if stretch > 0.0 and not held and line_is_loose(li, P, lengths, tensions, points):
        return 0.0
    return stretch


@jit_inline
def _all_events(ev, t, t_phase0, y, P, tensions, lengths, points, g):
    """g = quantity - value of every event, zero at the event, written into ``g``
    (n_events,) and returned.  The cheap kinds are evaluated here, so that the
    parameter tuple is passed on to a function only for speed and dynamic pressure."""
    ev, y, P, tensions, lengths, points, g = borrowed((ev, y, P, tensions, lengths, points, g))
    n = ev.value.shape[0]
    for i in range(n):
        kind = ev.i[i, EVC_KIND]
        target = ev.i[i, EVC_TARGET]
        value = ev.value[i]
        if kind == EV_LINE_LENGTH:  # value: the threshold of the line's side
            g[i] = taut_stretch(target, P, lengths, tensions, points) - value
        elif kind == EV_DAMPING_ONSET:
            g[i] = lengths[target] - P.line_f[target, LF_L0] - P.damping_onset
        elif kind == EV_TENSION:
            g[i] = tensions[target] - value
        elif kind == EV_ALTITUDE:
            o = P.body_i[target, BI_OFFSET] + S_R
            # |r| - r_eq is a lower bound of the geodetic altitude (the ellipsoid lies
            # within r_eq of the centre); far above the event the bound is g (> 0:
            # no crossing can be missed), near it the exact altitude is computed
            bound = np.sqrt(y[o] ** 2 + y[o + 1] ** 2 + y[o + 2] ** 2) - P.r_eq - value
            if bound > 1000.0:
                g[i] = bound
            else:
                g[i] = geodetic_N(y[o : o + 3], t, P.omega_planet, P.r_eq, P.r_pol)[2] - value
        elif kind == EV_DISTANCE:
            nb = P.body_i.shape[0]
            oa = P.body_i[target // nb, BI_OFFSET] + S_R
            ob = P.body_i[target % nb, BI_OFFSET] + S_R
            d0, d1, d2 = y[oa] - y[ob], y[oa + 1] - y[ob + 1], y[oa + 2] - y[ob + 2]
            g[i] = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - value
        elif kind == EV_TIME:
            g[i] = t - value
        elif kind == EV_PHASE_TIME:
            g[i] = (t - t_phase0) - value
        else:
            g[i] = _air_event_value(kind, target, value, t, y, P)
    return g


@jit
def _carried_thresholds(side0, ev):
    """Set each line event's value (its g's threshold) for a phase start from the sides
    carried into it (``side0``; 0: none): SLACK_STRETCH for a line whose logged taut/slack
    event comes in taut (the line's other events, a phase end or a trigger on it, carry
    no side of their own and take the line's), else TAUT_STRETCH."""
    side0, ev = borrowed((side0, ev))
    for i in range(side0.shape[0]):
        if ev.i[i, EVC_KIND] == EV_LINE_LENGTH:
            ev.value[i] = TAUT_STRETCH
    for i in range(side0.shape[0]):
        if ev.i[i, EVC_KIND] == EV_LINE_LENGTH and side0[i] > 0:
            li = ev.i[i, EVC_TARGET]
            for j in range(side0.shape[0]):
                if ev.i[j, EVC_KIND] == EV_LINE_LENGTH and ev.i[j, EVC_TARGET] == li:
                    ev.value[j] = SLACK_STRETCH


@jit
def _line_thresholds(side, ev, g, thr):
    """The line events' hysteresis: a line event on the taut side reads g = stretch -
    SLACK_STRETCH, on the slack side g = stretch - TAUT_STRETCH (a line comes taut above
    1 nm and goes slack below 0.1 nm).  Sets each line event's value from its side,
    moves its g (n_events,) by the change, and writes each line's threshold as its logged
    event reads it into ``thr`` (n_lines,), for the ``taut`` column."""
    side, ev, g, thr = borrowed((side, ev, g, thr))
    for i in range(side.shape[0]):
        if ev.i[i, EVC_KIND] != EV_LINE_LENGTH:
            continue
        want = SLACK_STRETCH if side[i] > 0 else TAUT_STRETCH
        g[i] += ev.value[i] - want
        ev.value[i] = want
        if not ev.i[i, EVC_TERMINAL]:
            thr[ev.i[i, EVC_TARGET]] = want


@jit
def _crossed(side, g_new, direction):
    """True if g moved to the other side of zero in the wanted direction."""
    new_side = 1 if g_new > 0.0 else -1
    if new_side == side:
        return False
    if direction == 0:
        return True
    return new_side == direction


@jit
def _start_side(carried, g0, direction):
    """The side of an event's g at a phase start.

    ``carried`` is the side at the end of the previous phase (0: none).  It is kept
    unless the new phase's model moved g across zero by more than
    ``SIDE_CARRY_TOL`` (a line that came taut exactly at the boundary must not be
    logged taut again because a confluence-model switch moved its length by
    rounding).  A g exactly zero counts as the side the event comes from, so that
    a body starting at the ground is seen there.
    """
    if carried != 0:
        if (g0 > SIDE_CARRY_TOL and carried < 0) or (g0 < -SIDE_CARRY_TOL and carried > 0):
            return 1 if g0 > 0.0 else -1
        return carried
    if g0 == 0.0 and direction != 0:
        return -direction
    return 1 if g0 > 0.0 else -1


@jit
def _memory_after(hh, h, mem, mem_next):
    """Memory for the evaluations after a step of length hh (intended step h).

    The memory advances to the step's start (``mem_next``) unless the step is
    shorter than 1 % of the intended one (a step cut short onto an event or an
    output time): a backward difference over such a sliver (1e-10 s when two lines
    come taut together) would turn the damping into a stiffness C/dt of 1e12 N/m,
    below the resolution of any Newton solve.
    """
    if _takes_next(hh, h):
        return mem_next
    return mem


@jit
def _takes_next(hh, h):
    """True if the evaluations after a step of length hh use the advanced memory
    (:func:`_memory_after`)."""
    return hh >= 0.01 * h


@jit_inline
def _step_memory(P, t, y, cur, mem, buf, phat):
    """Memory for the evaluations inside the step that starts at (t, y) (evaluation
    ``cur``): the paper's backward difference keeps the last accepted step's (``mem``);
    the kinematic rate advances it to t (``core.rhs.step_memory``, into the buffers
    ``buf``, scratch ``phat``)."""
    P, y, cur = borrowed((P, y, cur))
    if P.damping_rate == DAMP_BDF2 and P.n_ep > 0:
        return step_memory(
            t, y, cur.y_dot, cur.lengths, cur.conf_rel_N, cur.peaks, P, mem, buf, phat
        )
    return mem


@jit
def _hermite(t0, y0, f0, t1, y1, f1, t):
    """Cubic Hermite interpolant of the state at t in [t0, t1] from values and slopes."""
    h = t1 - t0
    s = (t - t0) / h
    h00 = (1.0 + 2.0 * s) * (1.0 - s) ** 2
    h10 = s * (1.0 - s) ** 2
    h01 = s * s * (3.0 - 2.0 * s)
    h11 = s * s * (s - 1.0)
    return h00 * y0 + (h10 * h) * f0 + h01 * y1 + (h11 * h) * f1


@jit
def _record(rows, n_rows, ro, t, y, f, P, thr):
    """Write the output row of (t, y) and its evaluation ``f``; returns n_rows + 1.
    ``thr`` (n_lines,) [m]: each line's taut threshold as its event reads it now
    (:func:`_line_thresholds`)."""
    rows, y, f, P, thr = borrowed((rows, y, f, P, thr))
    r = rows[n_rows]
    r[ro.time] = t
    for i in range(ro.n_state):
        r[ro.state + i] = y[i]
    nl = f.tensions.shape[0]
    for i in range(nl):
        r[ro.tension + i] = f.tensions[i]
        r[ro.length + i] = f.lengths[i]
    for c in range(f.conf_r_N.shape[0]):
        for a in range(3):
            r[ro.conf_r_N + 3 * c + a] = f.conf_r_N[c, a]
    r[ro.ep_iterations] = f.ep_iterations
    r[ro.ep_residual] = f.ep_residual
    o0 = P.body_i[0, BI_OFFSET] + S_R  # the points are relative to body 0's CG
    for li in range(nl):
        pa = P.line_topo[li, LT_A]
        pb = P.line_topo[li, LT_B]
        for a in range(3):
            r[ro.line_ends_N + 6 * li + a] = y[o0 + a] + f.points_rel_N[pa, a]
            r[ro.line_ends_N + 6 * li + 3 + a] = y[o0 + a] + f.points_rel_N[pb, a]
        r[ro.peak_strain + li] = f.peaks[li]
        taut = taut_stretch(li, P, f.lengths, f.tensions, f.points_rel_N) > thr[li]
        r[ro.taut + li] = 1.0 if taut else 0.0
    return n_rows + 1


@jit_inline
def _evaluate(t_new, y_new, hh, h, P, mem, mem_next, ev, t_phase0, slot):
    """Evaluate the end of a step of length hh: RHS (with the memory that step
    leaves) and every event function, into the buffers of ``slot`` -> Point."""
    m = _memory_after(hh, h, mem, mem_next)
    f = rhs_into(t_new, y_new, P, m, slot.w)
    g = _all_events(ev, t_new, t_phase0, y_new, P, f.tensions, f.lengths, f.points_rel_N, slot.g)
    return Point(t_new, y_new, f, g, m)


@jit
def _trial_step(t, y, hm, h, cur, P, mem, mem_next, tab, ctl, ev, t_phase0, sw, slot):
    """A real step of length hm from (t, y), projected and evaluated into ``slot``
    -> (StepTry, Point)."""
    y, cur, P, tab, ev, sw, slot = borrowed((y, cur, P, tab, ev, sw, slot))
    st = rk_step(t, y, hm, cur.y_dot, P, mem, tab, ctl.atol, ctl.rtol, sw, slot.y)
    normalize_quaternions(st.y, P)
    return st, _evaluate(t + hm, st.y, hm, h, P, mem, mem_next, ev, t_phase0, slot)


@jit_inline
def _hidden_contact(t, y, cur, new, hh, side, ev, sw, P, mem, stats):
    """A line slack (as its taut event reads it) at both ends of the step (t, y) ->
    ``new`` of length hh whose stages loaded it (``sw.stage_q`` above the loose-line
    bound): the step's cubic Hermite state at that stage's node is evaluated (memory
    ``mem``, the stages'), and if the line is taut there the contact is real in the
    step's own dense output.  Returns (its taut event's index, the time, the tension
    there [N]) of the earliest such point, or (-1, nan, 0); then the index of the line
    event whose stages loaded it most while the dense output shows it slack at their
    node, and that stage tension [N] (-1, 0: none): the step integrated a load that
    neither its points nor its dense output carry."""
    y, cur, new, side, ev, sw, P = borrowed((y, cur, new, side, ev, sw, P))
    best_i, best_t, best_q = -1, np.nan, 0.0
    hid_i, hid_q = -1, 0.0
    for i in range(ev.value.shape[0]):
        if ev.i[i, EVC_KIND] != EV_LINE_LENGTH or side[i] > 0 or new.g[i] > 0.0:
            continue
        li = ev.i[i, EVC_TARGET]
        c = sw.stage_c[li]
        if not (sw.stage_q[li] > LOOSE_TENSION * P.ep_f_tol and 0.0 < c < 1.0):
            continue
        ts = t + c * hh
        y_s = _hermite(t, y, cur.y_dot, new.t, new.y, new.f.y_dot, ts)
        normalize_quaternions(y_s, P)
        o = rhs(ts, y_s, P, mem)
        stats[_ST_RHS] += 1
        if o.status != EP_CONVERGED:
            continue
        if taut_stretch(li, P, o.lengths, o.tensions, o.points_rel_N) > TAUT_STRETCH:
            if best_i < 0 or ts < best_t:
                best_i, best_t, best_q = i, ts, o.tensions[li]
        elif sw.stage_q[li] > hid_q:
            hid_i, hid_q = i, sw.stage_q[li]
    return best_i, best_t, best_q, hid_i, hid_q


@jit
def _find_active(side, new, ev, last_fire, h_nominal, locate):
    """Mark the events to locate inside the step (scipy ``find_active_events``):
    a crossing in the wanted direction, except the time events (the step already
    ends on them) and the Zeno guard: a non-terminal line's slack/taut change within
    one nominal step of its previous change (a grazing bounce; they accumulate
    without end) is only logged at the end of the step that contains it.
    Returns True if any is marked."""
    side, new, ev, last_fire, locate = borrowed((side, new, ev, last_fire, locate))
    any_cross = False
    for i in range(side.shape[0]):
        kind = ev.i[i, EVC_KIND]
        locate[i] = (
            kind != EV_TIME
            and _crossed(side[i], new.g[i], ev.i[i, EVC_DIRECTION])
            and not (
                kind == EV_LINE_LENGTH
                and not ev.i[i, EVC_TERMINAL]
                and new.t - last_fire[i] < h_nominal
            )
        )
        if locate[i]:
            any_cross = True
    return any_cross


@jit
def _locate_earliest(
    t,
    y,
    hh,
    h,
    cur,
    g,
    new,
    side,
    locate,
    P,
    mem,
    mem_next,
    tab,
    ctl,
    ev,
    t_phase0,
    stats,
    sw,
    slot,
):
    """Step length in (0, hh] onto the earliest of the marked crossings (scipy
    ``solve_event_equation``, jointly for all events).

    Illinois method on the step length: each trial is a real step from t (evaluated
    into ``slot``, scratch ``sw``), so the run then lands exactly on the event.  Returns
    the bracket's upper end.
    """
    y, cur, g, new, side, locate, P, mem, mem_next, tab, ev, stats, sw, slot = borrowed(
        (y, cur, g, new, side, locate, P, mem, mem_next, tab, ev, stats, sw, slot)
    )
    n_events = side.shape[0]
    lo, hi = 0.0, hh
    w_lo = g.copy()  # Illinois-weighted g at the bracket ends
    w_hi = new.g.copy()
    last = 0
    for _ in range(80):
        if hi - lo <= 1e-9:
            break
        hm = hi
        for i in range(n_events):
            if locate[i] and ((w_lo[i] > 0.0) != (w_hi[i] > 0.0)):
                est = lo + w_lo[i] * (hi - lo) / (w_lo[i] - w_hi[i])
                hm = min(hm, est)
        if not (lo < hm < hi):
            hm = 0.5 * (lo + hi)
        _st, trial = _trial_step(
            t, y, hm, h, cur, P, mem, mem_next, tab, ctl, ev, t_phase0, sw, slot
        )
        stats[_ST_RHS] += tab.b.shape[0]
        crossed_m = False
        for i in range(n_events):
            if locate[i] and _crossed(side[i], trial.g[i], ev.i[i, EVC_DIRECTION]):
                crossed_m = True
        if crossed_m:
            hi = hm
            w_hi[:] = trial.g
            if last == 1:
                w_lo *= 0.5
            last = 1
        else:
            lo = hm
            w_lo[:] = trial.g
            if last == -1:
                w_hi *= 0.5
            last = -1
    return hi


@jit
def _log_crossings(side, last_fire, new, ev, buf, n_ev):
    """Log every sign change of g over the accepted step ending at ``new`` and
    update ``side`` (scipy ``handle_events``).  A line's slack/taut change is
    logged in either direction; other events only in their direction."""
    side, last_fire, new, ev, buf = borrowed((side, last_fire, new, ev, buf))
    logged = False
    terminal = False
    kink = False
    for i in range(side.shape[0]):
        new_side = 1 if new.g[i] > 0.0 else -1
        if new_side != side[i]:
            last_fire[i] = new.t
            kind = ev.i[i, EVC_KIND]
            kink = kink or kind == EV_LINE_LENGTH or kind == EV_DAMPING_ONSET
            crossed = _crossed(side[i], new.g[i], ev.i[i, EVC_DIRECTION])
            if crossed or ev.i[i, EVC_KIND] == EV_LINE_LENGTH:
                buf.ev_t[n_ev] = new.t
                buf.ev_i[n_ev] = i * (1 if new_side > 0 else -1) + (1 if new_side > 0 else -1)
                n_ev += 1
                logged = True
                if ev.i[i, EVC_TERMINAL] and crossed:
                    terminal = True
            side[i] = new_side
    return Crossings(n_ev, logged, terminal, kink)


@jit
def _emit_dense_rows(buf, n_rows, ro, k_out, out_dt, h, prev_t, prev_y, prev_f, new, P, stats, thr):
    """Rows at the output times strictly inside the accepted step (prev -> new):
    cubic Hermite state, the diagnostics re-evaluated there.  Returns (n_rows, k_out)."""
    buf, prev_y, prev_f, new, P, stats, thr = borrowed((buf, prev_y, prev_f, new, P, stats, thr))
    while k_out * out_dt < new.t - 1e-9 * h:
        t_o = k_out * out_dt
        if t_o > prev_t:
            y_o = _hermite(prev_t, prev_y, prev_f, new.t, new.y, new.f.y_dot, t_o)
            normalize_quaternions(y_o, P)
            o = rhs(t_o, y_o, P, new.mem)
            stats[_ST_RHS] += 1
            n_rows = _record(buf.rows, n_rows, ro, t_o, y_o, o, P, thr)
        k_out += 1.0
        if n_rows >= buf.rows.shape[0] - 2:
            break
    return n_rows, k_out


@jit
def _quantities(f, nl, nb, out):
    """The sampled quantities whose in-step maxima :func:`_refine_peaks` looks for: every
    line's tension [N], then every body's specific-force magnitude [m/s^2], into ``out``."""
    for i in range(nl):
        out[i] = f.tensions[i]
    for b in range(nb):
        sf = f.specific_force_N[b]
        out[nl + b] = np.sqrt(sf[0] * sf[0] + sf[1] * sf[1] + sf[2] * sf[2])


@jit
def _vertex(ta, qa, tb, qb, tc, qc):
    """(time, value) of the vertex of the parabola through three samples, ta < tb < tc;
    (nan, nan) unless it opens downward."""
    d1 = (qb - qa) / (tb - ta)
    d2 = (qc - qb) / (tc - tb)
    curv = (d2 - d1) / (tc - ta)
    if not curv < 0.0:
        return np.nan, np.nan
    ts = 0.5 * (ta + tb) - d1 / (2.0 * curv)
    return ts, qa + d1 * (ts - ta) + curv * (ts - ta) * (ts - tb)


@jit_inline
def _refine_peaks(peaks, pp, q, t, y, cur, mem_prev, new, P, h, stats):
    """Raise the peaks with the in-step maxima the accepted points straddle.

    A smooth maximum between two accepted points is missed by about (omega h)^2 / 8 of
    its swing by the points alone (-2.5 % on a snatch of the paper's vehicle at dt 0.01 s
    whose peak fell mid-step).  Where a line tension or a body's specific force has a
    local maximum at the middle of three accepted points (the previous step's start
    ``pp``, the current step's start (t, y, cur), its end ``new``), the maximum lies in
    those two steps: the vertex of the parabola through the three samples is evaluated on
    that step's cubic Hermite state (with the memory of that step, as the dense output
    rows are: ``mem_prev`` for the previous step, ``new.mem`` for this one), and once
    more at the vertex of the parabola through the best sample and its neighbours; every
    evaluated point raises the peaks (:func:`_track_peaks`).  A candidate is evaluated
    only where the parabola's vertex could beat the running peak.  The points depend on
    the steps only, never on the output grid.

    ``pp`` = (time, state, y_dot) of the previous step's start (time nan: none); ``q``
    (3, nl + nb): the quantities (:func:`_quantities`) at the previous step's start, this
    step's start and its end (each found once, the caller moving them on a step)."""
    # the caller holds all of them for the call (no reference counting per step)
    peaks, pp, q, y, cur, mem_prev, new, P = borrowed((peaks, pp, q, y, cur, mem_prev, new, P))
    pp_t, pp_y, pp_f = pp
    if np.isnan(pp_t):
        return
    nl = cur.tensions.shape[0]
    nb = P.body_i.shape[0]
    pk = peak_rows(nl, nb)
    ta, tb, tc = pp_t, t, new.t
    tiny = 1e-9 * h
    if not (tb - ta > tiny and tc - tb > tiny):
        return
    for j in range(nl + nb):
        a, b, c = q[0, j], q[1, j], q[2, j]
        if not (b > 0.0 and b >= a and b >= c and (b > a or b > c)):
            continue
        row = pk.tension + j if j < nl else pk.acceleration + (j - nl)
        ts, vs = _vertex(ta, a, tb, b, tc, c)
        if np.isnan(ts) or vs + (vs - b) <= peaks[row, 0]:
            continue
        # samples (time, value) sorted in time, the best in the middle after each pass
        s_t = np.array([ta, tb, tc, 0.0])
        s_q = np.array([a, b, c, 0.0])
        n = 3
        for _ in range(2):
            lo, hi = s_t[0], s_t[n - 1]
            if not (lo + tiny < ts < hi - tiny):
                break
            if ts > tb:
                y_s = _hermite(tb, y, cur.y_dot, tc, new.y, new.f.y_dot, ts)
                m = new.mem
            else:
                y_s = _hermite(ta, pp_y, pp_f, tb, y, cur.y_dot, ts)
                m = mem_prev
            normalize_quaternions(y_s, P)
            o = rhs(ts, y_s, P, m)
            stats[_ST_RHS] += 1
            if o.status != EP_CONVERGED:
                break
            _track_peaks_call(peaks, ts, y_s, o, P)
            if j < nl:
                v = o.tensions[j]
            else:
                sf = o.specific_force_N[j - nl]
                v = np.sqrt(sf[0] * sf[0] + sf[1] * sf[1] + sf[2] * sf[2])
            k = 0
            while k < n and s_t[k] < ts:
                k += 1
            for i in range(n, k, -1):
                s_t[i] = s_t[i - 1]
                s_q[i] = s_q[i - 1]
            s_t[k] = ts
            s_q[k] = v
            n += 1
            best = 0
            for i in range(n):
                if s_q[i] > s_q[best]:
                    best = i
            if best == 0 or best == n - 1:
                break
            ts, vs = _vertex(
                s_t[best - 1], s_q[best - 1], s_t[best], s_q[best], s_t[best + 1], s_q[best + 1]
            )
            if np.isnan(ts) or abs(ts - s_t[best]) <= tiny:
                break
            # the best sample and its neighbours for the second pass
            s_t[:3] = s_t[best - 1 : best + 2].copy()
            s_q[:3] = s_q[best - 1 : best + 2].copy()
            n = 3


@jit_inline
def _dynamic_pressure(b, t, y, P):
    """1/2 rho V^2 [Pa] of body b's CG (:func:`air_speed_qbar`, as its column)."""
    y, P = borrowed((y, P))
    o = P.body_i[b, BI_OFFSET]
    return air_speed_qbar(y[o + S_R : o + S_R + 3], y[o + S_V : o + S_V + 3], t, P)[1]


@jit
def _table_drag(b, t, y, P):
    """Drag [N] of body b with coefficient tables: minus its aerodynamic force along the
    air-relative velocity of its moment reference point, q S (CA cos a + CN sin a) with
    S = Sref times the inflated fraction (``core.rhs.table_aero_state``; a 3DOF body
    flies at a = 0: q S CA)."""
    y, P = borrowed((y, P))
    o = P.body_i[b, BI_OFFSET]
    D = np.eye(3)
    if P.body_i[b, BI_DOF] == 6:
        D = dcm_NB(y[o + S_Q : o + S_Q + 4])
    still_air = core_rhs.is_still_air(P)
    st = core_rhs.table_aero_state(t, y, P, b, D, still_air)
    s = P.aero_f[b, AF_AXIS]
    a, phi = st[6], st[7]  # F_B at 10..12; in A: (s F_x, s F_y, F_z), V_A / V below
    return -(s * st[10] * np.cos(a) + np.sin(a) * (s * st[11] * np.sin(phi) + st[12] * np.cos(phi)))


@jit
def _canopy_drag(b, t, y, P):
    """Drag force magnitude [N] of canopy body b, 1/2 rho V^2 at its CG times its drag
    area (``core.rhs.drag_area``), or with coefficient tables :func:`_table_drag`: its
    ``drag`` column's quantity."""
    y, P = borrowed((y, P))
    if P.aero_i[b, AI_TABLE] > 0:
        return _table_drag(b, t, y, P)
    o = P.body_i[b, BI_OFFSET]
    speed, q, alt = air_speed_qbar(y[o + S_R : o + S_R + 3], y[o + S_V : o + S_V + 3], t, P)
    mach = np.nan
    if P.body_i[b, BI_CDT_LEN] > 0:
        uniform = core_rhs.is_uniform_air(P)
        mach = speed / (P.atm_sound if uniform else speed_of_sound(alt, P))
    return q * drag_area(t, P, b, mach)


@jit_inline
def _line_load(b, f, P, total=False):
    """Sum [N] of the tensions of the lines with an end on body b that count in its line
    load (``LT_LOAD``: not a line from a canopy upstream of a canopy b); with ``total``
    only those that also count in the canopies' total load."""
    f, P = borrowed((f, P))
    load = 0.0
    for li in range(f.tensions.shape[0]):
        pa, pb = P.line_topo[li, LT_A], P.line_topo[li, LT_B]
        role = P.line_topo[li, LT_LOAD]
        on_a = P.pt_i[pa, PI_KIND] == POINT_BODY and P.pt_i[pa, PI_INDEX] == b
        on_b = P.pt_i[pb, PI_KIND] == POINT_BODY and P.pt_i[pb, PI_INDEX] == b
        if (on_a and role & LOAD_A) or (on_b and role & LOAD_B):
            if not total or role & LOAD_TOTAL:
                load += f.tensions[li]
    return load


class PeakRows(NamedTuple):
    """First row of each block of the peaks array (:func:`_track_peaks`), for n_lines
    lines and n_bodies bodies: one row per line or body unless said."""

    tension: int  # line tension [N]
    acceleration: int  # per body |specific force| [m/s^2]
    dynamic_pressure: int  # per body, at its CG [Pa]
    line_load: int  # per body, the sum of the tensions of the lines on it [N]
    canopy_total: int  # one row: the sum of the canopies' (BI_CANOPY) line loads [N]
    load_at_total: int  # per body, its line load at that total's peak [N]
    drag: int  # per body with a canopy model, its drag force (_canopy_drag) [N]
    swing: int  # per 6DOF body, the angle of its +x axis from the local up [rad]
    alpha_total: int  # per 6DOF body, its total angle of attack [rad] (_track_angles)
    # what the tables were read at, for their range checks (executive.ranges); a low
    # block holds minus the least value
    table_alpha_low: int  # per 6DOF body with coefficient tables, its alpha_total [rad]
    table_mach: int  # per body with a CD(Mach) or coefficient table, its Mach (AO_MACH)
    table_mach_low: int
    # per body, its CG's geodetic altitude [m] beyond the altitude tables' ends: the
    # caller sets the rows to the ends (altitude_low: minus the low end; inf: no table)
    # and a step is looked at only if it could pass them (_track_altitude)
    altitude_high: int
    altitude_low: int
    # not a peak: per body, the cosine gate of _track_angles (-cos of the angle the next
    # step must beat to be worth its arctangent; -inf: none yet)
    alpha_gate: int
    n: int  # rows in all


@jit
def peak_rows(n_lines, n_bodies):
    """The :class:`PeakRows` of a system of n_lines lines and n_bodies bodies."""
    nl, nb = n_lines, n_bodies
    return PeakRows(
        0,
        nl,
        nl + nb,
        nl + 2 * nb,
        nl + 3 * nb,
        nl + 3 * nb + 1,
        nl + 4 * nb + 1,
        nl + 5 * nb + 1,
        nl + 6 * nb + 1,
        nl + 7 * nb + 1,
        nl + 8 * nb + 1,
        nl + 9 * nb + 1,
        nl + 10 * nb + 1,
        nl + 11 * nb + 1,
        nl + 12 * nb + 1,
        nl + 13 * nb + 1,
    )


@jit_inline
def _track_peaks(peaks, t, y, f, P):
    """Raise the running peaks (in place) with the accepted point (t, y), evaluation f.

    ``peaks`` (peak_rows(n_lines, n_bodies).n, 2), rows in :class:`PeakRows` blocks,
    column 0 the value, column 1 its time [s].  Strictly greater replaces, so a tie keeps
    the earliest time; the rows of each body's load at the canopies' total peak are
    rewritten whenever that total rises.
    """
    peaks, y, f, P = borrowed((peaks, y, f, P))
    nl = f.tensions.shape[0]
    nb = P.body_i.shape[0]
    pk = peak_rows(nl, nb)
    for i in range(nl):
        if f.tensions[i] > peaks[pk.tension + i, 0]:
            peaks[pk.tension + i, 0] = f.tensions[i]
            peaks[pk.tension + i, 1] = t
    for b in range(nb):
        sf = f.specific_force_N[b]
        acc = np.sqrt(sf[0] * sf[0] + sf[1] * sf[1] + sf[2] * sf[2])
        if acc > peaks[pk.acceleration + b, 0]:
            peaks[pk.acceleration + b, 0] = acc
            peaks[pk.acceleration + b, 1] = t
        q = f.aero[b, AO_QBAR]
        # at the CG, as the body's dynamic_pressure column: the RHS did not need it for a
        # body without aerodynamics, and took it at the moment reference point for one
        # with coefficient tables
        if np.isnan(q) or P.aero_i[b, AI_TABLE] > 0:
            q = _dynamic_pressure(b, t, y, P)
        if q > peaks[pk.dynamic_pressure + b, 0]:
            peaks[pk.dynamic_pressure + b, 0] = q
            peaks[pk.dynamic_pressure + b, 1] = t
        m = f.aero[b, AO_MACH]  # nan (never greater) without tables
        if m > peaks[pk.table_mach + b, 0]:
            peaks[pk.table_mach + b, 0] = m
            peaks[pk.table_mach + b, 1] = t
        if -m > peaks[pk.table_mach_low + b, 0]:
            peaks[pk.table_mach_low + b, 0] = -m
            peaks[pk.table_mach_low + b, 1] = t
        _track_altitude(peaks, pk, b, t, y, P)
    total = 0.0
    canopies = False
    for b in range(nb):
        load = _line_load(b, f, P)
        if load > peaks[pk.line_load + b, 0]:
            peaks[pk.line_load + b, 0] = load
            peaks[pk.line_load + b, 1] = t
        if P.body_i[b, BI_CANOPY]:
            total += _line_load(b, f, P, True)
            canopies = True
        if P.body_i[b, BI_CAN_LEN] > 0:
            drag = _canopy_drag(b, t, y, P)
            if drag > peaks[pk.drag + b, 0]:
                peaks[pk.drag + b, 0] = drag
                peaks[pk.drag + b, 1] = t
    six = False
    for b in range(nb):
        six = six or P.body_i[b, BI_DOF] == 6
    if six:
        _track_angles(peaks, pk, t, y, f, P)
    if canopies and total > peaks[pk.canopy_total, 0]:
        peaks[pk.canopy_total, 0] = total
        peaks[pk.canopy_total, 1] = t
        for b in range(nb):  # the share of each canopy at the total's peak
            peaks[pk.load_at_total + b, 0] = _line_load(b, f, P)
            peaks[pk.load_at_total + b, 1] = t


@jit
def _track_peaks_call(peaks, t, y, f, P):
    """:func:`_track_peaks` as a call, for the rare paths (a phase's start, a peak's
    refinement): the step's own path inlines it, and each inlined copy is compiled again."""
    _track_peaks(peaks, t, y, f, P)


# A cosine gate of _track_angles lets a step through within this much of its cosine: far
# above the roundings of a cosine formed from unit vectors (~1e-16), and ~1e-8 rad at the
# smallest angles (cos is flat at 0), far below anything a peak reports
GATE_SLACK = 1e-12


# The swing's peak is exact to this [rad]: a step whose swing cannot beat the peak by more
# is not worth its geodetic latitude (~0.3 us), a cost every step would pay while the
# peak is within swing_margin of zero (a body hanging straight down)
SWING_TOL = 1e-9


@jit
def swing_margin(r_eq, r_pol, sc):
    """An upper bound [rad] on the angle between the local up (the normal of the
    ellipsoid of radii r_eq, r_pol [m] at the geodetic latitude) and the geocentric
    direction r / |r| of a point whose geocentric latitude psi has |sin psi cos psi| = sc:
    twice the difference of geodetic and geocentric latitude at the surface, which is
    atan(e^2 sc / ((1 - e^2) cos^2 psi + sin^2 psi)) <= e^2 sc / (1 - e^2) (above the
    surface it is smaller), plus 1e-12 for roundings."""
    e2 = 1.0 - (r_pol / r_eq) ** 2
    return 2.0 * e2 * sc / (1.0 - e2) + 1e-12


@jit_inline
def _track_altitude(peaks, pk, b, t, y, P):
    """Raise body b's rows of altitude beyond the altitude tables' ends (``pk.altitude_high``
    and ``pk.altitude_low``, minus the altitude) with its CG's geodetic altitude at (t, y),
    the ``altitude`` column's value.  The altitude is solved only where it could pass a
    row: the ellipsoid lies between the spheres of radius r_pol and r_eq, so |r| - r_eq
    <= altitude <= |r| - r_pol."""
    o = P.body_i[b, BI_OFFSET]
    x0, x1, x2 = y[o + S_R], y[o + S_R + 1], y[o + S_R + 2]
    r = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    high, low = pk.altitude_high + b, pk.altitude_low + b
    if r - P.r_pol > peaks[high, 0] or P.r_eq - r > peaks[low, 0]:
        _lat, _lon, alt = geodetic_N_xyz(x0, x1, x2, t, P.omega_planet, P.r_eq, P.r_pol)
        if alt > peaks[high, 0]:
            peaks[high, 0] = alt
            peaks[high, 1] = t
        if -alt > peaks[low, 0]:
            peaks[low, 0] = -alt
            peaks[low, 1] = t


@jit_inline
def _track_angles(peaks, pk, t, y, f, P):
    """Raise the peaks of each 6DOF body's swing angle and total angle of attack with
    the accepted point (t, y), evaluation f: the quantities of its ``swing_angle`` and
    ``alpha_total`` columns (``core.rhs.body_aero_rows``; the same bits at a row).

    Most steps are far from a peak: the swing from the geocentric direction r / |r|,
    within :func:`swing_margin` of the swing from the local up, needs the geodetic
    latitude only where it could beat the peak by more than SWING_TOL; the angle of
    attack is compared by its cosine with a gate (``pk.alpha_gate``: -cos of the angle
    to beat, set when the peak rises; GATE_SLACK above the cosine's roundings) before
    its arctangent."""
    peaks, y, f, P = borrowed((peaks, y, f, P))
    nb = P.body_i.shape[0]
    dcms = np.zeros((nb, 3, 3))
    body_dcms_into(y, P.body_i, dcms)  # as the rows and the RHS form them
    for b in range(nb):
        if P.body_i[b, BI_DOF] != 6:
            continue
        o = P.body_i[b, BI_OFFSET]
        D = dcms[b]
        x0, x1, x2 = y[o + S_R], y[o + S_R + 1], y[o + S_R + 2]
        r2 = x0 * x0 + x1 * x1 + x2 * x2
        r = np.sqrt(r2)
        margin = swing_margin(P.r_eq, P.r_pol, abs(x2) * np.sqrt(x0 * x0 + x1 * x1) / r2)
        row = pk.swing + b
        if angle_from(D, x0 / r, x1 / r, x2 / r) + margin > peaks[row, 0] + SWING_TOL:
            lat, lon, _alt = geodetic_N_xyz(x0, x1, x2, t, P.omega_planet, P.r_eq, P.r_pol)
            up0, up1, up2 = up_N(lat, lon, t, P.omega_planet)
            swing = angle_from(D, up0, up1, up2)
            if swing > peaks[row, 0]:
                peaks[row, 0] = swing
                peaks[row, 1] = t
        row, gate = pk.alpha_total + b, pk.alpha_gate + b
        if P.aero_i[b, AI_TABLE] > 0:  # at the moment reference point, as the RHS read it
            at = f.aero[b, AO_ALPHA_T]
            if -at > peaks[pk.table_alpha_low + b, 0]:
                peaks[pk.table_alpha_low + b, 0] = -at
                peaks[pk.table_alpha_low + b, 1] = t
        else:
            at = -np.inf
            ua, va, wa = cg_air_B(t, y, P, b, D)
            c = ua / np.sqrt(ua * ua + va * va + wa * wa)
            if not (-c <= peaks[gate, 0]):
                at = total_angle(ua, va, wa)
        if at > peaks[row, 0]:
            peaks[row, 0] = at
            peaks[row, 1] = t
            peaks[gate, 0] = -(np.cos(at) + GATE_SLACK)


@jit
def _all_finite(y):
    """True if every element of y (1-d) is finite (np.all(np.isfinite(y)) without its
    temporary)."""
    for i in range(y.shape[0]):
        if not np.isfinite(y[i]):
            return False
    return True


@jit
def _finish(code, t, y, mem, n_rows, n_ev, side, stats, failure, owned):
    """The PhaseResult; y and the memory are copied (they may be views of the loop's
    buffers).

    ``owned`` (unread) holds the loop's buffers: numba frees a local array after its
    last use, so each return passes them here to keep them alive while their borrowed
    views are in use."""
    loop_stats = LoopStats(
        int(stats[_ST_STEPS]),
        int(stats[_ST_RHS]),
        int(stats[_ST_EP_ITER]),
        int(stats[_ST_EP_ITER_MAX]),
        stats[_ST_EP_RES_MAX],
        stats[_ST_H_LAST],
    )
    mem_out = Memory(mem.t, mem.lengths.copy(), mem.points.copy(), mem.peaks.copy())
    return PhaseResult(code, t, y.copy(), mem_out, n_rows, n_ev, side, loop_stats, failure)


@jit
def run_phase(P, y0, t0, t_phase0, mem0, ctl, ev, side0, record_start, buf, ro, peaks, guard):
    """Integrate one phase until ``ctl.t_stop``, a terminal event, a failure or full
    buffers -> PhaseResult.

    Parameters
    ----------
    P : RHSParams;  y0 : ndarray (n_state,) state at t0;  t0 : float [s]
    t_phase0 : float, start of the phase [s] (phase_time events)
    mem0 : Memory at t0;  ctl : StepControl;  ev : Events
    side0 : ndarray (n_events,) int, the sign of each g at t0 (0 = compute it)
    record_start : bool, write a row at t0
    buf : Buffers: rows on the absolute ``ctl.out_dt`` grid and at events, and
        every event crossing;  ro : RowOffsets of a row
    peaks : ndarray (peak_rows(n_lines, n_bodies).n, 2), raised in place at t0 and at every
        accepted point (each located event is one), never at interpolated output
        rows, so the peaks do not depend on ``out_dt`` (see :func:`_track_peaks`)
    guard : ndarray (n_lines + 2 n_bodies, core.guard.GC_WIDTH), the instability
        guard's state, updated in place at every accepted step
        (``core.guard.guard_step``); a flag ends the phase with ``LOOP_UNSTABLE``
    """
    # the caller holds the parameters, events, buffers, peaks and guard for the whole call
    P, ev, buf, peaks, guard = borrowed((P, ev, buf, peaks, guard))
    tab = _tableau(ctl.method)
    n_stages = tab.b.shape[0]
    h_nominal = ctl.h
    out_dt = ctl.out_dt
    t = t0
    mem = Memory(mem0.t, mem0.lengths.copy(), mem0.points.copy(), mem0.peaks.copy())
    stats = np.zeros(6)
    no_fail = Failure(0.0, EP_CONVERGED, 0.0)
    n_rows = 0
    n_ev = 0
    n_events = ev.value.shape[0]
    # Every evaluation of the loop is made in buffers allocated here, once: three point
    # slots (the accepted point, the step's end, the event search's trials; the first two
    # swap at each accepted step), the stages' scratch, and two memory sets (each new
    # memory is written into the set the current one is not in).  They are borrowed (no
    # reference counting): nothing of them leaves this call (_finish copies y and the
    # memory).
    n_state = y0.shape[0]
    n_work = rhs_work_size(P)
    slot_y = np.empty((3, n_state))
    slot_w = np.empty((3, n_work))
    slot_g = np.empty((3, n_events))
    step_k = np.empty((n_stages, n_state))
    step_yi = np.empty(n_state)
    step_w = np.empty(n_work)
    n_lines = mem0.lengths.shape[0]
    step_q = np.empty(n_lines)
    step_c = np.empty(n_lines)
    mem_l = np.empty((2, n_lines))
    mem_p = np.empty((2, mem0.points.shape[0], mem0.points.shape[1]))
    mem_k = np.empty((2, n_lines))
    phat = np.empty((max(P.n_ep, 1), 3))
    # the previous step's start (state, y_dot) and the quantities of _refine_peaks
    n_q = n_lines + P.body_i.shape[0]
    pp_y0 = np.empty(n_state)
    pp_f0 = np.empty(n_state)
    pk_q0 = np.empty((3, n_q))
    refine = (pp_y0, pp_f0, pk_q0)
    # alive to every return (numba frees a local array after its last use)
    owned = (
        slot_y,
        slot_w,
        slot_g,
        (step_k, step_yi, step_w, step_q, step_c),
        mem_l,
        mem_p,
        mem_k,
        phat,
        refine,
    )
    pp_y, pp_f, pk_q = borrowed(refine)
    sy, sw_, sg = borrowed((slot_y, slot_w, slot_g))
    sw = borrowed(StepWork(step_k, step_yi, step_w, step_q, step_c))
    ml, mp, mk, ph = borrowed((mem_l, mem_p, mem_k, phat))
    i_mem = -1  # the memory set ``mem`` is in (-1: its own arrays, the copy of mem0)
    i_smem = -1  # the set ``smem`` is in (kinematic rate)
    i_cur, i_new = 0, 1
    trial_slot = Slot(sy[2], sw_[2], sg[2])
    y = sy[i_cur]
    y[:] = y0

    cur = rhs_into(t, y, P, mem, sw_[i_cur])
    stats[_ST_RHS] += 1
    if cur.status != EP_CONVERGED:
        fail = Failure(t, cur.status, cur.ep_residual)
        return _finish(LOOP_EP_FAILED, t, y, mem, n_rows, n_ev, side0, stats, fail, owned)
    _track_peaks_call(peaks, t, y, cur, P)
    start_energy(guard, t, y, cur, P)  # the energy budget from the phase's start point
    pp = (np.nan, pp_y, pp_f)  # the previous step's start for _refine_peaks: none yet
    _quantities(cur, n_lines, P.body_i.shape[0], pk_q[1])
    thr = np.full(n_lines, TAUT_STRETCH)
    _carried_thresholds(side0, ev)
    g = _all_events(ev, t, t_phase0, y, P, cur.tensions, cur.lengths, cur.points_rel_N, sg[i_cur])
    side = side0.copy()
    locate = np.zeros(n_events, dtype=np.bool_)
    last_fire = np.full(n_events, -np.inf)
    for i in range(n_events):
        side[i] = _start_side(side[i], g[i], ev.i[i, EVC_DIRECTION])
    _line_thresholds(side, ev, g, thr)
    if record_start:
        n_rows = _record(buf.rows, n_rows, ro, t, y, cur, P, thr)
    h = h_nominal
    k_out = np.floor(t / out_dt + 1e-9) + 1.0
    # Fixed steps run on the absolute grid k h (after an event, the next step ends on
    # the next grid point), whatever the output grid: the steps, and so the peaks, do
    # not depend on out_dt.  Output times are then rows at the steps that land on
    # them and cubic Hermite rows in between.  Adaptive steps are clipped onto the
    # output times when these are coarser than the step, else interpolated.
    fixed = ctl.method == METHOD_RK4
    k_step = np.floor(t / h_nominal + 1e-9) + 1.0
    dense = fixed or out_dt < h_nominal * (1.0 - 1e-9)
    # the kinematic damping rate evaluates the whole step (stages, end, trials, dense
    # rows) with the memory advanced to its start; the paper's keeps the last step's
    kinematic = P.damping_rate == DAMP_BDF2 and P.n_ep > 0
    if kinematic:
        i_smem = 0
        smem = _step_memory(P, t, y, cur, mem, Memory(0.0, ml[0], mp[0], mk[0]), ph)
    else:
        smem = mem
    while True:
        if stats[_ST_STEPS] >= ctl.max_steps:
            return _finish(LOOP_MAX_STEPS, t, y, mem, n_rows, n_ev, side, stats, no_fail, owned)
        if n_rows >= buf.rows.shape[0] - 2 or n_ev >= buf.ev_t.shape[0] - n_events - 1:
            return _finish(LOOP_ROWS_FULL, t, y, mem, n_rows, n_ev, side, stats, no_fail, owned)
        t_out = k_out * out_dt
        t_new = k_step * h_nominal if fixed else t + h
        out_hit = False
        stop_hit = False
        if not dense and t_out <= t_new + 1e-9 * h:
            t_new = t_out
            out_hit = True
        if ctl.t_stop <= t_new + 1e-9 * h:
            t_new = ctl.t_stop
            stop_hit = True
            out_hit = abs(t_out - ctl.t_stop) <= 1e-9 * h
        hh = t_new - t
        new_slot = Slot(sy[i_new], sw_[i_new], sg[i_new])
        st = rk_step(t, y, hh, cur.y_dot, P, smem, tab, ctl.atol, ctl.rtol, sw, new_slot.y)
        stats[_ST_RHS] += n_stages - 1
        if st.status != EP_CONVERGED:
            fail = Failure(t, st.status, st.residual)
            return _finish(LOOP_EP_FAILED, t, y, mem, n_rows, n_ev, side, stats, fail, owned)
        err = st.error_norm
        if ctl.method == METHOD_DP54:
            if not np.isfinite(err):
                err = 1e10
            if err > 1.0:
                h = hh * max(0.2, 0.9 * err**-0.2)
                if h < 1e-12 * max(1.0, abs(t)):
                    return _finish(
                        LOOP_STEP_TOO_SMALL, t, y, mem, n_rows, n_ev, side, stats, no_fail, owned
                    )
                continue
        normalize_quaternions(st.y, P)
        if not _all_finite(st.y):
            fail = Failure(t, EP_CONVERGED, 0.0)
            return _finish(LOOP_NONFINITE, t, y, mem, n_rows, n_ev, side, stats, fail, owned)
        # memory after accepting this step: the values at its start
        i_next = 1 if i_mem == 0 else 0  # the memory set mem is not in
        if kinematic:
            mem_next = smem
        else:
            buf_next = Memory(0.0, ml[i_next], mp[i_next], mk[i_next])
            mem_next = memory_after_step(mem, t, cur, buf_next)
        new = _evaluate(t_new, st.y, hh, h, P, smem, mem_next, ev, t_phase0, new_slot)
        stats[_ST_RHS] += 1
        if new.f.status != EP_CONVERGED:
            fail = Failure(t_new, new.f.status, new.f.ep_residual)
            return _finish(LOOP_EP_FAILED, t, y, mem, n_rows, n_ev, side, stats, fail, owned)

        # ---- a contact inside the step: slack at both ends, taut between -----
        # (its events would see no sign change, its peak only the slack ends): the step
        # is cut at the point of its dense output where the line is taut, so that the
        # taut crossing is located below like any other
        i_h, t_h, q_h, i_s, q_s = _hidden_contact(t, y, cur, new, hh, side, ev, sw, P, smem, stats)
        if i_h < 0 and i_s >= 0 and fixed:
            li_s = ev.i[i_s, EVC_TARGET]
            if q_s > guard[li_s, GC_FLOOR]:
                # the stages loaded a line above the weight that neither the step's ends
                # nor its dense output show taut: a contact the step cannot resolve
                guard[li_s, GC_FLAG] = 5.0
                guard[li_s, GC_FLAG_T] = t + hh
                guard[li_s, GC_FLAG_Q] = q_s
                guard[li_s, GC_FLAG_R] = 1.0
                guard[li_s, GC_T0] = t
                return _finish(LOOP_UNSTABLE, t, y, mem, n_rows, n_ev, side, stats, no_fail, owned)
        if i_h >= 0:
            hc = t_h - t
            st, new = _trial_step(
                t, y, hc, h, cur, P, smem, mem_next, tab, ctl, ev, t_phase0, sw, new_slot
            )
            stats[_ST_RHS] += n_stages
            if st.status != EP_CONVERGED:
                fail = Failure(t, st.status, st.residual)
                return _finish(LOOP_EP_FAILED, t, y, mem, n_rows, n_ev, side, stats, fail, owned)
            if new.f.status != EP_CONVERGED:
                fail = Failure(new.t, new.f.status, new.f.ep_residual)
                return _finish(LOOP_EP_FAILED, t, y, mem, n_rows, n_ev, side, stats, fail, owned)
            li_h = ev.i[i_h, EVC_TARGET]
            if fixed and not new.g[i_h] > 0.0 and q_h > guard[li_h, GC_FLOOR]:
                # the step's own end at that point is slack: the step cannot carry the
                # contact its dense output shows (a bounce shorter than the step)
                guard[li_h, GC_FLAG] = 5.0
                guard[li_h, GC_FLAG_T] = t_h
                guard[li_h, GC_FLAG_Q] = q_h
                guard[li_h, GC_FLAG_R] = hh / h_nominal
                guard[li_h, GC_T0] = t
                return _finish(LOOP_UNSTABLE, t, y, mem, n_rows, n_ev, side, stats, no_fail, owned)
            hh = hc
            out_hit = abs(new.t - t_out) <= 1e-9 * h
            stop_hit = False
            err = st.error_norm

        # ---- event location: earliest crossing inside (t, t_new] ----------
        if _find_active(side, new, ev, last_fire, h_nominal, locate):
            hi = _locate_earliest(
                t,
                y,
                hh,
                h,
                cur,
                g,
                new,
                side,
                locate,
                P,
                smem,
                mem_next,
                tab,
                ctl,
                ev,
                t_phase0,
                stats,
                sw,
                trial_slot,
            )
            if hi < hh:
                hh = hi
                st, new = _trial_step(
                    t, y, hh, h, cur, P, smem, mem_next, tab, ctl, ev, t_phase0, sw, new_slot
                )
                stats[_ST_RHS] += n_stages
                out_hit = abs(new.t - t_out) <= 1e-9 * h
                stop_hit = False
                err = st.error_norm
                if st.status != EP_CONVERGED:
                    fail = Failure(t, st.status, st.residual)
                    return _finish(
                        LOOP_EP_FAILED, t, y, mem, n_rows, n_ev, side, stats, fail, owned
                    )
                if new.f.status != EP_CONVERGED:
                    fail = Failure(new.t, new.f.status, new.f.ep_residual)
                    return _finish(
                        LOOP_EP_FAILED, t, y, mem, n_rows, n_ev, side, stats, fail, owned
                    )

        # ---- accept -------------------------------------------------------
        crossings = _log_crossings(side, last_fire, new, ev, buf, n_ev)
        n_ev = crossings.n_ev
        if crossings.kink:
            _line_thresholds(side, ev, new.g, thr)
        # maxima between the accepted points (mem: the memory of the previous step)
        _quantities(new.f, n_lines, P.body_i.shape[0], pk_q[2])
        _refine_peaks(peaks, pp, pk_q, t, y, cur, mem, new, P, h_nominal, stats)
        pp_y[:] = y
        pp_f[:] = cur.y_dot
        pk_q[0] = pk_q[1]
        pk_q[1] = pk_q[2]
        pp = (t, pp_y, pp_f)
        prev_t, prev_y, prev_f = t, y, cur.y_dot  # in slot i_cur, intact until the next step
        t, y, cur, g, mem = new.t, new.y, new.f, new.g, new.mem
        i_cur, i_new = i_new, i_cur
        if kinematic:
            i_mem = i_smem  # mem is smem (in its set): it carries the kink flag to the next
            mem.points[:, MP_KINK] = 1.0 if crossings.kink else 0.0  # step_memory only
        elif _takes_next(hh, h):  # mem is mem_next (_memory_after), in set i_next
            i_mem = i_next
        stats[_ST_STEPS] += 1
        stats[_ST_EP_ITER] += cur.ep_iterations
        stats[_ST_EP_ITER_MAX] = max(stats[_ST_EP_ITER_MAX], cur.ep_iterations)
        stats[_ST_EP_RES_MAX] = max(stats[_ST_EP_RES_MAX], cur.ep_residual)
        stats[_ST_H_LAST] = hh
        _track_peaks(peaks, t, y, cur, P)
        if guard_step(guard, t, hh, y, cur, P, fixed, h_nominal) >= 0:
            n_rows = _record(buf.rows, n_rows, ro, t, y, cur, P, thr)
            return _finish(LOOP_UNSTABLE, t, y, mem, n_rows, n_ev, side, stats, no_fail, owned)
        if dense:
            n_rows, k_out = _emit_dense_rows(
                buf, n_rows, ro, k_out, out_dt, h, prev_t, prev_y, prev_f, new, P, stats, thr
            )
            out_hit = abs(k_out * out_dt - t) <= 1e-9 * h
        if out_hit:
            k_out += 1.0
        if out_hit or crossings.logged or stop_hit:
            n_rows = _record(buf.rows, n_rows, ro, t, y, cur, P, thr)
        if crossings.terminal:
            return _finish(
                LOOP_TERMINAL_EVENT, t, y, mem, n_rows, n_ev, side, stats, no_fail, owned
            )
        if stop_hit:
            return _finish(LOOP_STOP_TIME, t, y, mem, n_rows, n_ev, side, stats, no_fail, owned)
        if kinematic:
            i_smem = 1 if i_mem == 0 else 0
            buf_s = Memory(0.0, ml[i_smem], mp[i_smem], mk[i_smem])
            smem = _step_memory(P, t, y, cur, mem, buf_s, ph)
        else:
            smem = mem
        if fixed:
            while k_step * h_nominal <= t + 1e-9 * h_nominal:
                k_step += 1.0
        else:
            h = min(h_nominal, hh * min(5.0, 0.9 * max(err, 1e-10) ** -0.2))


@jit_inline
def air_speed_qbar(r_N, v_N, t, P):
    """Air-relative speed [m/s], dynamic pressure 1/2 rho V^2 [Pa] and geodetic altitude
    [m] of a point at r_N (3,) [m, N] moving at v_N (3,) [m/s, N]; in still air (constant
    density, no wind) the altitude, which nothing then needs, is 0.  What the output
    columns and the peaks of dynamic pressure both use (the same bits).  Inlined into its
    callers: a call per output row passed P by value, 15x the time of the loop."""
    if core_rhs.is_uniform_air(P):
        w = P.omega_planet
        rho = P.atm_rho0 * P.atm_scale
        va0 = v_N[0] + w * r_N[1]
        va1 = v_N[1] - w * r_N[0]
        va2 = v_N[2]
        speed = np.sqrt(va0 * va0 + va1 * va1 + va2 * va2)
        return speed, 0.5 * rho * speed**2, 0.0
    va0, va1, va2, alt = air_velocity(r_N, v_N, t, P)
    speed = np.sqrt(va0 * va0 + va1 * va1 + va2 * va2)
    return speed, 0.5 * density(alt, P) * speed**2, alt


@jit
def body_air_rows(r_N, v_N, t, P):
    """Air-relative speed [m/s], dynamic pressure [Pa] and Mach number (nan without a
    speed of sound), each (n,), for rows r_N, v_N (n, 3) (:func:`air_speed_qbar`)."""
    r_N, v_N, t, P = borrowed((r_N, v_N, t, P))  # no reference counting per row
    n = r_N.shape[0]
    speed = np.empty(n)
    qbar = np.empty(n)
    mach = np.empty(n)
    uniform = core_rhs.is_uniform_air(P)
    for i in range(n):
        speed[i], qbar[i], alt = air_speed_qbar(r_N[i], v_N[i], t[i], P)
        mach[i] = speed[i] / (P.atm_sound if uniform else speed_of_sound(alt, P))
    return speed, qbar, mach
