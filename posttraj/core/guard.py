"""Runtime instability guard of fixed-step runs (issue 10, item 3).

``posttraj check`` refuses a phase whose RK4 step lies outside the stability region of
its stiffest linear line mode (``model.checks.stability_problems``).  A run can still
become unstable: a nonlinear line stiffens, a dispersed sample or a phase's ``set``
moves a mode out, a point-mass confluence or an aerodynamic mode was not estimated.
An explicit method outside its stability region amplifies a mode by |R(h lambda)| > 1
*every step* (RK4: R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24), so the signature is
geometric growth at the step scale, which physics sampled by the same steps does not
produce.  This guard watches, at every accepted step, the rate of change

    r_n = (q_n - q_{n-1}) / h_n

of each monitored quantity q: every line's tension [N], every body's specific-force
magnitude [m/s^2] and angular speed [rad/s].  Two tests, both on r (so a kink, where
r jumps once, or a step shortened onto an event, counts at most once):

* **fast growth**: |r| grows by at least ``FAST_RATIO`` (4) at each of ``FAST_STEPS``
  (4) consecutive steps (x 256 in 4 steps) while |q| exceeds its floor (the system's
  weight for a tension, 1 g for a specific force, 1 rad/s for an angular speed).  A
  ratio counts only from a change above rounding (``NOISE_CHANGE``, 1e-9 of |q|): a
  sliver step between two near-coincident events changes q by ~1e-17 of itself, and the
  next real step's rate is then 1e19 times its rate without any instability.  A
  resolved physical transient does not: a line coming taut or a power-law canopy fill
  (t/t_f)^p raises r by ((n+1)/n)^(p-1), >= 4 for at most 3 steps up to p = 6.  An
  RK4 mode at |omega h| = 7 grows x 100 a step.  A steeper elastic law (a hysteretic
  line reloading as T_m u^9) grows longer: the test waits :func:`fast_steps` steps.
* **a growing oscillation the step does not resolve**: in consecutive windows of
  ``WINDOW`` (16) steps, the mean of |r_n - r_(n-1)| / (|r_n| + |r_(n-1)|) is >=
  ``SLOW_HF`` (0.65): a signal turning by theta a step gives 0.5 at 45 degrees (8 steps
  a period), 0.60 at 60, 0.78 at 90, 0.72-0.84 at 100-110 degrees, where RK4's unstable
  modes near its boundary on the imaginary axis turn (R(2.9 i) = 1.19 at -103 degrees,
  R(3.2 i) = 2.27 at -84), growing or not; and the window's largest |r| h grows by >=
  ``SLOW_RATIO`` (1.5) over ``SLOW_WINDOWS`` (3) windows in a row, above a floor of
  1e-6 of the fast floor (rounding noise does not grow).  This catches a mode just
  outside the region (|R| = 1.05 .. 4), which the fast test does not; a physical
  oscillation the step resolves (>= 6 steps a period), growing or not, stays below.
  (A mode leaving the region on the negative real axis grows without turning,
  R(-3) = +1.375: the energy test below sees it.)

* **a bounce shorter than the step**: a line that goes taut and slack again within
  ``BOUNCE_STEPS`` (0.7) of a nominal step while carrying more than the system's weight.
  A linear tension-only line mode (T = K x + C x' >= 0) bounces for 3.14 / omega
  undamped and at least 2.0 / omega at any damping ratio, and RK4 is stable to
  |h lambda| <= 2.83 (undamped) ... 2.785 (critical): at the region's edge a bounce lasts
  >= 0.716 of a step.  A shorter one means its mode is outside the region (the x100
  stiff-riser case's snatches last 0.54-0.70 of a step), and its peak is not resolved
  even when the energy test does not yet see the chatter.
* **energy from nowhere**: the lines' elastic energy plus the bodies' (and point-mass
  confluences') translational kinetic energy E, planet frame, against the budget B
  physics allows: the kinetic and elastic energy at the start, plus the
  gravitational energy released since (the drop of sum -mu m / r, when positive) and the
  work of every other force on the bodies, the integral of (m a_sf - F_lines) . v
  (a_sf the specific force, F_lines the line forces at the body's attach points, v
  planet-relative: what remains is aerodynamics, and with added mass what the air's
  apparent mass takes; supplied where positive, less what it dissipated where
  negative), plus a floor of the system's weight times 0.1 m.  In the planet's frame
  gravity is conservative, Coriolis does no work, the line damping and hysteresis
  dissipate: a physical run has E <= B.  The test flags E - B > ``ENERGY_FRACTION``
  (1/2) of the energy that has flowed, S = B + 2 x (dissipated) (what it omits, the
  bodies' rotation and the centrifugal potential, and the quadrature of the work are
  far below that: the bundled decks stay below 1e-3 S).  An unstable step creates
  energy each time it acts: a stiff line that comes taut for less than a step
  returns more than it took, and the excess, even where drag dissipates it again at
  once, accumulates in E - B.  A line's energy is the work done on its elastic law
  (``core.confluence.line_energy``: stored, plus what a hysteretic one dissipated).

The budget restarts at every phase boundary (:func:`restart_energy`).  The guard array ``G`` (n_lines + 2 n_bodies, ``GC_WIDTH``) carries the test state across
``run_phase`` calls (the executive owns it, like the peaks); ``guard_array`` builds it.
"""

