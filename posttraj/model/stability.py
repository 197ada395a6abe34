"""Estimates of a model's numerical resolution by its fixed RK4 steps: the stiffest line
modes of each phase against RK4's stability region, initial rates a step cannot follow,
coarse-but-stable steps (warnings), and initial states that load a line far beyond the
system's weight: (value path, message) pairs or warnings, never raises (the value
checks are ``model.checks``)."""

from __future__ import annotations

import math

import numpy as np


def _finite(x) -> bool:
    return isinstance(x, float | int) and math.isfinite(x)


# ---- integrator stability (issue 10, item 3) ----------------------------------------------
# Largest |z| scanned along a ray of the complex plane for RK4's stability boundary (its
# region reaches 2.785 on the negative real axis and 2 sqrt(2) on the imaginary axis).
_RK4_SCAN = 4.0


def _rk4_amplification(z):
    return abs(1 + z + z * z / 2 + z**3 / 6 + z**4 / 24)


def rk4_stable_step(lam: complex) -> float:
    """Largest h [s] with |R(h lam)| <= 1 for every step up to h, R RK4's stability
    polynomial 1 + z + z^2/2 + z^3/6 + z^4/24 (inf for lam = 0)."""
    mag = abs(lam)
    if mag == 0.0:
        return math.inf
    d = lam / mag
    grid = np.linspace(0.0, _RK4_SCAN, 4001)[1:]
    amp = np.abs(1 + (z := grid * d) + z * z / 2 + z**3 / 6 + z**4 / 24)
    bad = np.nonzero(amp > 1.0 + 1e-12)[0]
    if len(bad) == 0:
        return _RK4_SCAN / mag
    lo = grid[bad[0] - 1] if bad[0] > 0 else 0.0
    hi = grid[bad[0]]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _rk4_amplification(mid * d) > 1.0 + 1e-12:
            hi = mid
        else:
            lo = mid
    return lo / mag


def _mode_eigenvalue(m: float, c: float, k: float) -> complex:
    """The eigenvalue of m s^2 + c s + k = 0 of largest magnitude [1/s]."""
    import cmath

    try:
        disc = complex(c * c - 4.0 * m * k)
        root = cmath.sqrt(disc)
        roots = ((-c + root) / (2 * m), (-c - root) / (2 * m))
    except (OverflowError, ZeroDivisionError, ValueError):
        return complex(math.inf)  # beyond float range: stiffer than any step can follow
    return max(roots, key=abs)


def _effective_mass(body, attach: str) -> float:
    """Smallest effective mass [kg] of ``body`` at attach point ``attach`` over all line
    directions u: 1 / m_eff = 1 / m + (r x u)^T I^-1 (r x u) (3DOF: m)."""
    if body.dof != 6:
        return body.mass
    r = np.array(dict(body.attach)[attach], dtype=float)
    skew = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    inv_i = np.linalg.inv(np.array(body.inertia, dtype=float).reshape(3, 3))
    with np.errstate(all="ignore"):  # absurd offsets or inertias: other checks name them
        mat = skew.T @ inv_i @ skew
        try:
            lam = float(np.linalg.eigvalsh(mat).max()) if np.isfinite(mat).all() else math.inf
        except np.linalg.LinAlgError:
            lam = math.inf
    if not math.isfinite(lam):
        return 0.0  # no finite effective mass: the mode is skipped (see add)
    return 1.0 / (1.0 / body.mass + max(lam, 0.0))


def _loading_curve(mat) -> tuple[np.ndarray, np.ndarray]:
    """A material's loading curve as nodes (strain [-], load [N]); EA as (0, 0), (1, EA)."""
    if mat.ea is not None:
        return np.array([0.0, 1.0]), np.array([0.0, float(mat.ea)])
    return np.asarray(mat.strain, dtype=float), np.asarray(mat.load, dtype=float)


