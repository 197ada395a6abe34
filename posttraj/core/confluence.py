"""Line tension law and the equilibrium-point solver (Raiszadeh, AAS 2003).

Tension law (every line)::

    x = L - L0                          stretch [m]
    T = T_el(x) + C L_dot r(x)   if x > 0   r(x) = min(1, x / onset)
    T_el = K x (linear; K = EA / L0 for an EA material), or a load-strain table
           T_load(x / L0) with optional hysteresis (see ``elastic_tension``)
    T = max(T, 0)                       tension-only, never negative
    T = 0                    if x <= 0

Damping sign.  The paper prints e_dot = (L_{t-1} - L_t)/(L0 dt) with the damping
force "opposite to the strain rate"; read literally, f_c = L0 C e_dot u points
the *wrong* way (tension falls while the line lengthens: anti-damping).  We
implement physical damping, tension rising while the line lengthens:
L_dot = (L_t - L_{t-1}) / (t - t_{t-1}).

Damping onset.  With C L_dot > 0 at the instant a line becomes taut, T would jump
from 0 to C L_dot.  A jump has no root for Newton to find, so the damping term
ramps in over the first ``onset`` metres of stretch (default 1e-5 m, reached in
~0.2 ms at the case-2 snatch speed), keeping T continuous and non-decreasing in L.

Equilibrium points.  For each massless confluence point p, solve

    F(p) = sum_i T_i(L_i(p)) u_i = 0,   u_i unit vector from p to the other end

by Newton's method with the analytic Jacobian
``dF/dp = -sum_i [T_i' u u^T + (T_i / L_i)(I - u u^T)]`` and a line search
that brackets the zero of the directional derivative d . F(p + alpha d).  Several equilibrium points joined by lines are solved
together (3 n_ep unknowns).

Line rate at an equilibrium point (``P.damping_rate``, docs/PHYSICS.md derives both).
``DAMP_BDF2`` (default, second order in dt): L_dot = u . (v_end - v_p), the known end's
velocity exact from the stage state and the point's velocity by a variable-step BDF2
difference of its position (backward Euler after a short or first interval).
``DAMP_BACKWARD_DIFFERENCE`` (the paper's scheme, first order): the line length's own
backward difference against the last accepted step, L_dot = (L - max(L_prev, L0)) /
(t - t_prev).  In both, a line that was slack starts from its free length: while all
lines are slack the point's position (and so its history) is a selection rule, not
motion (using it made the damping of a line that just came taut arbitrary, and stiff
enough to stall Newton).

All lines slack.  Every point of the intersection of the balls
|p - a_i| <= L0_i is then an equilibrium (F = 0) and p is not unique.  Rule: the
point stays where it was, relative to the first body: the warm start (the last
accepted solution, relative to body 0, extrapolated at its last rate of change)
is kept as long as it lies in that set (F = 0 there, zero iterations), and
otherwise Newton moves it only until the first point where F = 0.  It is a
massless point carried along with body 0 and pushed by lines that come taut:
well-defined (a pure function of the state and the memory), continuous in time,
and it leaves no spurious force on the bodies.  Status ``ALL_SLACK``.

Coordinates.  Everything is solved in coordinates local to an origin near the
attach points (the caller subtracts it): at a planet radius of 3.4e6 m float64
resolves only 5e-10 m, 3e-5 N of noise at K = 6e4 N/m.

References
----------
Raiszadeh, B., "Multibody Parachute Flight Simulations for Planetary Entry
Trajectories Using 'Equilibrium Points'", AAS 03-163, 2003, "Algorithm" section.
"""

from __future__ import annotations

import numpy as np

from posttraj.core._jit import borrowed, jit, jit_inline, shaped
from posttraj.core.params import (
    LF_C,
    LF_K,
    LF_L0,
    LF_LOSS,
    LF_MODEL,
    LF_NLOAD,
    LF_NODES,
    LF_NUNLOAD,
    MAT_LINEAR,
)

EP_CONVERGED = 0
EP_ALL_SLACK = 1
EP_MAX_ITER = 2
EP_SINGULAR = 3
EP_NONFINITE = 4
EP_STALLED = 5  # Newton steps below x_tol with |F| still above the tolerance

EP_STATUS_NAMES = (
    "CONVERGED",
    "ALL_SLACK",
    "MAX_ITER",
    "SINGULAR_JACOBIAN",
    "NONFINITE",
    "STALLED",
)