from __future__ import annotations

import numpy as np

from posttraj.core._jit import borrowed, jit, jit_inline
from posttraj.core.confluence import elastic_tension, line_energy, line_peak
from posttraj.core.params import (
    BF_MASS,
    BI_DOF,
    BI_OFFSET,
    CI_MODEL,
    CI_OFFSET,
    CONF_POINT_MASS,
    LF_C,
    LF_K,
    LF_L0,
    LF_MODEL,
    LT_A,
    LT_B,
    MAT_LINEAR,
    PI_INDEX,
    PI_KIND,
    POINT_BODY,
    S_OMEGA,
    S_R,
    S_V,
    TAUT_STRETCH,
)

FAST_RATIO = 4.0
# the gravity [m/s^2] that sets the floors (the system's weight, 1 g) is at least this:
# in weightlessness (a test in vacuum on a planet with mu ~ 0) the weight is no load
# scale, and floors of ~1e-20 N flagged lines grazing their free length at 1e-9 N, where
# the loose-line rule of an equilibrium point lets a few nanometres of stretch come and go
MIN_FLOOR_GRAVITY = 0.01 * 9.80665
FAST_STEPS = 4
WINDOW = 16
SLOW_HF = 0.65  # window mean of |r_n - r_(n-1)| / (|r_n| + |r_(n-1)|): < 5 steps a period
SLOW_RATIO = 1.5
SLOW_WINDOWS = 3
SLOW_FLOOR = 1e-6  # the slow test's floor on |r| h, relative to the fast test's floor on |q|
# at a solver failure or a non-finite state, a quantity whose |r| grew x >= this over >= 2
# consecutive steps names the cause (the blow-up outran the fast test)
FAILURE_GROWTH = 16.0