def line_stiffness_bounds(ln) -> tuple[float, float]:
    """(least, largest) dT/dL [N/m] that line ``ln``'s elastic law can present while taut:
    K for a linear line; for a material the loading table's flattest and steepest segment
    over L0 (EA / L0 for EA), the largest also over the unloading branch of a hysteretic
    one: with a loss factor the engine's power law's slope at its peak strain e_m
    (``core.confluence._unloading``, T_m p / e_m), taken with e_m at the table's nodes,
    midpoints and on its extension, where it tends to K (1 + eta) / (1 - eta) for a linear
    material; with an unloading curve its steepest normalised slope times the loading
    curve's (T_m / e_m, a secant from the origin, is at most the steepest segment)."""
    mat = ln.material
    if mat is None:
        return float(ln.k), float(ln.k)
    l0 = float(ln.l0)
    strain, load = _loading_curve(mat)
    slopes = np.diff(load) / np.diff(strain)
    least, most = float(slopes.min()), float(slopes.max())
    if len(mat.unload_strain) > 0:
        us = np.asarray(mat.unload_strain, dtype=float)
        ul = np.asarray(mat.unload_load, dtype=float)
        most *= float(np.max(np.diff(ul) / np.diff(us))) * us[-1] / ul[-1]
    elif mat.loss_factor > 0.0:
        from posttraj.core.confluence import _unloading  # the engine's law (numba: imported late)
        from posttraj.model.system import line_rows

        row = line_rows([ln])[0]
        mids = 0.5 * (strain[1:] + strain[:-1])
        for e_m in np.concatenate([strain[1:], mids, strain[-1] * np.array([2.0, 10.0, 1e3])]):
            most = max(most, float(_unloading(e_m, e_m, row)[1]))
    return least / l0, most / l0


def line_loading_tension(ln, stretch: float) -> float:
    """Elastic tension [N] of line ``ln`` at ``stretch`` = L - L0 [m] on its loading curve
    (virgin line, no damping): K x, or the material's table (last segment extended), as
    the engine's ``core.confluence.elastic_tension`` gives it."""
    if stretch <= 0.0:
        return 0.0
    from posttraj.core.confluence import elastic_tension  # numba: imported late
    from posttraj.core.params import LF_K, LF_MODEL, MAT_LINEAR
    from posttraj.model.system import line_rows

    row = line_rows([ln])[0]
    if row[LF_MODEL] == MAT_LINEAR:
        return float(row[LF_K]) * stretch
    return float(elastic_tension(stretch / float(ln.l0), row, 0.0)[0])


def stiffest_modes(system, released=frozenset(), conf_models=None):
    """Line modes of ``system`` (a phase's model): a list of (what, omega [rad/s], damping
    ratio, eigenvalue [1/s]).  Each line between bodies or point-mass confluences is a
    spring-damper between the effective masses of its ends (smallest over directions, with
    the attach lever arms); the lines into a group of equilibrium points are a network
    between their far ends, whose modes :func:`_network_modes` finds; each point-mass
    confluence oscillates on the sum of its lines' stiffness."""
    conf_models = dict(conf_models or {})
    bodies = {b.name: b for b in system.bodies}
    confs = {c.name: c for c in system.confluences}

    def model(name):
        return conf_models.get(name, confs[name].model)

    def mass_of(end):
        if end in confs:
            return None if model(end) == "equilibrium" else confs[end].mass
        body, _, att = end.partition(".")
        return _effective_mass(bodies[body], att)

    # each line's stiffest elastic slope (a material's steepest segment, unloading too)
    stiff = {ln.name: line_stiffness_bounds(ln)[1] for ln in system.lines}
    lines = [ln for ln in system.lines if ln.name not in released and stiff[ln.name] > 0]
    out = []

    def add(what, m, c, k):
        if not (m > 0 and k > 0):
            return
        lam = _mode_eigenvalue(m, c, k)
        out.append((what, math.sqrt(k / m), c / (2 * math.sqrt(k * m)), lam))

    for ln in lines:
        ma, mb = mass_of(ln.end_a), mass_of(ln.end_b)
        if ma is not None and mb is not None:
            add(
                f"line '{ln.name}' between {ln.end_a} ({ma:.4g} kg) and {ln.end_b} ({mb:.4g} kg)",
                1.0 / (1.0 / ma + 1.0 / mb),
                ln.c,
                stiff[ln.name],
            )

    # groups of equilibrium points joined by lines (a point alone is its own group)
    component = {n: {n} for n in confs if model(n) == "equilibrium"}
    for ln in lines:
        a, b = ln.end_a, ln.end_b
        if a in component and b in component and component[a] is not component[b]:
            merged = component[a] | component[b]
            for n in merged:
                component[n] = merged
    for name, conf in confs.items():
        if model(name) == "point_mass":
            at = [ln for ln in lines if name in (ln.end_a, ln.end_b)]
            add(
                f"point-mass confluence '{name}' ({conf.mass:.4g} kg on {len(at)} lines)",
                conf.mass,
                sum(ln.c for ln in at),
                sum(stiff[ln.name] for ln in at),
            )
    groups = {frozenset(g) for g in component.values()}
    for group in sorted(groups, key=lambda g: sorted(g)):
        for what, omega, zeta in _network_modes(sorted(group), lines, stiff, mass_of, bodies):
            out.append((what, omega, zeta, _mode_eigenvalue(1.0, 2.0 * zeta * omega, omega**2)))
    return out