# damping-rate schemes of the lines that end at an equilibrium point (``P.damping_rate``),
# indices into ``model.spec.DAMPING_RATES``
DAMP_BDF2 = 0  # true kinematic rate, the point's velocity by BDF2 (second order, default)
DAMP_BACKWARD_DIFFERENCE = 1  # the paper's (L - L_prev) / (t - t_prev) (first order)


@jit
def _curve(x, lf, s0, n):
    """Piecewise-linear curve through the n nodes ``lf[s0:s0+n]`` (abscissae, increasing)
    and ``lf[s0+n:s0+2n]`` (values): (value, slope) at x, the end segments extended."""
    i = 0
    while i < n - 2 and x > lf[s0 + i + 1]:
        i += 1
    e0 = lf[s0 + i]
    t0 = lf[s0 + n + i]
    slope = (lf[s0 + n + i + 1] - t0) / (lf[s0 + i + 1] - e0)
    return t0 + slope * (x - e0), slope


@jit
def _curve_work(x, lf, s0, n):
    """Integral of :func:`_curve` from its first node to x (0 below the first node)."""
    acc = 0.0
    for i in range(n - 1):
        e0 = lf[s0 + i]
        if x <= e0:
            break
        e1 = lf[s0 + i + 1]
        if i == n - 2 or x < e1:
            e1 = x
        t0 = lf[s0 + n + i]
        slope = (lf[s0 + n + i + 1] - t0) / (lf[s0 + i + 1] - e0)
        acc += (e1 - e0) * (t0 + 0.5 * slope * (e1 - e0))
    return acc


@jit
def _unloading(strain, peak, lf):
    """Unloading/reloading branch below the peak strain: T = T_m s(strain / peak),
    T_m = T_load(peak).  Returns (T [N], dT/dstrain [N], int of T over [strain, peak] [N]).

    s is the normalised unloading table (its nodes scaled to end at (1, 1)), or, with a
    loss factor eta, s(u) = u^p with p = T_m peak / ((1 - eta) W(peak)) - 1, so that a
    load-unload cycle to ``peak`` returns (1 - eta) of the loading work W(peak).
    """
    n = int(lf[LF_NLOAD])
    t_m, _ = _curve(peak, lf, LF_NODES, n)
    if not (t_m > 0.0):
        return 0.0, 0.0, 0.0
    u = strain / peak
    m = int(lf[LF_NUNLOAD])
    if m > 0:
        u0 = LF_NODES + 2 * n
        e_top = lf[u0 + m - 1]
        t_top = lf[u0 + 2 * m - 1]
        v = u * e_top
        if v <= lf[u0]:  # below the curve's first node (its permanent set): no load
            val, sl = 0.0, 0.0
        else:
            val, sl = _curve(v, lf, u0, m)
        rest = (_curve_work(e_top, lf, u0, m) - _curve_work(v, lf, u0, m)) / (e_top * t_top)
        return t_m * val / t_top, t_m * sl * e_top / (t_top * peak), t_m * peak * rest
    w = _curve_work(peak, lf, LF_NODES, n)
    p = t_m * peak / ((1.0 - lf[LF_LOSS]) * w) - 1.0
    up = u**p
    return t_m * up, t_m * p * up / strain, t_m * peak * (1.0 - up * u) / (p + 1.0)


@jit
def elastic_tension(strain, lf, peak):
    """Elastic tension [N] of a table material at ``strain`` > 0, and dT/dstrain [N].

    ``lf`` is the line's ``line_f`` row; ``peak`` the largest strain reached before
    (hysteresis memory; below it the unloading branch applies, above it the loading
    table).  The loading table is linear between nodes, its last segment extended.
    """
    if (lf[LF_LOSS] > 0.0 or lf[LF_NUNLOAD] > 0.0) and strain < peak:
        T, dT, _ = _unloading(strain, peak, lf)
        return T, dT
    return _curve(strain, lf, LF_NODES, int(lf[LF_NLOAD]))


@jit
def line_energy(x, l0, k, lf, peak):
    """Work [J] done on a line's elastic law from its virgin, unstretched state to
    stretch ``x`` = L - L0 [m] with hysteresis memory ``peak`` (viscous damping excluded):
    the stored elastic energy plus, for a hysteretic material, what it has dissipated."""
    if lf[LF_MODEL] == MAT_LINEAR:
        return 0.5 * k * x * x if x > 0.0 else 0.0
    strain = max(x / l0, 0.0)
    n = int(lf[LF_NLOAD])
    if (lf[LF_LOSS] > 0.0 or lf[LF_NUNLOAD] > 0.0) and strain < peak:
        return l0 * (_curve_work(peak, lf, LF_NODES, n) - _unloading(strain, peak, lf)[2])
    return l0 * _curve_work(strain, lf, LF_NODES, n)