# columns of G
(
    GC_LAST,  # q at the last accepted step (nan: none yet)
    GC_RATE,  # r at the last accepted step
    GC_STREAK,  # consecutive fast-growth steps
    GC_GROWTH,  # product of the |r| ratios over the streak
    GC_FLOOR,  # the fast test's floor on |q| (SI of q)
    GC_T0,  # time the current fast-growth streak started [s]
    GC_WIN_N,  # steps in the current window
    GC_WIN_DIFF,  # sum of |r_n - r_(n-1)| / (|r_n| + |r_(n-1)|) in the current window
    GC_WIN_MAX,  # largest |r| h in the current window
    GC_WIN_PREV,  # largest |r| h of the previous window (0: none / not oscillating)
    GC_WIN_STREAK,  # consecutive growing oscillating windows
    GC_FLAG,  # 0 none, 1 fast growth, 2 growing unresolved oscillation, 3 energy,
    # 4 bounce shorter than the step, 5 a contact inside one step (core.integrate)
    GC_FLAG_T,  # time of the flag [s]
    GC_FLAG_Q,  # q at the flag
    GC_FLAG_R,  # the growth factor of |r| (fast) or of the windows' amplitude (slow)
    GC_WIN_GROWTH,  # product of the windows' amplitude ratios over the window streak
    GC_WIN_T0,  # start of the first window of the window streak [s]
    GC_WIN_START,  # start of the current window [s]
    GC_WIN_SUM,  # number of terms of GC_WIN_DIFF
    GC_DQ,  # |q_n - q_(n-1)| at the last accepted step
    GC_TAUT_T0,  # a line's current taut interval: its start [s] (nan: slack)
    GC_TAUT_MAX,  # a line's current taut interval: its largest tension [N]
) = range(22)
GC_WIDTH = 22
# a line's tension-only bounce (taut -> slack) above the weight lasting less than this many
# nominal steps flags (flag 4): a linear line mode inside RK4's stability region bounces for
# at least 0.716 of a step at the region's edge (damping ratio ~1; 1.11 undamped, 0.92 at
# 0.5, 1.6 at 1.5: tests/engine/test_instability_guard.py derives it)
BOUNCE_STEPS = 0.7


def _edge_bounce_steps(zeta: float) -> tuple[float, float]:
    """(steps a linear line mode's tension-only bounce lasts at RK4's stability edge,
    that edge's omega h) at damping ratio ``zeta``: the bounce of x'' + 2 zeta x' + x = 0,
    x(0) = 0, x'(0) = 1 until T = x + 2 zeta x' = 0 again (closed form, bisection), over the
    edge step h = |z_edge| / |lambda| along the direction of the root of largest magnitude."""
    if zeta < 1.0:
        wd = np.sqrt(1.0 - zeta * zeta)

        def tension(t):
            e = np.exp(-zeta * t)
            x = e * np.sin(wd * t) / wd
            v = e * (np.cos(wd * t) - zeta * np.sin(wd * t) / wd)
            return x + 2.0 * zeta * v

        lam = complex(-zeta, wd)
    else:
        sq = np.sqrt(max(zeta * zeta - 1.0, 0.0))
        r1, r2 = -zeta + sq, -zeta - sq

        def tension(t):
            if sq == 0.0:
                x, v = t * np.exp(-t), (1.0 - t) * np.exp(-t)
            else:
                x = (np.exp(r1 * t) - np.exp(r2 * t)) / (r1 - r2)
                v = (r1 * np.exp(r1 * t) - r2 * np.exp(r2 * t)) / (r1 - r2)
            return x + 2.0 * zeta * v

        lam = complex(r2, 0.0)
    ts = np.linspace(1e-6, 60.0, 6001)
    neg = np.nonzero(tension(ts) <= 0.0)[0][0]
    lo, hi = ts[neg - 1], ts[neg]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if tension(mid) > 0.0 else (lo, mid)
    d = lam / abs(lam)
    zlo, zhi = 0.0, 4.0
    for _ in range(80):
        z = 0.5 * (zlo + zhi)
        w = z * d
        if abs(1 + w + w * w / 2 + w**3 / 6 + w**4 / 24) > 1.0 + 1e-12:
            zhi = z
        else:
            zlo = z
    return 0.5 * (lo + hi) * abs(lam) / zlo, zlo