def _network_modes(points, lines, stiff, mass_of, bodies):
    """Modes of the lines into a group of equilibrium points: a list of (what, omega
    [rad/s], damping ratio), one per mode that moves a line.

    The points are massless: the lines' network between its far ends (bodies' attach
    points, point-mass confluences) is reduced onto them, stiffness and damping each a
    Laplacian's Schur complement (the points' balance solved), K_r and C_r (n, n) for n far
    ends.  The ends are masses m_j on the lines' axis: a point-mass confluence its mass, an
    attach point its body's smallest effective mass there (:func:`_effective_mass`) divided
    by the number p of the body's attach points among the ends.  The ends of one rigid body
    move together: its mobility at them is a Gram matrix G, and G <= p diag(G)
    (Cauchy-Schwarz), so the divided masses bound the body's modes from above.  The modes
    are the generalized eigenpairs K_r phi = omega^2 M phi; each one's damping ratio is
    phi^T C_r phi / (2 omega) (phi M-normalised), and it is named after the line that
    stores the most of its strain energy.  For one point and two far ends this is the series
    formula k1 k2 / (k1 + k2) against the ends' reduced mass, exactly."""
    group = set(points)
    touching = [ln for ln in lines if ln.end_a in group or ln.end_b in group]
    ends = sorted({e for ln in touching for e in (ln.end_a, ln.end_b) if e not in group})
    if len(ends) < 2:
        return []
    masses = [mass_of(e) for e in ends]
    if any(m is None for m in masses):
        return []
    per_body: dict[str, int] = {}
    for e in ends:
        if e.partition(".")[0] in bodies and "." in e:
            per_body[e.partition(".")[0]] = per_body.get(e.partition(".")[0], 0) + 1
    m = np.array(
        [
            mj / per_body.get(e.partition(".")[0], 1) if "." in e else mj
            for e, mj in zip(ends, masses, strict=True)
        ],
        dtype=float,
    )
    if not np.all(m > 0) or not np.all(np.isfinite(m)):
        return []
    nodes = list(points) + ends  # points first
    idx = {n: i for i, n in enumerate(nodes)}
    n_p = len(points)

    def laplacian(weight):
        lap = np.zeros((len(nodes), len(nodes)))
        for ln in touching:
            i, j, w = idx[ln.end_a], idx[ln.end_b], float(weight(ln))
            if i != j:
                lap[i, i] += w
                lap[j, j] += w
                lap[i, j] -= w
                lap[j, i] -= w
        return lap

    def reduced(lap):
        # lap_pp is singular only for a point whose every line is weightless; its pseudo
        # -inverse then leaves the point where the other lines put it
        gain = np.linalg.pinv(lap[:n_p, :n_p]) @ lap[:n_p, n_p:]  # points = -gain @ ends
        return lap[n_p:, n_p:] - lap[n_p:, :n_p] @ gain, gain

    k_r, gain = reduced(laplacian(lambda ln: stiff[ln.name]))
    c_r, _ = reduced(laplacian(lambda ln: ln.c))
    s = 1.0 / np.sqrt(m)
    w2, vec = np.linalg.eigh(0.5 * (k_r + k_r.T) * s[:, None] * s[None, :])
    scale = max(float(np.max(np.abs(w2))), 0.0)
    out = []
    for j in range(len(ends)):
        if not w2[j] > 1e-9 * scale:
            continue  # a rigid motion of the ends (the lines do not stretch)
        omega = math.sqrt(float(w2[j]))
        phi = vec[:, j] * s  # M-normalised
        zeta = max(float(phi @ c_r @ phi), 0.0) / (2.0 * omega)
        x = np.concatenate([-gain @ phi, phi])  # the points' and the ends' motion
        energy = {
            ln.name: stiff[ln.name] * (x[idx[ln.end_a]] - x[idx[ln.end_b]]) ** 2 for ln in touching
        }
        line = max(energy, key=lambda k: energy[k])
        where = (
            f"equilibrium point '{points[0]}'"
            if n_p == 1
            else "equilibrium points " + ", ".join(f"'{p}'" for p in points)
        )
        out.append(
            (
                f"line '{line}' through {where} (the stiffest mode of the lines' network "
                f"there, its far ends as masses of {float(m.min()):.4g} kg and up)",
                omega,
                zeta,
            )
        )
    return out