@jit
def is_hysteretic(lf):
    """True if the line of ``line_f`` row ``lf`` has a hysteresis memory."""
    return lf[LF_LOSS] > 0.0 or lf[LF_NUNLOAD] > 0.0


@jit
def line_peak(peaks, li, line_f):
    """Hysteresis memory of line ``li`` (its peak strain, ``peaks[li]``), or 0 for a
    line without hysteresis (which then never reads it)."""
    if is_hysteretic(line_f[li]):
        return peaks[li]
    return 0.0


@jit
def line_energy_rows(x, l0, k, lf, peak):
    """:func:`line_energy` [J] of one line at each row: stretch ``x`` (n,) [m], memory
    ``peak`` (n,) [-]."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = line_energy(x[i], l0, k, lf, peak[i])
    return out


@jit
def _ramp_damped(x, L_dot, c, onset, el, el_dL):
    """(T, dT_dL, dT_dLdot) of an elastic tension ``el`` [N] (slope ``el_dL`` [N/m]) at
    stretch x > 0 [m] plus the damping ``c L_dot`` ramped in over the onset stretch; 0 if
    the sum is not positive (a line pushes nothing)."""
    if x < onset:
        r = x / onset
        dr = 1.0 / onset
    else:
        r = 1.0
        dr = 0.0
    T = el + c * L_dot * r
    if T <= 0.0:
        return 0.0, 0.0, 0.0
    return T, el_dL + c * L_dot * dr, c * r


@jit_inline
def line_tension(x, L_dot, li, line_f, onset, peaks):
    """Tension T [N] of line ``li`` and its derivatives; returns (T, dT_dL, dT_dLdot).

    ``x = L - L0`` the stretch [m] (an equilibrium point's line forms it without
    cancellation, :func:`offset_stretch`), ``L_dot`` the rate [m/s]; L0, K, C and the
    material from row ``li`` of ``line_f``, the hysteresis memory (largest strain
    reached) ``peaks[li]``; see the module docstring.  The row is read by index: a
    linear line (most) makes no row view, whose reference counting was a tenth of an
    equilibrium-point evaluation.
    """
    line_f, peaks = borrowed((line_f, peaks))
    if x <= 0.0:
        return 0.0, 0.0, 0.0
    c = line_f[li, LF_C]
    if line_f[li, LF_MODEL] == MAT_LINEAR:
        k = line_f[li, LF_K]
        return _ramp_damped(x, L_dot, c, onset, k * x, k)
    l0 = line_f[li, LF_L0]
    el, el_de = elastic_tension(x / l0, line_f[li], line_peak(peaks, li, line_f))
    return _ramp_damped(x, L_dot, c, onset, el, el_de / l0)


@jit
def _is_converged(f_norm, f_tol):
    return f_norm <= f_tol


@jit
def force_tolerance(f_tol, f_rel, t_sum):
    """|F| tolerance [N]: ``f_rel`` of the sum of the line tensions ``t_sum`` [N] on the
    points, never below the absolute floor ``f_tol`` [N] (float64 resolves a sum of 1e5 N
    forces only to ~1e-11 N, so an absolute 1e-6 N cannot hold for every load)."""
    return max(f_tol, f_rel * t_sum)


@jit
def _is_stalled(step_norm, x_tol):
    return step_norm <= x_tol


@jit
def _solve_dense_inplace(a, b, x):
    """Solve a x = b by Gaussian elimination with partial pivoting, destroying a and b.

    Returns False (x undefined) if a pivot is below 1e-14 of the largest entry.
    """
    n = b.shape[0]
    scale = 0.0
    for i in range(n):
        for j in range(n):
            scale = max(scale, abs(a[i, j]))
    if not (scale > 0.0) or not np.isfinite(scale):
        return False
    for col in range(n):
        piv = col
        for r in range(col + 1, n):
            if abs(a[r, col]) > abs(a[piv, col]):
                piv = r
        if abs(a[piv, col]) <= 1e-14 * scale:
            return False
        if piv != col:
            for j in range(n):
                a[col, j], a[piv, j] = a[piv, j], a[col, j]
            b[col], b[piv] = b[piv], b[col]
        for r in range(col + 1, n):
            f = a[r, col] / a[col, col]
            if f != 0.0:
                for j in range(col, n):
                    a[r, j] -= f * a[col, j]
                b[r] -= f * b[col]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= a[i, j] * x[j]
        x[i] = s / a[i, i]
    return True


@jit_inline
def _solve3_inplace(a, b, x):
    """:func:`_solve_dense_inplace` for n = 3, unrolled on scalars: the same operations
    in the same order (so the same bits), without the general loops (a third of the cost
    of a one-point solve's Newton step went to them).  ``a`` and ``b`` are only read."""
    a, b, x = borrowed((a, b, x))
    r0 = (a[0, 0], a[0, 1], a[0, 2], b[0])
    r1 = (a[1, 0], a[1, 1], a[1, 2], b[1])
    r2 = (a[2, 0], a[2, 1], a[2, 2], b[2])
    scale = 0.0
    for v in (r0[0], r0[1], r0[2], r1[0], r1[1], r1[2], r2[0], r2[1], r2[2]):
        scale = max(scale, abs(v))
    if not (scale > 0.0) or not np.isfinite(scale):
        return False
    # column 0: pivot, swap, eliminate (rows as (a_r0, a_r1, a_r2, b_r))
    piv = 0
    if abs(r1[0]) > abs(r0[0]):
        piv = 1
    if abs(r2[0]) > abs((r0, r1)[piv][0]):
        piv = 2
    p = (r0, r1, r2)[piv]
    if abs(p[0]) <= 1e-14 * scale:
        return False
    if piv == 1:
        r0, r1 = r1, r0
    elif piv == 2:
        r0, r2 = r2, r0
    f = r1[0] / r0[0]
    if f != 0.0:
        r1 = (r1[0] - f * r0[0], r1[1] - f * r0[1], r1[2] - f * r0[2], r1[3] - f * r0[3])
    f = r2[0] / r0[0]
    if f != 0.0:
        r2 = (r2[0] - f * r0[0], r2[1] - f * r0[1], r2[2] - f * r0[2], r2[3] - f * r0[3])
    # column 1
    if abs(r2[1]) > abs(r1[1]):
        r1, r2 = r2, r1
    if abs(r1[1]) <= 1e-14 * scale:
        return False
    f = r2[1] / r1[1]
    if f != 0.0:
        r2 = (r2[0], r2[1] - f * r1[1], r2[2] - f * r1[2], r2[3] - f * r1[3])
    # column 2
    if abs(r2[2]) <= 1e-14 * scale:
        return False
    x2 = r2[3] / r2[2]
    x1 = (r1[3] - r1[2] * x2) / r1[1]
    x0 = ((r0[3] - r0[1] * x1) - r0[2] * x2) / r0[0]
    x[0], x[1], x[2] = x0, x1, x2
    return True


@jit
def _add_block(J, bi, bj, sign, k00, k01, k02, k11, k12, k22):
    """J[3bi:3bi+3, 3bj:3bj+3] += sign * k for a symmetric 3x3 k."""
    r, c = 3 * bi, 3 * bj
    J[r, c] += sign * k00
    J[r, c + 1] += sign * k01
    J[r, c + 2] += sign * k02
    J[r + 1, c] += sign * k01
    J[r + 1, c + 1] += sign * k11
    J[r + 1, c + 2] += sign * k12
    J[r + 2, c] += sign * k02
    J[r + 2, c + 1] += sign * k12
    J[r + 2, c + 2] += sign * k22


@jit
def offset_stretch(e0, e1, e2, g0, g1, g2, L):
    """``(|e + g| - |e|, |e|)`` [m] for a line of vector e + g and length ``L = |e + g|``
    [m], the first formed without cancellation as ``(2 e.g + g.g) / (L + |e|)``."""
    le = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    eg = 2.0 * (e0 * g0 + e1 * g1 + e2 * g2) + (g0 * g0 + g1 * g1 + g2 * g2)
    s = L + le
    return (eg / s if s > 0.0 else 0.0), le


@jit
def ep_forces(x_ep, pts, P, len_prev, inv_dt, want_jac):
    """Allocating wrapper of :func:`ep_forces_into`: returns (F, J, n_taut)."""
    n = 3 * P.n_ep
    F = np.empty(n)
    J = np.empty((n, n))
    n_taut, _, _ = ep_forces_into(
        np.zeros_like(x_ep),
        x_ep,
        pts,
        P.line_topo,
        P.line_f,
        P.damping_onset,
        len_prev,
        inv_dt,
        1,
        1 if want_jac else 0,
        F,
        J,
        np.zeros(P.line_f.shape[0]),
    )
    return F, J, n_taut


@jit
def ep_forces_into(
    d_ep, base, pts, line_topo, line_f, onset, len_prev, inv_dt, clip, want_jac, F, J, peaks
):
    """Net line force on every equilibrium point, and its Jacobian.

    Line rate ``L_dot = inv_dt (L - L_ref)``: with ``clip`` the paper's backward
    difference, ``L_ref = max(len_prev, L0)``; without, the kinematic rate, for which
    ``len_prev`` holds ``|e0| - L_ref`` (:func:`posttraj.core.rhs.kinematic_ref_stretch`).
    T depends on L only, so F is minus the gradient of a convex energy either way.

    The points are ``base + d_ep`` and the unknown is the offset ``d_ep``: with
    e0 = the line's vector between the base points (a known end's base is itself) and
    g = the offsets' difference, ``L - L_ref = (|e0 + g| - |e0|) + (|e0| - L_ref)``, the
    first part formed as ``(2 e0.g + g.g) / (|e0 + g| + |e0|)`` (:func:`offset_stretch`).
    The rate then resolves the offset to its own float64 precision, and so does the
    stretch ``x = (|e0 + g| - |e0|) + (|e0| - L0)`` (in a damping ramp, T / x ~ 1e9 N/m).  Subtracting two
    10 m lengths instead resolves L - L_ref only to ~2e-15 m, and after a 2e-9 s sliver
    step (inv_dt ~ 5e8 1/s, a damping stiffness C inv_dt ~ 1e11 N/m) that is ~2e-4 N of
    force noise that Newton cannot get below (issue 10).

    Parameters
    ----------
    d_ep : ndarray, shape (n_ep, 3)
        Trial offsets of the equilibrium points from ``base`` [m].
    base : ndarray, shape (n_ep, 3)
        Base positions of the equilibrium points, local frame [m] (the kinematic rate's
        p_hat, or the warm start).
    line_topo, line_f : ndarray, shape (n_lines, 5) int and (n_lines, 3)
        Per line: endpoint ids, equilibrium slots (-1: known point), active flag;
        L0 [m], K [N/m], C [N s/m] (see ``core.params``).
    onset : float
        Damping onset stretch [m].
    pts : ndarray, shape (n_points, 3)
        Known endpoint positions, local frame [m] (rows of equilibrium points ignored).
    len_prev : ndarray, shape (n_lines,)
        Line lengths at the last accepted step [m] (``clip``: backward difference), or
        the kinematic rate's base stretches ``|e0| - L_ref`` [m].
    inv_dt : float
        1 / (t - t_prev) [1/s] (backward difference), or the kinematic rate's c0 [1/s].
    clip : int
        1: backward difference (from L0 if the line was slack); 0: kinematic.
    want_jac : int
        1: F and the Jacobian; 0: F only.
    peaks : ndarray, shape (n_lines,)
        The lines' peak strains (hysteresis memory, ``core.rhs.Memory.peaks``) [-].

    Returns
    -------
    n_taut : int, lines with tension;  t_sum : float, the sum of their tensions [N];
    s_max : float, the largest line stiffness |d(T u)/dp| [N/m]; and, written into the buffers,
    F : (3 n_ep,) net line force on each point [N], J : (3 n_ep, 3 n_ep) dF/dx [N/m].
    """
    # the caller holds every array for the whole call (core._jit.borrowed)
    d_ep, base, pts, line_topo, line_f = borrowed((d_ep, base, pts, line_topo, line_f))
    len_prev, F, J, peaks = borrowed((len_prev, F, J, peaks))
    for i in range(F.shape[0]):
        F[i] = 0.0
        if want_jac:
            for j in range(F.shape[0]):
                J[i, j] = 0.0
    n_taut = 0
    t_sum = 0.0
    s_max = 0.0
    for li in range(line_topo.shape[0]):
        if line_topo[li, 4] == 0:
            continue
        ia = line_topo[li, 0]
        ib = line_topo[li, 1]
        ja = line_topo[li, 2]
        jb = line_topo[li, 3]
        if ja < 0 and jb < 0:
            continue
        e0 = 0.0
        e1 = 0.0
        e2 = 0.0
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        if ja >= 0:
            e0, e1, e2 = -base[ja, 0], -base[ja, 1], -base[ja, 2]
            g0, g1, g2 = -d_ep[ja, 0], -d_ep[ja, 1], -d_ep[ja, 2]
        else:
            e0, e1, e2 = -pts[ia, 0], -pts[ia, 1], -pts[ia, 2]
        if jb >= 0:
            e0, e1, e2 = e0 + base[jb, 0], e1 + base[jb, 1], e2 + base[jb, 2]
            g0, g1, g2 = g0 + d_ep[jb, 0], g1 + d_ep[jb, 1], g2 + d_ep[jb, 2]
        else:
            e0, e1, e2 = e0 + pts[ib, 0], e1 + pts[ib, 1], e2 + pts[ib, 2]
        d0 = e0 + g0
        d1 = e1 + g1
        d2 = e2 + g2
        L = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if L < 1e-12:
            L = 1e-12
        u0, u1, u2 = d0 / L, d1 / L, d2 / L
        l0 = line_f[li, 0]
        # backward difference from L0 if slack (clip), or the kinematic rate
        dl, le = offset_stretch(e0, e1, e2, g0, g1, g2, L)
        kappa = le - max(len_prev[li], l0) if clip else len_prev[li]
        L_dot = (dl + kappa) * inv_dt
        T, dT_dL, dT_dLdot = line_tension(dl + (le - l0), L_dot, li, line_f, onset, peaks)
        if T <= 0.0:
            continue  # slack: no force, no stiffness
        n_taut += 1
        t_sum += T
        slope = dT_dL + dT_dLdot * inv_dt  # dT/dL with L_dot = inv_dt (L - ref)
        geo = T / L
        s_max = max(s_max, slope, geo)
        fx, fy, fz = T * u0, T * u1, T * u2
        if ja >= 0:
            F[3 * ja] += fx
            F[3 * ja + 1] += fy
            F[3 * ja + 2] += fz
        if jb >= 0:
            F[3 * jb] -= fx
            F[3 * jb + 1] -= fy
            F[3 * jb + 2] -= fz
        if want_jac:
            # k_l = slope u u^T + (T/L)(I - u u^T); force on a is +T u, on b -T u,
            # d(T u)/d(pb) = +k_l, d(T u)/d(pa) = -k_l
            c = slope - geo
            k00, k11, k22 = c * u0 * u0 + geo, c * u1 * u1 + geo, c * u2 * u2 + geo
            k01, k02, k12 = c * u0 * u1, c * u0 * u2, c * u1 * u2
            if ja >= 0:
                _add_block(J, ja, ja, -1.0, k00, k01, k02, k11, k12, k22)
                if jb >= 0:
                    _add_block(J, ja, jb, 1.0, k00, k01, k02, k11, k12, k22)
            if jb >= 0:
                _add_block(J, jb, jb, -1.0, k00, k01, k02, k11, k12, k22)
                if ja >= 0:
                    _add_block(J, jb, ja, 1.0, k00, k01, k02, k11, k12, k22)
    return n_taut, t_sum, s_max


@jit
def _norm(v):
    """|v| of a 1-d array, summed in order as np.sum(v * v) (same bits), without its
    temporary: an allocation per call was a tenth of an equilibrium-point solve."""
    acc = 0.0
    for i in range(v.shape[0]):
        acc += v[i] * v[i]
    return np.sqrt(acc)


@jit
def ep_work_size(n_ep):
    """Length of the float64 buffer :func:`solve_ep_into` works in."""
    n = 3 * n_ep
    return 6 * n + 3 * n * n


@jit_inline
def solve_ep_params(pts, base, guess, P, len_prev, inv_dt, clip, peaks, work):
    """:func:`solve_ep_into` with the lines, the solver settings and the damping onset of
    the parameters ``P`` (``RHSParams``); the other arguments as there."""
    return solve_ep_into(
        pts,
        base,
        guess,
        P.line_topo,
        P.line_f,
        P.n_ep,
        P.damping_onset,
        P.ep_f_tol,
        P.ep_f_rel,
        P.ep_x_tol,
        P.ep_max_iter,
        len_prev,
        inv_dt,
        clip,
        peaks,
        work,
    )


@jit
def solve_equilibrium_points(pts, guess, P, len_prev, inv_dt):
    """Newton solve for all equilibrium points at once, the paper's backward-difference
    rate and no hysteresis memory (see :func:`solve_ep_into`); returns the points themselves
    (n_ep, 3) [m], not their offsets, and the rest as there."""
    d, it, res, status = solve_ep_params(
        pts,
        guess,
        guess,
        P,
        len_prev,
        inv_dt,
        1,
        np.zeros(P.line_f.shape[0]),
        np.empty(ep_work_size(P.n_ep)),
    )
    return guess + d, it, res, status


@jit
def solve_ep_into(
    pts,
    base,
    guess,
    line_topo,
    line_f,
    n_ep,
    onset,
    f_tol,
    f_rel,
    x_tol,
    max_iter,
    len_prev,
    inv_dt,
    clip,
    peaks,
    work,
):
    """Newton solve for all equilibrium points at once.

    Parameters
    ----------
    pts : ndarray, shape (n_points, 3)
        Known endpoint positions, local frame [m].
    base : ndarray, shape (n_ep, 3)
        Base positions [m], local frame: the unknowns are the points' offsets from them
        (see :func:`ep_forces_into`; the kinematic rate's p_hat, or the warm start).
    guess : ndarray, shape (n_ep, 3)
        Warm start, local frame [m] (the last accepted solution).
    f_tol, f_rel : converged when |F| <= max(f_tol, f_rel * sum of tensions) [N]
        (:func:`force_tolerance`); Newton steps shorter than ``x_tol`` [m] with |F| above
        both that and the residual explained by the float64 resolution of the point's
        coordinates end the solve as ``EP_STALLED`` (a failure).
    len_prev, inv_dt, clip, peaks : the line rate and hysteresis, see :func:`ep_forces_into`.
    work : ndarray, shape (ep_work_size(n_ep),)
        The buffer the solve works in; the returned offsets are a view of its start.

    Returns
    -------
    d : ndarray (n_ep, 3) the solution's offsets from ``base`` [m] (a view of ``work``;
        the points are ``base + d``);
        iterations : int; residual : float
        |sum of real line forces| [N]; status : int (EP_* code).  Never raises.
    """
    n = 3 * n_ep
    # views of work (no allocation, no reshape: core._jit.shaped); the caller holds the
    # arguments for the whole call, and x (returned) holds work: the rest only borrow
    # them (core._jit.borrowed)
    pts, base, guess, line_topo, line_f = borrowed((pts, base, guess, line_topo, line_f))
    len_prev, peaks = borrowed((len_prev, peaks))
    x = shaped(work, 0, (n_ep, 3))
    scratch = borrowed(work)
    x_try = shaped(scratch, n, (n_ep, 3))
    F = scratch[2 * n : 3 * n]
    F_t = scratch[3 * n : 4 * n]
    b = scratch[4 * n : 5 * n]
    dx_flat = scratch[5 * n : 6 * n]
    J = shaped(scratch, 6 * n, (n, n))
    J_t = shaped(scratch, 6 * n + n * n, (n, n))
    H = shaped(scratch, 6 * n + 2 * n * n, (n, n))
    for j in range(n_ep):
        for a in range(3):
            x[j, a] = guess[j, a] - base[j, a]
    n_taut, t_sum, s_max = ep_forces_into(
        x, base, pts, line_topo, line_f, onset, len_prev, inv_dt, clip, 1, F, J, peaks
    )
    f_norm = _norm(F)
    if not np.isfinite(f_norm):
        return x, 0, f_norm, EP_NONFINITE
    s_max_t = s_max
    for it in range(max_iter + 1):
        if _is_converged(f_norm, force_tolerance(f_tol, f_rel, t_sum)):
            status = EP_CONVERGED if n_taut > 0 else EP_ALL_SLACK
            return x, it, f_norm, status
        if it == max_iter:
            break
        # Newton step on H dx = F with H = -J (positive semi-definite), tiny
        # Levenberg term so that fewer than three line directions stay solvable
        dmax = 0.0
        for i in range(n):
            for j in range(n):
                H[i, j] = -J[i, j]
            dmax = max(dmax, H[i, i])
        for i in range(n):
            H[i, i] += 1e-12 * dmax
            b[i] = F[i]
        ok = _solve3_inplace(H, b, dx_flat) if n == 3 else _solve_dense_inplace(H, b, dx_flat)
        if not ok:
            return x, it, f_norm, EP_SINGULAR
        step = _norm(dx_flat)
        # Line search.  F = -grad(Phi) for the convex line energy Phi, so along
        # the Newton direction d the slope h(alpha) = d . F(x + alpha d) falls
        # monotonically; accept alpha where |h| <= 0.1 h(0) (a strong Wolfe point).
        # Bracketing keeps it robust where the curvature jumps by orders of
        # magnitude (slack <-> taut, damping onset), unlike halving on |F|.
        h0 = 0.0
        for i in range(n):
            h0 += dx_flat[i] * F[i]
        alpha = 1.0
        lo, h_lo, hi, h_hi = 0.0, h0, -1.0, 0.0
        retained = 0
        n_taut_t = 0
        t_sum_t = 0.0
        s_max_t = 0.0
        for _ls in range(64):
            for j in range(n_ep):
                for a in range(3):
                    x_try[j, a] = x[j, a] + alpha * dx_flat[3 * j + a]
            # trial points need F only; the Jacobian is assembled once one is accepted
            n_taut_t, t_sum_t, s_max_t = ep_forces_into(
                x_try,
                base,
                pts,
                line_topo,
                line_f,
                onset,
                len_prev,
                inv_dt,
                clip,
                0,
                F_t,
                J_t,
                peaks,
            )
            h = 0.0
            for i in range(n):
                h += dx_flat[i] * F_t[i]
            if not np.isfinite(h):
                h = -np.inf
            if abs(h) <= 0.1 * h0 or not (h0 > 0.0):
                break
            if h > 0.0:  # still descending: minimum lies beyond alpha
                lo, h_lo = alpha, h
                if retained == 1:
                    h_hi *= 0.5
                retained = 1
            else:
                hi, h_hi = alpha, h
                if retained == -1:
                    h_lo *= 0.5
                retained = -1
            if hi < 0.0:
                alpha = 2.0 * alpha  # expand until bracketed
                if alpha > 1e6:
                    break
            else:
                a_new = (
                    lo + h_lo * (hi - lo) / (h_lo - h_hi) if np.isfinite(h_hi) else 0.5 * (lo + hi)
                )
                if not (lo < a_new < hi):
                    a_new = 0.5 * (lo + hi)
                if hi - lo <= 1e-15 * hi:
                    break
                alpha = a_new
        f_try = _norm(F_t)
        if not np.isfinite(f_try):
            return x, it + 1, f_try, EP_NONFINITE
        for j in range(n_ep):
            for a in range(3):
                x[j, a] = x_try[j, a]
        for i in range(n):
            F[i] = F_t[i]
        n_taut = n_taut_t
        t_sum = t_sum_t
        f_norm = f_try
        tol = force_tolerance(f_tol, f_rel, t_sum)
        if _is_stalled(alpha * step, x_tol):
            # steps below x_tol: converged if |F| is what the float64 resolution of the
            # point's coordinates explains (stiffness x 64 ulp), else a failure
            if not _is_converged(f_norm, _resolution_tol(tol, s_max_t, base, x, n_ep)):
                return x, it + 1, f_norm, EP_STALLED
            status = EP_CONVERGED if n_taut > 0 else EP_ALL_SLACK
            return x, it + 1, f_norm, status
        if not _is_converged(f_norm, tol):
            ep_forces_into(
                x, base, pts, line_topo, line_f, onset, len_prev, inv_dt, clip, 1, F, J, peaks
            )
    # out of iterations with |F| below what the float64 resolution explains: converged as
    # far as the coordinates can say (near-collinear lines give Newton a near-singular
    # lateral direction, so its steps need not shrink below x_tol while a 1e9 N/m line's
    # force hops by ulps at its free length)
    if _is_converged(
        f_norm, _resolution_tol(force_tolerance(f_tol, f_rel, t_sum), s_max_t, base, x, n_ep)
    ):
        return x, max_iter, f_norm, EP_CONVERGED if n_taut > 0 else EP_ALL_SLACK
    return x, max_iter, f_norm, EP_MAX_ITER


@jit
def _resolution_tol(tol, stiffness, base, x, n_ep):
    """The force tolerance [N] raised to what the float64 resolution of the points'
    coordinates explains: 64 ulp of the largest coordinate times the stiffest line's
    dT/dL ``stiffness`` [N/m]."""
    x_max = 1.0
    for j in range(n_ep):
        for a in range(3):
            x_max = max(x_max, abs(base[j, a] + x[j, a]))
    return max(tol, stiffness * 64.0 * 2.220446049250313e-16 * x_max)