# the bounce at the stability edge [steps] by damping ratio (BOUNCE_ZETA, 0 ... 3), and the
# largest edge omega h; a line between kinematic ends with stiffness K and damping C that
# RK4 holds has omega h <= BOUNCE_EDGE_MAX, so zeta = C omega / (2 K) <= C
# BOUNCE_EDGE_MAX / (2 K h): its bounce lasts at least the table's least value up to that
# zeta (bounce_steps), 1.11 steps for an undamped line, not only the 0.716 of the worst
# damping ratio
BOUNCE_ZETA = np.linspace(0.0, 3.0, 151)
_EDGE = np.array([_edge_bounce_steps(float(z)) for z in BOUNCE_ZETA])
BOUNCE_EDGE = _EDGE[:, 0].copy()
BOUNCE_EDGE_MAX = float(_EDGE[:, 1].max())
BOUNCE_MARGIN = 0.97  # of the edge's bounce (BOUNCE_STEPS is 0.978 of its least value)
# the fast test's ratios count only from a change |q_n - q_(n-1)| above this fraction of
# max(|q|, floor): below, the change is rounding (a 1e-9 s sliver step between two
# events, a quantity at rest) and its ratio to the next change means nothing
NOISE_CHANGE = 1e-9
# the last row of G holds the energy test: budget at the start (kinetic + elastic) [J],
# the positive work [J], the floor [J], the last energy [J], the last budget [J], the last
# power [W], the largest excess / scale so far, sum -mu m / r at the start [J], the
# negative work (dissipated) [J], the last scale [J] (columns EC_*; GC_FLAG* its flag)
(
    EC_START,
    EC_WORK,
    EC_FLOOR,
    EC_LAST,
    EC_BUDGET,
    EC_POWER,
    EC_MAX_RATIO,
    EC_PE0,
    EC_WNEG,
    EC_SCALE,
) = range(10)
ENERGY_FRACTION = 0.5


def guard_array(n_lines: int, n_bodies: int, weight: float, gravity: float) -> np.ndarray:
    """A fresh guard array: rows lines, then body specific forces, then body angular
    speeds; ``weight`` [N] and ``gravity`` [m/s^2] set the fast test's floors."""
    G = np.zeros((n_lines + 2 * n_bodies + 1, GC_WIDTH))
    G[:-1, GC_LAST] = np.nan
    G[:-1, GC_GROWTH] = 1.0
    G[:-1, GC_TAUT_T0] = np.nan
    G[:n_lines, GC_FLOOR] = weight
    G[n_lines : n_lines + n_bodies, GC_FLOOR] = gravity
    G[n_lines + n_bodies : -1, GC_FLOOR] = 1.0
    G[-1, EC_START] = np.nan  # set at the loop's start point (start_energy)
    G[-1, EC_FLOOR] = 0.1 * weight
    G[-1, EC_MAX_RATIO] = -np.inf
    return G


def restart_energy(G: np.ndarray) -> None:
    """Restart the energy test's budget at the next phase's start point (in place,
    :func:`start_energy`): a phase boundary may change the model (a line's length or
    stiffness, a mass), and with it the energy, by a ``set``."""
    G[-1, EC_START] = np.nan
    G[-1, EC_WORK] = 0.0
    G[-1, EC_WNEG] = 0.0


@jit
def fast_steps(p):
    """Consecutive x ``FAST_RATIO`` growth steps the fast test needs where the quantity
    can rise as a power (t - t0)^p of the time since a line came taut (a hysteretic line
    reloading on its unloading branch T_m u^p: p = 9 at a loss factor of 0.8; a
    stiffening table).  Sampled at t0 + a h, t0 + (1 + a) h, ... after the taut event's
    step (a -> 0: a sliver), the rate's ratios are one arbitrary, then those of the
    differences d_n = n^p - (n-1)^p; the test waits 2 steps past the count of those >= 4
    (p = 9: 511, 37.5, 12.6, 6.97, 4.80, 3.73: 7 steps), never fewer than ``FAST_STEPS``
    (a linear line: 4)."""
    if not p > 1.0:
        return FAST_STEPS  # a linear law: every ratio n / (n - 1) < 4 (the loop's answer)
    p = min(p, 200.0)
    count = 0
    n = 2.0
    while True:
        # d_n / d_(n-1), each d_k = k^p (1 - ((k-1)/k)^p)
        hi = 1.0 - ((n - 1.0) / n) ** p
        lo = 1.0 - ((n - 2.0) / (n - 1.0)) ** p
        ratio = (n / (n - 1.0)) ** p * hi / lo
        if not ratio >= FAST_RATIO:
            break
        count += 1
        n += 1.0
    return max(FAST_STEPS, count + 2)