def phase_line_modes(run):
    """Each phase with fixed RK4 steps and its line modes, walking the phases' ``set``s,
    releases and confluence-model switches: yields (phase, dt [s], modes), ``modes`` as
    :func:`stiffest_modes` gives them for the model flying that phase (empty for degenerate
    masses or lines: the value checks report those).  DP54 phases adapt their step and are
    skipped."""
    from posttraj.model import paths

    current = run
    released: set[str] = set()
    conf_models: dict[str, str] = {}
    dt, integrator = run.dt, run.integrator
    conf_names = {c.name for c in run.system.confluences}
    for ph in run.phases:
        sets = []
        for path, value in ph.set:
            name, _, key = path.partition(".")
            if name in conf_names and key == "model":
                conf_models[name] = str(value)
            else:
                sets.append((path, value))
        if sets:
            try:
                current = paths.set_values(current, sets)
            except (KeyError, ValueError, TypeError):
                pass  # reported by the path checks
        released |= set(ph.release)
        dt = ph.dt or dt
        integrator = ph.integrator or integrator
        if integrator != "rk4" or not (isinstance(dt, float | int) and dt > 0):
            continue
        with np.errstate(all="ignore"):  # overflow in absurd inputs is refused elsewhere
            try:
                modes = stiffest_modes(current.system, frozenset(released), conf_models)
            except (ArithmeticError, ValueError, np.linalg.LinAlgError):
                modes = []
        yield ph, dt, modes


def stability_problems(run) -> list[tuple[str, str]]:
    """Phases whose fixed RK4 step lies outside the stability region of their stiffest
    line mode (:func:`phase_line_modes`), with the largest stable dt, and initial rates
    a step cannot follow (:func:`_initial_rate_problems`)."""
    out = _initial_rate_problems(run)
    for ph, dt, modes in phase_line_modes(run):
        if not modes:
            continue
        worst = min(modes, key=lambda m: rk4_stable_step(m[3]))
        h_max = rk4_stable_step(worst[3])
        if dt > h_max:
            path = f"phase.{ph.name}.dt" if ph.dt else "run.dt"
            out.append(
                (
                    path,
                    f"phase '{ph.name}': dt = {dt:g} s is outside RK4's stability region for "
                    f"{worst[0]}: omega = {worst[1]:.4g} rad/s, damping ratio {worst[2]:.3g}; "
                    f"the largest stable dt is {h_max:.3g} s (RK4: |omega dt| <= 2.83 "
                    "undamped)",
                )
            )
    return out