@jit
def _power(i, x, f, P):
    """Local exponent p = (dT/dx) x / T of material line i's elastic law at stretch x [m]
    (1 for a slack one): the power of the stretch its tension rises as (a linear line's is
    1; guard_step does not call this for one)."""
    lf = P.line_f[i]
    if not x > 0.0 or not f.tensions[i] > 0.0:
        return 1.0
    strain = x / lf[LF_L0]
    tension, slope = elastic_tension(strain, lf, line_peak(f.peaks, i, P.line_f))
    if not tension > 0.0:
        return 1.0
    return max(1.0, slope * strain / tension)


@jit
def _guard_one(G, j, t, hh, q, need=FAST_STEPS):
    """Update row j with the value q at the accepted step ending at t (length hh);
    returns True if it flags (the fast test after ``need`` growth steps)."""
    last = G[j, GC_LAST]
    G[j, GC_LAST] = q
    if np.isnan(last) or hh <= 0.0:
        return False
    r = (q - last) / hh
    r_prev = G[j, GC_RATE]
    G[j, GC_RATE] = r
    a, a_prev = abs(r), abs(r_prev)
    floor = G[j, GC_FLOOR]
    dq_prev = G[j, GC_DQ]
    G[j, GC_DQ] = abs(q - last)
    # fast growth (from a change above rounding)
    resolved = dq_prev > NOISE_CHANGE * max(abs(last), floor)
    if a_prev > 0.0 and resolved and a >= FAST_RATIO * a_prev:
        if G[j, GC_STREAK] == 0.0:
            G[j, GC_T0] = t - hh
        G[j, GC_STREAK] += 1.0
        G[j, GC_GROWTH] *= a / a_prev
    else:
        G[j, GC_STREAK] = 0.0
        G[j, GC_GROWTH] = 1.0
    if G[j, GC_STREAK] >= need and abs(q) > floor:
        G[j, GC_FLAG] = 1.0
        G[j, GC_FLAG_T] = t
        G[j, GC_FLAG_Q] = q
        G[j, GC_FLAG_R] = G[j, GC_GROWTH]
        return True
    # a growing oscillation the step does not resolve: windows of WINDOW steps
    if G[j, GC_WIN_N] == 0.0:
        G[j, GC_WIN_START] = t - hh
    elif a + a_prev > 0.0:
        G[j, GC_WIN_DIFF] += abs(r - r_prev) / (a + a_prev)
        G[j, GC_WIN_SUM] += 1.0
    G[j, GC_WIN_N] += 1.0
    G[j, GC_WIN_MAX] = max(G[j, GC_WIN_MAX], a * hh)
    if G[j, GC_WIN_N] >= WINDOW:
        amp = G[j, GC_WIN_MAX]
        prev = G[j, GC_WIN_PREV]
        n_terms = G[j, GC_WIN_SUM]
        oscillating = (
            n_terms > 0.0 and G[j, GC_WIN_DIFF] >= SLOW_HF * n_terms and amp > SLOW_FLOOR * floor
        )
        if oscillating and prev > 0.0 and amp >= SLOW_RATIO * prev:
            if G[j, GC_WIN_STREAK] == 0.0:
                G[j, GC_WIN_GROWTH] = 1.0
            G[j, GC_WIN_STREAK] += 1.0
            G[j, GC_WIN_GROWTH] *= amp / prev
        else:
            G[j, GC_WIN_STREAK] = 0.0
            G[j, GC_WIN_T0] = G[j, GC_WIN_START]
        G[j, GC_WIN_PREV] = amp if oscillating else 0.0
        G[j, GC_WIN_N] = 0.0
        G[j, GC_WIN_DIFF] = 0.0
        G[j, GC_WIN_SUM] = 0.0
        G[j, GC_WIN_MAX] = 0.0
        if G[j, GC_WIN_STREAK] >= SLOW_WINDOWS:
            G[j, GC_FLAG] = 2.0
            G[j, GC_FLAG_T] = t
            G[j, GC_FLAG_Q] = q
            G[j, GC_FLAG_R] = G[j, GC_WIN_GROWTH]
            return True
    return False


@jit
def bounce_steps(k, c, h):
    """Least bounce [steps of h] of a linear line mode of stiffness k [N/m] and damping c
    [N s/m] that RK4 holds at step h [s] (any mass): ``BOUNCE_MARGIN`` of the table's
    least value over the damping ratios the mode can have, never below ``BOUNCE_STEPS``."""
    if not (k > 0.0 and h > 0.0):
        return BOUNCE_STEPS
    zeta_max = c * BOUNCE_EDGE_MAX / (2.0 * k * h)
    least = np.inf
    for i in range(BOUNCE_ZETA.shape[0]):
        least = min(least, BOUNCE_EDGE[i])
        if BOUNCE_ZETA[i] >= zeta_max:
            break
    return max(BOUNCE_STEPS, BOUNCE_MARGIN * least)


@jit
def _bounce_limit(P, i, h):
    """Bounce threshold [steps] of line i: :func:`bounce_steps` for a linear line between
    kinematic ends (bodies, point-mass confluences), else ``BOUNCE_STEPS`` (a line into an
    equilibrium point is in series with the point's other lines; a material's slope
    varies)."""
    lf = P.line_f[i]
    if lf[LF_MODEL] != MAT_LINEAR:
        return BOUNCE_STEPS
    for end in (P.line_topo[i, LT_A], P.line_topo[i, LT_B]):
        if P.pt_i[end, PI_KIND] != POINT_BODY:
            c = P.pt_i[end, PI_INDEX]
            if P.conf_i[c, CI_MODEL] != CONF_POINT_MASS:
                return BOUNCE_STEPS
    return bounce_steps(lf[LF_K], lf[LF_C], h)


@jit
def _guard_bounce(G, j, t, hh, q, h_nom, limit=BOUNCE_STEPS):
    """Update line row j's taut interval with the tension q [N] at the accepted step ending
    at t (length hh); True (flag 4) if a bounce above the floor (the system's weight) ended
    within ``limit`` nominal steps ``h_nom`` [s] (``BOUNCE_STEPS``, or the line's
    :func:`_bounce_limit`): its mode is outside the region."""
    if q > 0.0:
        if np.isnan(G[j, GC_TAUT_T0]):
            # a step cut short ends on a located event, here the line's own taut crossing
            # (every line's taut and slack are events); a full step may hide the crossing
            # anywhere in it, so the bounce is timed from the step's start (never shorter)
            G[j, GC_TAUT_T0] = t if hh < (1.0 - 1e-6) * h_nom else t - hh
            G[j, GC_TAUT_MAX] = q
        else:
            G[j, GC_TAUT_MAX] = max(G[j, GC_TAUT_MAX], q)
        return False
    t0 = G[j, GC_TAUT_T0]
    if np.isnan(t0):
        return False
    G[j, GC_TAUT_T0] = np.nan
    if h_nom > 0.0 and G[j, GC_TAUT_MAX] > G[j, GC_FLOOR] and t - t0 < limit * h_nom:
        G[j, GC_FLAG] = 4.0
        G[j, GC_FLAG_T] = t
        G[j, GC_FLAG_Q] = G[j, GC_TAUT_MAX]
        G[j, GC_FLAG_R] = (t - t0) / h_nom
        G[j, GC_T0] = t0
        return True
    return False