#: a fixed RK4 step may turn a body by at most 1 rad (|omega| dt <= 1, six steps a turn):
#: RK4's attitude lags the spin by 5e-4 of it there (q_dot = Omega q / 2: the phase of
#: R(i |omega| dt / 2)), by 0.6 % at 2 rad, 1.4 % at 3 rad, and from |omega| dt = 4 sqrt(2)
#: (its stability edge) the attitude is noise
MAX_TURN_PER_STEP = 1.0


def _rk4_steps(run):
    """(index, phase, dt) of each phase integrated with fixed RK4 steps (the phase's
    integrator and dt, or the ones it inherits: a phase leaving them out keeps the
    previous phase's, as the executive does)."""
    integrator, dt = run.integrator, run.dt
    for k, ph in enumerate(run.phases):
        integrator = ph.integrator or integrator
        dt = ph.dt or dt
        if integrator == "rk4" and isinstance(dt, float | int) and dt > 0:
            yield k, ph, float(dt)


def _initial_turns(run, dt: float):
    """(body name, |omega| [rad/s]) of each 6DOF body whose initial rate turns it more
    than ``MAX_TURN_PER_STEP`` in a step of ``dt``."""
    six = {b.name for b in run.system.bodies if b.dof == 6}
    for bi in run.initial.bodies:
        w = math.sqrt(sum(float(v) ** 2 for v in bi.omega_B))
        if bi.name in six and _finite(w) and w * dt > MAX_TURN_PER_STEP:
            yield bi.name, w


_TURN_WHY = (
    "a fixed RK4 step resolves a turn of at most {limit:g} rad (its attitude lags by 1.4 % "
    "of the spin at 3 rad a step and is noise beyond 5.66): dt <= {dt_max:.3g} s here"
)


def _initial_rate_problems(run) -> list[tuple[str, str]]:
    """6DOF bodies whose initial rate turns them more than ``MAX_TURN_PER_STEP`` in a
    fixed RK4 step of the first phase: a run at 1e4 rad a step said OK, its attitude noise.
    (Only the first phase starts at the initial state: a later phase's rate is the run's,
    :func:`initial_rate_warnings`.)"""
    out = []
    for k, ph, dt in _rk4_steps(run):
        if k > 0:
            break
        for name, w in _initial_turns(run, dt):
            why = _TURN_WHY.format(limit=MAX_TURN_PER_STEP, dt_max=MAX_TURN_PER_STEP / w)
            out.append(
                (
                    f"initial.{name}.omega_B",
                    f"initial rate of '{name}' |omega| = {w:.6g} rad/s turns it "
                    f"{w * dt:.3g} rad in a step of phase '{ph.name}' (dt = {dt:g} s): {why}; "
                    "is the unit rad/s (omega_deg_per_s, omega_rpm)?",
                )
            )
    return out


def initial_rate_warnings(run) -> list[str]:
    """Phases after the first, with fixed RK4 steps, in which a 6DOF body would turn more
    than ``MAX_TURN_PER_STEP`` a step if it kept its initial rate (the first phase's are
    refused, :func:`_initial_rate_problems`).  A warning, not an error: the rate at a later
    phase's start is the run's (line and aerodynamic moments may spin the body up or
    down), but a coarser later phase (or RK4 after a dp54 first phase) was not looked at
    at all, and with the spin kept its attitude would be noise there."""
    out = []
    for k, ph, dt in _rk4_steps(run):
        if k == 0:
            continue
        for name, w in _initial_turns(run, dt):
            why = _TURN_WHY.format(limit=MAX_TURN_PER_STEP, dt_max=MAX_TURN_PER_STEP / w)
            out.append(
                f"phase '{ph.name}': '{name}' starts the run at |omega| = {w:.6g} rad/s; if "
                f"it keeps that rate, a step of dt = {dt:g} s turns it {w * dt:.3g} rad: {why}"
            )
    return out


# A phase whose stiffest line mode has |lambda| dt above this is stable but does not resolve
# its loads: two masses on an undamped line snatching at 20 m/s (RK4, dt 0.01 s) read their
# peak -0.04 % low at |lambda| dt = 0.5, -1.0 % at 1.0, -4.7 % at 1.5 and -33 % at 2.35
# (inside the region, 2.83), and lost 0.35 %, 10 % and 35 % of their rebound speed over 6 s
# of elastic bounces (tests/deck/test_resolution_warning.py)
RESOLUTION_LAMBDA_DT = 1.0
# an overdamped mode (real eigenvalue, a decay) is followed far better: RK4's R(-1.09) =
# 0.337 against exp(-1.09) = 0.336 (the showcase's 1 kg swivel at dt 1e-3 s)
RESOLUTION_LAMBDA_DT_OVERDAMPED = 1.5


def resolution_warnings(run) -> list[str]:
    """Phases with fixed RK4 steps inside the stability region (:func:`stability_problems`
    refuses the others) whose stiffest line mode has |lambda| dt > ``RESOLUTION_LAMBDA_DT``
    (``RESOLUTION_LAMBDA_DT_OVERDAMPED`` for a damping ratio >= 1):
    its snatch loads are not resolved (peaks several % low), with the dt giving 0.5; and
    later phases whose step an initial spin kept would outrun (:func:`initial_rate_warnings`)."""
    out = initial_rate_warnings(run)
    for ph, dt, modes in phase_line_modes(run):
        if not modes:
            continue
        worst = max(modes, key=lambda m: abs(m[3]))
        lam = abs(worst[3])
        limit = RESOLUTION_LAMBDA_DT if worst[2] < 1.0 else RESOLUTION_LAMBDA_DT_OVERDAMPED
        if not (math.isfinite(lam) and lam * dt > limit):
            continue
        if dt > rk4_stable_step(worst[3]):
            continue  # refused by stability_problems
        out.append(
            f"phase '{ph.name}': dt = {dt:g} s is stable but coarse for {worst[0]}: "
            f"|lambda| dt = {lam * dt:.3g} (omega = {worst[1]:.4g} rad/s, damping ratio "
            f"{worst[2]:.3g}); a snatch of it reads its peak ~1 % low at |lambda| dt = 1, "
            f"~5 % at 1.5, ~30 % at 2.3: dt <= {0.5 / lam:.3g} s resolves it (or run with "
            "--verify-dt)"
        )
    return out