@jit_inline
def _energies(y, f, P):
    """(elastic energy of the lines [J], translational kinetic energy of the bodies and
    point-mass confluences in the planet frame [J], their sum of -mu m / r [J], the power
    of the forces on the bodies other than gravity and the lines, sum (m a_sf - F_lines)
    . v [W], v planet-relative)."""
    nl = f.tensions.shape[0]
    nb = P.body_i.shape[0]
    elastic = 0.0
    for i in range(nl):
        x = f.lengths[i] - P.line_f[i, LF_L0]
        if x > 0.0 and f.tensions[i] > 0.0:  # released lines carry no tension
            lf = P.line_f[i]
            elastic += line_energy(x, lf[LF_L0], lf[LF_K], lf, line_peak(f.peaks, i, P.line_f))
    w = P.omega_planet
    kinetic = 0.0
    potential = 0.0
    power = 0.0
    for c in range(P.conf_i.shape[0]):
        if P.conf_i[c, CI_MODEL] == CONF_POINT_MASS:
            o = P.conf_i[c, CI_OFFSET]
            m = P.conf_mass[c]
            r0, r1, r2 = y[o + S_R], y[o + S_R + 1], y[o + S_R + 2]
            v0 = y[o + S_V] + w * r1
            v1 = y[o + S_V + 1] - w * r0
            v2 = y[o + S_V + 2]
            kinetic += 0.5 * m * (v0 * v0 + v1 * v1 + v2 * v2)
            potential -= P.mu * m / np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    for b in range(nb):
        o = P.body_i[b, BI_OFFSET]
        m = P.body_f[b, BF_MASS]
        r0, r1, r2 = y[o + S_R], y[o + S_R + 1], y[o + S_R + 2]
        v0 = y[o + S_V] + w * r1
        v1 = y[o + S_V + 1] - w * r0
        v2 = y[o + S_V + 2]
        v2sum = v0 * v0 + v1 * v1 + v2 * v2
        kinetic += 0.5 * m * v2sum
        potential -= P.mu * m / np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        fx = m * f.specific_force_N[b, 0]
        fy = m * f.specific_force_N[b, 1]
        fz = m * f.specific_force_N[b, 2]
        for i in range(nl):  # less the line forces at the body's attach points
            if f.tensions[i] <= 0.0:
                continue
            pa, pb = P.line_topo[i, LT_A], P.line_topo[i, LT_B]
            for p, q in ((pa, pb), (pb, pa)):
                if P.pt_i[p, PI_KIND] == POINT_BODY and P.pt_i[p, PI_INDEX] == b:
                    d0 = f.points_rel_N[q, 0] - f.points_rel_N[p, 0]
                    d1 = f.points_rel_N[q, 1] - f.points_rel_N[p, 1]
                    d2 = f.points_rel_N[q, 2] - f.points_rel_N[p, 2]
                    n = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                    if n > 0.0:
                        fx -= f.tensions[i] * d0 / n
                        fy -= f.tensions[i] * d1 / n
                        fz -= f.tensions[i] * d2 / n
        power += fx * v0 + fy * v1 + fz * v2
    return elastic, kinetic, potential, power


@jit_inline
def _guard_energy(G, t, hh, y, f, P):
    """The energy test (module docstring) at an accepted point; True if it flags."""
    e = G.shape[0] - 1
    elastic, kinetic, potential, power = _energies(y, f, P)
    if np.isnan(G[e, EC_START]):
        G[e, EC_START] = elastic + kinetic
        G[e, EC_PE0] = potential
        G[e, EC_POWER] = power
        return False
    # the work over the step, trapezoidal, supplied (> 0) or dissipated
    work = 0.5 * (G[e, EC_POWER] + power) * hh
    G[e, EC_POWER] = power
    if work > 0.0:
        G[e, EC_WORK] += work
    else:
        G[e, EC_WNEG] -= work
    supplied = G[e, EC_START] + max(G[e, EC_PE0] - potential, 0.0) + G[e, EC_WORK]
    budget = supplied - G[e, EC_WNEG] + G[e, EC_FLOOR]
    scale = supplied + G[e, EC_WNEG] + G[e, EC_FLOOR]
    energy = elastic + kinetic
    G[e, EC_LAST] = energy
    G[e, EC_BUDGET] = budget
    G[e, EC_SCALE] = scale
    G[e, EC_MAX_RATIO] = max(G[e, EC_MAX_RATIO], (energy - budget) / scale)
    if energy - budget > ENERGY_FRACTION * scale:
        G[e, GC_FLAG] = 3.0
        G[e, GC_FLAG_T] = t
        G[e, GC_FLAG_Q] = elastic
        return True
    return False


@jit
def start_energy(G, t, y, f, P):
    """Start the energy test's budget at the point (t, y), evaluation ``f``, where the
    phase loop starts, unless it runs already (a loop called again with full buffers).
    Started at the first accepted point instead (as it was), the budget took in whatever
    the first step created: a heavily damped tether (1e7 N/m, 1e6 N s/m, dt 0.01 s)
    stretched 0.2 m, its lighter mass leaving at 20 m/s, flew apart in one step and the
    run ended COMPLETED."""
    G, y, f, P = borrowed((G, y, f, P))
    if np.isnan(G[G.shape[0] - 1, EC_START]):
        _guard_energy(G, t, 0.0, y, f, P)


@jit_inline
def guard_step(G, t, hh, y, f, P, fixed, h_nom):
    """Update the guard ``G`` with the accepted point (t, y), evaluation ``f`` (a
    ``core.rhs.RHSOut``), step length hh [s] of the nominal ``h_nom`` [s].  Returns the
    index of the first row that flags (see the module docstring), -1 if none.  The rate
    and bounce tests watch fixed steps only (``fixed``; an adaptive step is cut by its
    error control instead), the energy test every step."""
    G, y, f, P = borrowed((G, y, f, P))  # the caller holds them (core._jit.borrowed)
    nl = f.tensions.shape[0]
    nb = P.body_i.shape[0]
    hit = -1
    if not fixed:
        return G.shape[0] - 1 if _guard_energy(G, t, hh, y, f, P) else -1
    # a steep elastic law (a hysteretic line reloading, a stiffening table) raises its
    # tension, and the forces and moments of the bodies, as a high power of the time
    # since it came taut: the fast test then waits longer (fast_steps)
    p_all = 1.0  # the taut lines' largest, for the body rows below
    for i in range(nl):
        p_i = 1.0  # a linear line (most): no call, which would pass P and f by value
        if P.line_f[i, LF_MODEL] != MAT_LINEAR:
            p_i = _power(i, f.lengths[i] - P.line_f[i, LF_L0], f, P)
        p_all = max(p_all, p_i)
        need = fast_steps(p_i)
        if _guard_one(G, i, t, hh, f.tensions[i], need) and hit < 0:
            hit = i
        # taut as the events see it (L > L0 + TAUT_STRETCH): at a located slack event the
        # line rests 1 nm short of that with K x 1 nm of tension, and counted taut there
        # the bounce ran on to the next step (a 0.75-step bounce measured 1.0 step)
        q_taut = f.tensions[i]
        if not f.lengths[i] - P.line_f[i, LF_L0] > TAUT_STRETCH:
            q_taut = 0.0
        # the line's own threshold, looked up only where a bounce over the floor ends
        limit = BOUNCE_STEPS
        ending = q_taut <= 0.0 and not np.isnan(G[i, GC_TAUT_T0])
        if ending and G[i, GC_TAUT_MAX] > G[i, GC_FLOOR]:
            limit = _bounce_limit(P, i, h_nom)
        if _guard_bounce(G, i, t, hh, q_taut, h_nom, limit) and hit < 0:
            hit = i
    need_all = fast_steps(p_all)
    for b in range(nb):
        sf = f.specific_force_N[b]
        acc = np.sqrt(sf[0] * sf[0] + sf[1] * sf[1] + sf[2] * sf[2])
        if _guard_one(G, nl + b, t, hh, acc, need_all) and hit < 0:
            hit = nl + b
        w = 0.0
        if P.body_i[b, BI_DOF] == 6:
            o = P.body_i[b, BI_OFFSET] + S_OMEGA
            w = np.sqrt(y[o] ** 2 + y[o + 1] ** 2 + y[o + 2] ** 2)
        if _guard_one(G, nl + nb + b, t, hh, w, need_all) and hit < 0:
            hit = nl + nb + b
    if _guard_energy(G, t, hh, y, f, P) and hit < 0:
        hit = G.shape[0] - 1
    return hit