def _dcm_from_quaternion(q) -> np.ndarray:
    """DCM B -> N (3, 3) of a scalar-first quaternion (plain numpy, no compiled kernel)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


# An initial state that already loads a line beyond this many times the system's weight
# is refused: a mistake (a canopy placed metres too far), not a trajectory.
INITIAL_LOAD_FACTOR = 100.0
# longest chain of lines through equilibrium points the initial-load check follows
MAX_PATH_LINES = 8


def initial_load_problems(run) -> list[tuple[str, str]]:
    """Lines loaded beyond INITIAL_LOAD_FACTOR x the system weight at t0, from the initial
    positions alone: a line between known points by its own stretch K (L - L0); a pair of
    lines through an equilibrium point by their joint stretch |x_a - x_b| - (L0_a + L0_b)
    (no position of the point relaxes both) with their series stiffness."""
    from posttraj.model.system import PhaseModel, initial_state_vector

    system = run.system
    try:
        pm = PhaseModel(system)
        y = initial_state_vector(run, pm)
    except (KeyError, ValueError, IndexError, ZeroDivisionError):
        return []  # the initial state's own problems are reported elsewhere
    lay = pm.layout
    bodies = {b.name: b for b in system.bodies}
    confs = {c.name: c for c in system.confluences}
    r0 = {}
    for b in system.bodies:
        r0[b.name] = y[lay.slice(f"{b.name}.r_BN_N")]
    weight = sum(
        b.mass * system.planet.mu / float(np.dot(r0[b.name], r0[b.name])) for b in system.bodies
    )
    bound = INITIAL_LOAD_FACTOR * weight

    def position(end):
        if end in confs:
            if pm.conf_model(end) == "equilibrium":
                return None
            return y[lay.slice(f"{end}.r_CN_N")]
        body, _, att = end.partition(".")
        b = bodies[body]
        r = np.array(dict(b.attach)[att], dtype=float)
        if b.dof == 6:
            r = _dcm_from_quaternion(y[lay.slice(f"{body}.q_NB")]) @ r
        return r0[body] + r

    def where(end):
        body = end.partition(".")[0]
        init = next((bi for bi in run.initial.bodies if bi.name == body), None)
        if init is not None and init.relative_to is not None:
            return f"initial.{body}.offset_enu"
        return f"initial.{body}.altitude" if body in bodies else f"initial.{end}.offset_enu"

    out = []
    lines = list(system.lines)
    for ln in lines:
        xa, xb = position(ln.end_a), position(ln.end_b)
        if xa is None or xb is None:
            continue
        stretch = float(np.linalg.norm(xb - xa)) - ln.l0
        load = line_loading_tension(ln, stretch)
        if load > bound:
            out.append(
                (
                    where(ln.end_b),
                    f"the initial state stretches line '{ln.name}' by {stretch:.6g} m: "
                    f"{load:.4g} N at t = 0, more than {INITIAL_LOAD_FACTOR:g} x the "
                    f"system weight ({weight:.4g} N); check the initial positions",
                )
            )
    # known end -> (equilibrium points) -> known end: the lines' joint stretch S (their
    # lengths sum to at least the ends' distance) loads one of them to at least S times
    # their series stiffness (the flattest slopes: T >= k_min x on a curve from (0, 0));
    # one report per set of points passed, its worst path
    eps = [n for n in confs if pm.conf_model(n) == "equilibrium"]
    order = {n: i for i, n in enumerate(eps)}

    def other(ln, end):
        return ln.end_b if ln.end_a == end else ln.end_a

    worst: dict[frozenset, tuple] = {}
    for first in lines:
        for fa in (first.end_a, first.end_b):
            mid = other(first, fa)
            if fa in order or mid not in order or position(fa) is None:
                continue
            stack = [(mid, [first], [mid])]
            while stack:
                node, path, via = stack.pop()
                for ln in lines:
                    if ln in path or node not in (ln.end_a, ln.end_b):
                        continue
                    fb = other(ln, node)
                    if fb in order:
                        if fb not in via and len(path) < MAX_PATH_LINES - 1:
                            stack.append((fb, [*path, ln], [*via, fb]))
                        continue
                    xa, xb = position(fa), position(fb)
                    ks = [line_stiffness_bounds(x)[0] for x in (*path, ln)]
                    if xb is None or not all(k > 0 for k in ks):
                        continue
                    stretch = float(np.linalg.norm(xb - xa)) - sum(x.l0 for x in (*path, ln))
                    load = stretch / sum(1.0 / k for k in ks)
                    key = frozenset(via)
                    if load > bound and (key not in worst or load > worst[key][0]):
                        worst[key] = (load, stretch, [*path, ln], via, fa, fb)
    for key in sorted(worst, key=lambda k: sorted(order[n] for n in k)):
        load, stretch, path, via, fa, fb = worst[key]
        rel = [e for e in (fa, fb) if where(e).endswith("offset_enu")]
        names = [f"'{x.name}'" for x in path]
        points = ", ".join(f"'{n}'" for n in via)
        out.append(
            (
                where(rel[0] if rel else fb),
                f"the initial state stretches lines {', '.join(names[:-1])} and {names[-1]} "
                f"(through equilibrium point{'s' if len(via) > 1 else ''} {points}) by "
                f"{stretch:.6g} m together: at least {load:.4g} N at t = 0, more than "
                f"{INITIAL_LOAD_FACTOR:g} x the system weight ({weight:.4g} N); check the "
                "initial positions",
            )
        )
    return out
