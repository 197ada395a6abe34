"""Physical plausibility of a model: (value path, message) pairs, never raises.

Used by the deck validator (which maps paths to deck lines) and by ``simulate``
(which refuses an impossible model, e.g. a dispersed sample, with a ValueError).
"""

from __future__ import annotations

import math

import numpy as np

from posttraj.model.spec import (
    CONFLUENCE_MODELS,
    DAMPING_RATES,
    EVENT_UNITS,
    INTEGRATORS,
    MAGNITUDE_EVENTS,
    STANDARD_ATMOSPHERES,
    TOUCHDOWN,
    Body,
    ConstantAtmosphere,
    ExponentialAtmosphere,
    StandardAtmosphere,
    System,
    TabulatedAtmosphere,
)
from posttraj.model.stability import _finite

# solver.max_iter: 1e300 overflowed the compiled solver's int64 (a traceback from run)
MAX_NEWTON_ITERATIONS = 1_000_000
# A 1-cosine gust needs a step of at most its duration / GUST_STEPS: a step longer than
# the gust can step over it entirely (its stages sample the wind before and after it).
GUST_STEPS = 10


def check_system(system: System) -> list[tuple[str, str]]:
    """Problems in the planet, atmosphere, wind, bodies, lines and confluences."""
    out: list[tuple[str, str]] = []

    def add(path: str, msg: str) -> None:
        out.append((path, msg))

    pl = system.planet
    if not pl.mu > 0:
        add("planet.mu", f"planet mu must be > 0, not {pl.mu!r}")
    if not pl.r_equator > 0:
        add("planet.r_equator", f"r_equator must be > 0, not {pl.r_equator!r}")
    if not pl.r_polar > 0:
        add("planet.r_polar", f"r_polar must be > 0, not {pl.r_polar!r}")
    elif pl.r_polar > pl.r_equator:
        add(
            "planet.r_polar",
            f"r_polar ({pl.r_polar!r} m) must not exceed r_equator ({pl.r_equator!r} m)",
        )
    atm = system.atmosphere
    standard = isinstance(atm, StandardAtmosphere)  # its formula gives a speed of sound
    if isinstance(atm, ConstantAtmosphere) and not atm.density >= 0:
        add("atmosphere.density", f"density must be >= 0, not {atm.density!r} kg/m^3")
    if isinstance(atm, ExponentialAtmosphere):
        if not atm.density0 >= 0:
            add("atmosphere.density0", f"density0 must be >= 0, not {atm.density0!r} kg/m^3")
        if not atm.scale_height > 0:
            add("atmosphere.scale_height", f"scale_height must be > 0, not {atm.scale_height!r} m")
    if isinstance(atm, TabulatedAtmosphere):
        if bad := _first_failing(atm.density, lambda d: d > 0):
            add(
                f"atmosphere.density[{bad[0]}]",
                f"table density must be > 0 (it is interpolated in log), {bad[1]}",
            )
        for col, unit in (("temperature", "K"), ("pressure", "Pa")):
            # not used by the model (density and speed of sound are), but kept with the
            # table and read by users: an absolute temperature or pressure is > 0
            if bad := _first_failing(getattr(atm, col) or (), lambda x: _finite(x) and x > 0):
                add(
                    f"atmosphere.{col}[{bad[0]}]",
                    f"table {col} must be > 0 {unit} (an absolute {col}), {bad[1]}",
                )
        if where := _out_of_order(atm.altitude, unit="m"):
            add(
                f"atmosphere.altitude[{_disorder(atm.altitude)}]",
                f"table altitudes must be strictly increasing{where}",
            )
        for col in ("density", "temperature", "pressure", "speed_of_sound"):
            v = getattr(atm, col)
            if v is not None and len(v) != len(atm.altitude):
                add(
                    f"atmosphere.{col}",
                    f"table column '{col}' has {len(v)} values, altitude has {len(atm.altitude)}",
                )
    if isinstance(atm, StandardAtmosphere) and atm.model not in STANDARD_ATMOSPHERES:
        add(
            "atmosphere.model",
            f"unknown standard atmosphere {atm.model!r} (one of {', '.join(STANDARD_ATMOSPHERES)})",
        )
    if not atm.density_scale >= 0:
        add("atmosphere.density_scale", f"density_scale must be >= 0, not {atm.density_scale!r}")
    wind = system.wind
    if where := _out_of_order(wind.altitude, unit="m"):
        add(
            f"wind.altitude[{_disorder(wind.altitude)}]",
            f"wind altitudes must be strictly increasing{where}",
        )
    for col in ("east", "north", "up"):
        if len(getattr(wind, col)) != len(wind.altitude):
            add(f"wind.{col}", f"wind column '{col}' has a different length from altitude")
    if wind.gust is not None:
        if not wind.gust.duration > 0:
            add("gust.duration", f"gust duration must be > 0, not {wind.gust.duration!r} s")
        if not wind.gust.start_time >= 0:
            add("gust.start_time", f"gust start_time must be >= 0, not {wind.gust.start_time!r} s")
    sound = None if isinstance(atm, StandardAtmosphere) else atm.speed_of_sound
    has_sound = standard or sound is not None  # a table column, or a constant
    canopies = {can.body for can in system.canopies}
    for b in system.bodies:
        if not b.mass > 0:
            add(f"{b.name}.mass", f"mass of '{b.name}' must be > 0, not {b.mass!r} kg")
        if not b.cd >= 0:
            add(f"{b.name}.cd", f"cd of '{b.name}' must be >= 0, not {b.cd!r}")
        if not b.sref >= 0:
            add(f"{b.name}.sref", f"sref of '{b.name}' must be >= 0, not {b.sref!r} m^2")
        elif b.sref == 0 and (b.cd > 0 or any(c > 0 for c in b.cd_values)) and not b.ca:
            cd = f"cd = {b.cd:g}" if b.cd > 0 else "a CD table"
            add(
                f"{b.name}.sref",
                f"sref of '{b.name}' is 0 m^2 with {cd}: its drag CD*S would be 0; give the "
                "reference area (sref > 0), or cd = 0 for a body without drag",
            )
        if b.dof == 6:
            msg = inertia_problem(b.inertia)
            if msg:
                add(f"{b.name}.inertia", f"inertia of '{b.name}' {msg}")
        _check_aero(b, has_sound, add, b.name in canopies)
        if not (b.cd_mach or b.cd_values):
            continue
        if len(b.cd_mach) != len(b.cd_values) or len(b.cd_mach) < 1:
            add(
                f"{b.name}.cd_mach",
                f"CD table of '{b.name}' needs as many Mach points as CD values",
            )
        elif where := _out_of_order(b.cd_mach):
            add(
                f"{b.name}.cd_mach[{_disorder(b.cd_mach)}]",
                f"Mach points of the CD table of '{b.name}' must be strictly increasing{where}",
            )
        elif bad := _first_failing(b.cd_mach, lambda m: m >= 0):
            add(
                f"{b.name}.cd_mach[{bad[0]}]",
                f"Mach points of the CD table of '{b.name}' must be >= 0, {bad[1]}",
            )
        elif bad := _first_failing(b.cd_values, lambda c: c >= 0):
            add(f"{b.name}.cd_values[{bad[0]}]", f"CD values of '{b.name}' must be >= 0, {bad[1]}")
        if not has_sound:
            add(
                f"{b.name}.cd_mach",
                f"'{b.name}' has a CD vs Mach table but the atmosphere gives no "
                "speed of sound (add speed_of_sound to the atmosphere)",
            )
    if sound is not None and any(not a > 0 for a in np.atleast_1d(sound)):
        if isinstance(sound, tuple) and (bad := _first_failing(sound, lambda a: a > 0)):
            add(f"atmosphere.speed_of_sound[{bad[0]}]", f"speed_of_sound must be > 0 m/s, {bad[1]}")
        else:
            add("atmosphere.speed_of_sound", "speed_of_sound must be > 0 m/s")
    for ln in system.lines:
        if not ln.l0 > 0:
            add(f"{ln.name}.l0", f"l0 of line '{ln.name}' must be > 0, not {ln.l0!r} m")
        if not ln.k >= 0:
            add(f"{ln.name}.k", f"k of line '{ln.name}' must be >= 0, not {ln.k!r} N/m")
        if not ln.c >= 0:
            add(f"{ln.name}.c", f"c of line '{ln.name}' must be >= 0, not {ln.c!r} N s/m")
        if ln.material is not None:
            for key, msg in material_problems(ln):
                add(f"{ln.name}.{key}", msg)
    for c in system.confluences:
        if c.model not in CONFLUENCE_MODELS:
            add(
                f"{c.name}.model",
                f"model of confluence '{c.name}' must be one of "
                f"{', '.join(CONFLUENCE_MODELS)}, not {c.model!r}",
            )
        elif c.model == "point_mass" and not c.mass > 0:
            add(
                f"{c.name}.mass",
                f"point-mass confluence '{c.name}' needs mass > 0, not {c.mass!r} kg",
            )
        elif not c.mass >= 0:
            add(f"{c.name}.mass", f"mass of confluence '{c.name}' must be >= 0, not {c.mass!r} kg")
    solver = system.solver
    if not solver.f_rel >= 0:
        add("solver.f_rel", f"solver f_rel must be >= 0, not {solver.f_rel!r}")
    for name in ("f_tol", "x_tol", "damping_onset", "rtol", "atol"):
        if not getattr(solver, name) > 0:
            add(f"solver.{name}", f"solver {name} must be > 0, not {getattr(solver, name)!r}")
    if solver.damping_rate not in DAMPING_RATES:
        add(
            "solver.damping_rate",
            f"solver damping_rate must be one of {', '.join(DAMPING_RATES)}, "
            f"not {solver.damping_rate!r}",
        )
    if not 1 <= solver.max_iter <= MAX_NEWTON_ITERATIONS:
        add(
            "solver.max_iter",
            f"solver max_iter must be within 1..{MAX_NEWTON_ITERATIONS:,}, not "
            f"{solver.max_iter:.6g}: a Newton solve that has not converged in that many "
            "iterations will not (it converges quadratically; the default is 50), and the "
            "compiled solver counts in a 64-bit integer",
        )
    out.extend(check_magnitudes(system))
    out.extend(check_canopies(system))
    return out


# -- values no model means (issue 9 item 4): say what is wrong, not "EP MAX_ITER" ------
MAX_WIND = 1000.0  # m/s: about 4x the fastest jet streams (Earth ~110 m/s, Mars dust storms ~30)
MIN_LINE_LENGTH = 1e-6  # m: strain (L - L0) / L0 overflows for L0 ~ 1e-300
CP_SIZE_FACTOR = 10.0  # |cp| beyond 10 body sizes (radius of gyration, attach points, sqrt(Sref))


def check_magnitudes(system: System) -> list[tuple[str, str]]:
    """Finite but impossible magnitudes: a planet spinning faster than its surface can
    hold, winds above MAX_WIND, a centre of pressure far outside its body, lines that
    carry no force."""
    out: list[tuple[str, str]] = []
    pl = system.planet
    if pl.mu > 0 and pl.r_equator > 0 and _finite(pl.omega):
        # centrifugal = gravity at the equator; sqrt(mu / r) / r, as r**3 overflows (a
        # float power raises OverflowError) for an r_equator of 1e300 m
        limit = math.sqrt(pl.mu / pl.r_equator) / pl.r_equator
        if abs(pl.omega) >= limit:
            out.append(
                (
                    "planet.omega",
                    f"planet omega = {pl.omega:.6g} rad/s: at that rate the equator is not bound "
                    f"(|omega| must be < sqrt(mu / r_equator^3) = {limit:.6g} rad/s; "
                    "is the unit rad/s?)",
                )
            )
    wind = system.wind
    if len(wind.altitude) == len(wind.east) == len(wind.north) == len(wind.up):
        with np.errstate(over="ignore", invalid="ignore"):
            speeds = np.hypot(np.hypot(wind.east, wind.north), wind.up) * abs(float(wind.scale))
        if speeds.size and np.nanmax(speeds) > MAX_WIND:
            i = int(np.nanargmax(speeds))
            out.append(
                (
                    "wind.scale" if abs(wind.scale) > 1 else f"wind.east[{i}]",
                    f"wind speed {speeds[i]:.6g} m/s (at {wind.altitude[i]:.6g} m, scale "
                    f"{wind.scale:.6g}) exceeds {MAX_WIND:g} m/s: is the unit m/s?",
                )
            )
    if wind.gust is not None:
        g = math.hypot(*wind.gust.amplitude_enu)
        if math.isfinite(g) and g > MAX_WIND:
            out.append(
                (
                    "gust.amplitude_enu",
                    f"gust amplitude {g:.6g} m/s exceeds {MAX_WIND:g} m/s: is the unit m/s?",
                )
            )
    for b in system.bodies:
        if b.dof != 6 or not (b.mass > 0):
            continue
        cp = math.hypot(*b.cp)
        sizes = [math.sqrt(max(b.sref, 0.0)), 1.0]
        sizes += [math.hypot(*r) for _, r in b.attach]
        trace = sum(b.inertia[i] for i in (0, 4, 8))
        if _finite(trace) and trace > 0:
            sizes.append(math.sqrt(trace / (2.0 * b.mass)))  # radius of gyration
        size = max(x for x in sizes if math.isfinite(x))
        own = max(x for x in sizes[:2] + sizes[2 + len(b.attach) :] if math.isfinite(x))
        for point, r in b.attach:  # a rigid point far outside the body: a unit slip
            d = math.hypot(*r)
            if math.isfinite(d) and d > CP_SIZE_FACTOR * own:
                out.append(
                    (
                        f"{b.name}.attach.{point}",
                        f"attach point '{point}' of '{b.name}' is {d:.6g} m from its CG, more "
                        f"than {CP_SIZE_FACTOR:g} times the body's size ({own:.3g} m: radius of "
                        "gyration, sqrt(sref), 1 m), yet rigidly fixed to it; is the unit m?",
                    )
                )
        if math.isfinite(cp) and cp > CP_SIZE_FACTOR * size:
            out.append(
                (
                    f"{b.name}.cp",
                    f"centre of pressure of '{b.name}' is {cp:.6g} m from its CG, more than "
                    f"{CP_SIZE_FACTOR:g} times its size ({size:.3g} m: radius of gyration, "
                    "attach points, sqrt(sref)); is the unit m?",
                )
            )
    for ln in system.lines:
        if _finite(ln.l0) and 0 < ln.l0 < MIN_LINE_LENGTH:
            out.append(
                (
                    f"{ln.name}.l0",
                    f"l0 of line '{ln.name}' is {ln.l0!r} m, shorter than {MIN_LINE_LENGTH:g} m: "
                    "is the unit m?",
                )
            )
        if ln.k == 0 and ln.c == 0 and getattr(ln, "material", None) is None:
            out.append(
                (
                    f"{ln.name}.k",
                    f"line '{ln.name}' has k = 0 and c = 0: it carries no force (give k > 0)",
                )
            )
    return out


_LAWS = ("exponent", "table", "instant")


def check_canopies(system: System) -> list[tuple[str, str]]:
    """Problems of canopy stages, deployments and recontacts (paths ``canopy.<body>...``)."""
    out: list[tuple[str, str]] = []
    bodies = {b.name: b for b in system.bodies}
    lines = {ln.name for ln in system.lines}
    seen: set[str] = set()

    def event_problem(ev) -> str | None:
        if ev.kind in ("taut", "slack", "tension") and ev.target not in lines:
            return f"event target '{ev.target}' is not a line"
        if ev.kind in ("altitude", "speed", "dynamic_pressure") and ev.target not in bodies:
            return f"event target '{ev.target}' is not a body"
        return None

    for can in system.canopies:
        pre = f"canopy.{can.body}"
        b = bodies.get(can.body)
        if b is None:
            out.append((pre, f"canopy body '{can.body}' does not exist"))
            continue
        if can.body in seen:
            out.append((pre, f"body '{can.body}' has two canopy models"))
        seen.add(can.body)
        if not b.cd * b.sref > 0:
            out.append((pre, f"canopy body '{can.body}' needs cd > 0 and sref > 0 (its full CD*S)"))
        if not (_finite(can.cds_initial) and can.cds_initial >= 0):
            out.append((pre + ".cds_initial", f"cds_initial must be >= 0, not {can.cds_initial!r}"))
        if not can.stages:
            out.append((pre, f"canopy '{can.body}' has no stages"))
        if can.line_stretch is not None and (msg := event_problem(can.line_stretch)):
            out.append((pre + ".line_stretch", msg))
        names = set()
        for k, st in enumerate(can.stages):
            sp = f"{pre}.{st.name}"
            if st.name in names:
                out.append((sp, f"stage name '{st.name}' is used twice in canopy '{can.body}'"))
            names.add(st.name)
            if st.cds is not None and not (_finite(st.cds) and st.cds >= 0):
                out.append((sp + ".cds", f"stage drag area must be >= 0 m^2, not {st.cds!r}"))
            if k == 0 and (st.delay is not None or st.event is not None):
                out.append(
                    (sp, "the first stage starts at line stretch: it takes no delay or event")
                )
            if k > 0 and (st.delay is None) == (st.event is None):
                out.append((sp, f"stage '{st.name}' needs exactly one of a disreef delay or event"))
            if st.delay is not None and not (_finite(st.delay) and st.delay >= 0):
                out.append((sp + ".delay", f"disreef delay must be >= 0 s, not {st.delay!r}"))
            elif st.delay is not None and k > 0:
                # two timers from line stretch out of order: the earlier stage would last
                # no time (a timer already past fires at once), its values never used
                ahead = can.stages[k - 1]
                t_ahead = 0.0 if k == 1 else ahead.delay
                if t_ahead is not None and _finite(t_ahead) and not st.delay > t_ahead:
                    when = (
                        "starts at line stretch"
                        if k == 1
                        else f"starts {t_ahead!r} s after line stretch"
                    )
                    out.append(
                        (
                            sp + ".disreef_delay",
                            f"stage '{st.name}' of canopy '{can.body}' disreefs "
                            f"{st.delay!r} s after line stretch, but the stage ahead of it, "
                            f"'{ahead.name}', {when}: '{ahead.name}' would last no time "
                            "(its drag area and inflation never used); give a later "
                            "disreef_delay",
                        )
                    )
            if st.event is not None and (msg := event_problem(st.event)):
                out.append((sp + ".event", msg))
            # the disreef would never come, the canopy staying reefed to the end of a run
            # that ends OK
            if st.event is not None and (never := never_reached(st.event, "disreef ")):
                out.append((sp + ".value", f"stage '{st.name}' would never start: {never}"))
            inf = st.inflation
            if inf.law not in _LAWS:
                out.append((sp + ".law", f"inflation law must be one of {', '.join(_LAWS)}"))
                continue
            if inf.law == "instant" and b.added_mass_model != "none":
                out.append(
                    (
                        sp + ".law",
                        f"an instant stage would change the added mass of '{can.body}' at "
                        "once (an impulse); give the stage a fill time or fill distance",
                    )
                )
            if inf.law != "instant":
                if (inf.fill_time > 0) == (inf.fill_distance > 0):
                    out.append(
                        (sp + ".fill_time", "give one of fill_time > 0 or fill_distance > 0")
                    )
            if inf.law == "exponent" and not (_finite(inf.n) and inf.n > 0):
                out.append((sp + ".n", f"inflation exponent n must be > 0, not {inf.n!r}"))
            if inf.law == "table":
                tau, frac = inf.tau, inf.cds_fraction
                if len(tau) < 2 or len(tau) != len(frac):
                    out.append((sp + ".tau", "the curve needs >= 2 points and as many fractions"))
                elif (i := _disorder(tau)) is not None or tau[0] != 0.0:
                    out.append((f"{sp}.tau[{i or 0}]", "tau must start at 0 and increase strictly"))
                elif frac[0] != 0.0 or any(not f >= 0 for f in frac):
                    i = next((i for i, f in enumerate(frac) if not f >= 0), 0)
                    out.append(
                        (f"{sp}.cds_fraction[{i}]", "the curve must start at 0 and stay >= 0")
                    )
                elif tau[-1] > 1.0:
                    out.append(
                        (
                            f"{sp}.tau[{len(tau) - 1}]",
                            f"the curve goes on to tau = {tau[-1]!r}, but a fill ends at "
                            "tau = 1 (its fill time): points after 1 would never be read; "
                            "end the curve at tau = 1 (scale fill_time instead)",
                        )
                    )
                elif abs(float(np.interp(1.0, tau, frac)) - 1.0) > 1e-9:
                    out.append(
                        (
                            sp + ".cds_fraction",
                            f"the curve is {float(np.interp(1.0, tau, frac))!r} at tau = 1 "
                            "(the end of the fill), where the drag area becomes the stage's "
                            "own: it would jump there; the curve must end at 1 (an "
                            "overshoot belongs before tau = 1)",
                        )
                    )
        out.extend(_reefing_ratio_problems(can, b))
    for dep in system.deployments:
        pre = f"deploy.{dep.bag}"
        for role in ("bag", "vehicle"):
            if getattr(dep, role) not in bodies:
                out.append((pre, f"deployment {role} '{getattr(dep, role)}' is not a body"))
        if dep.bag == dep.vehicle:
            out.append((pre, f"the bag '{dep.bag}' cannot be its own deployment vehicle"))
        elif dep.vehicle in bodies and bodies[dep.vehicle].dof != 6:
            out.append((pre, "the deployment vehicle must be a 6DOF body (its axes aim the bag)"))
        if not (_finite(dep.speed) and dep.speed >= 0):
            out.append((pre + ".speed", f"ejection speed must be >= 0, not {dep.speed!r}"))
        # its largest component, not its norm: the norm of (1e300, 0, 0) overflows to inf
        # (and the executive's unit vector was then 0: no ejection), of (1e-300, ...) to 0
        if not np.max(np.abs(np.asarray(dep.direction_B, dtype=float))) > 0:
            out.append((pre + ".direction", "ejection direction must not be zero"))
    for rc in system.recontacts:
        for role in ("body_a", "body_b"):
            if getattr(rc, role) not in bodies:
                out.append((f"recontact.{rc.name}", f"'{getattr(rc, role)}' is not a body"))
        if rc.body_a == rc.body_b:
            out.append((f"recontact.{rc.name}", "recontact needs two different bodies"))
        if not (_finite(rc.distance) and rc.distance > 0):
            out.append((f"recontact.{rc.name}", f"distance must be > 0, not {rc.distance!r}"))
    return out


def never_reached(ev, what: str = "") -> str | None:
    """Why event ``ev`` can never happen (a magnitude, never below zero, asked to reach
    a negative value: "its <what>speed is never below 0 m/s, ..."), or None."""
    if ev.kind in MAGNITUDE_EVENTS and _finite(ev.value) and ev.value < 0:
        unit = EVENT_UNITS[ev.kind]
        return (
            f"its {what}{ev.kind.replace('_', ' ')} is never below 0 {unit}, so it never "
            f"reaches {ev.value!r} {unit}"
        )
    return None


def _reefing_ratio_problems(can, body) -> list[tuple[str, str]]:
    """A stage before the last (a reefed one) whose drag area exceeds the full canopy's
    (the last stage's: its ``cds``, or the body's cd * sref): a reefing ratio above 1 (the
    canopy then shrank at its disreef to full open, and its fill fraction CdS / CdS_full,
    which its added mass follows, went above 1)."""
    if not can.stages:
        return []
    last = can.stages[-1]
    default = body.cd * body.sref
    full = last.cds if last.cds is not None else default
    if not (_finite(full) and full > 0):
        return []
    out = []
    if _finite(can.cds_initial) and can.cds_initial > full:
        out.append(
            (
                f"canopy.{can.body}.cds_initial",
                f"cds_initial of canopy '{can.body}' ({can.cds_initial!r} m^2, the bag's drag "
                f"area before line stretch) is more than the full canopy's ({full:.6g} m^2): "
                f"a fill fraction of {can.cds_initial / full:.6g} > 1 before it opens",
            )
        )
    for st in can.stages[:-1]:
        cds = st.cds if st.cds is not None else default
        if _finite(cds) and cds > full:
            given = f"{cds!r} m^2" if st.cds is not None else f"cd * sref = {cds:.6g} m^2"
            of_full = (
                f"the last stage '{last.name}''s cds = {full!r} m^2"
                if last.cds is not None
                else f"cd * sref = {full:.6g} m^2"
            )
            out.append(
                (
                    f"canopy.{can.body}.{st.name}.cds",
                    f"reefed stage '{st.name}' of canopy '{can.body}' has a drag area of "
                    f"{given}, more than the full canopy's ({of_full}): a reefing ratio of "
                    f"{cds / full:.6g} > 1 (a reefed canopy is smaller than the open one)",
                )
            )
    return out


def _first_failing(values, ok) -> tuple[int, str] | None:
    """The first of ``values`` for which ``ok`` is false (NaN fails a comparison): its
    index and "found <value> (value i of n)" (1-based: the data row of a CSV file), or
    None when every value passes."""
    for i, v in enumerate(values):
        if not ok(v):
            return i, f"found {v!r} (value {i + 1} of {len(values)})"
    return None


def _disorder(values, strict: bool = True) -> int | None:
    """Index of the first of ``values`` that fails to increase (strictly, or to not
    decrease), None when in order."""
    for i in range(1, len(values)):
        a, b = values[i - 1], values[i]
        if (b <= a) if strict else (b < a):
            return i
    return None


def _out_of_order(values, strict: bool = True, unit: str = "") -> str:
    """Where ``values`` first fail to increase (strictly, or to not decrease), in words a
    user finds in a table: " (value 4 of 6, 3000 m after 5000 m)" (1-based: the data row of
    a CSV file); "" when in order (the index: :func:`_disorder`)."""
    i = _disorder(values, strict)
    if i is None:
        return ""
    a, b = values[i - 1], values[i]
    u = f" {unit}" if unit else ""
    return f" (value {i + 1} of {len(values)}, {b!r}{u} after {a!r}{u})"


def _curve_problem(what: str, strain, load, start_at_zero: bool) -> str | None:
    if len(strain) != len(load):
        return f"{what}: {len(strain)} strains but {len(load)} loads"
    if len(strain) < 2:
        return f"{what} needs at least 2 nodes"
    if not all(_finite(float(v)) for v in (*strain, *load)):
        return f"{what} has a non-finite value"
    if start_at_zero and (strain[0] != 0.0 or load[0] != 0.0):
        return f"{what} must start at strain 0, load 0 (found {strain[0]!r}, {load[0]!r})"
    if not start_at_zero and (strain[0] < 0.0 or load[0] != 0.0):
        return f"{what} must start at load 0 and strain >= 0 (found {strain[0]!r}, {load[0]!r})"
    if where := _out_of_order(strain):
        return f"{what}: strains must be strictly increasing{where}"
    if where := _out_of_order(load, strict=False, unit="N"):
        return (
            f"{what}: loads must not decrease (the equilibrium solve needs T rising with L){where}"
        )
    if not load[-1] > load[-2]:
        return f"{what}: the last segment must rise (it is extended beyond the table)"
    return None


def _curve_key(why: str, strain_key: str, load_key: str, strain, load) -> str:
    """The key a curve problem is located at: the strains' when it is about them, with
    the index of the node at fault when there is one (``load[3]``: a CSV file's cell)."""
    if "strains must" in why:
        return f"{strain_key}[{_disorder(strain)}]"
    if "start at strain" in why:
        return f"{strain_key}[0]" if len(strain) else strain_key
    if "loads must not decrease" in why:
        return f"{load_key}[{_disorder(load, strict=False)}]"
    if "last segment must rise" in why:
        return f"{load_key}[{len(load) - 1}]"
    return load_key


def material_problems(ln) -> list[tuple[str, str]]:
    """(key, message) problems of the material of line ``ln``."""
    mat = ln.material
    out = []
    who = f"line '{ln.name}'"
    if ln.k != 0.0:
        out.append(("k", f"{who} has a material: leave k out (K = EA / L0 or the table)"))
    if (mat.ea is None) == (len(mat.strain) == 0):
        out.append(("ea", f"{who}: give the material's ea or a load-strain table (one of them)"))
    elif mat.ea is not None and not (_finite(mat.ea) and mat.ea > 0):
        out.append(("ea", f"ea of {who} must be > 0, not {mat.ea!r} N"))
    elif mat.ea is None:
        why = _curve_problem(f"load-strain table of {who}", mat.strain, mat.load, True)
        if why:
            out.append((_curve_key(why, "strain", "load", mat.strain, mat.load), why))
    if not (_finite(mat.loss_factor) and 0.0 <= mat.loss_factor < 1.0):
        out.append(
            ("loss_factor", f"loss_factor of {who} must be in [0, 1), not {mat.loss_factor!r}")
        )
    if mat.unload_strain or mat.unload_load:
        if mat.loss_factor > 0.0:
            out.append(("loss_factor", f"{who}: give loss_factor or an unloading curve, not both"))
        why = _curve_problem(f"unloading curve of {who}", mat.unload_strain, mat.unload_load, False)
        if why:
            key = _curve_key(
                why, "unload_strain", "unload_load", mat.unload_strain, mat.unload_load
            )
            out.append((key, why))
        elif not any(key.partition("[")[0] == "load" for key, _ in out):
            why = _unloading_creates_energy(who, mat)
            if why:
                out.append(("unload_load", why))
    return out


def _unloading_creates_energy(who: str, mat) -> str | None:
    """A message if a load-unload cycle on ``mat``'s unloading curve returns more work
    than the loading took, for some peak strain (energy from nowhere), else None.

    Unloading from a peak e_m runs on T = T_m s(e/e_m) (docs/PHYSICS.md, Line materials):
    the cycle returns L0 T_m e_m S1, S1 = int_0^1 s du, of the loading work L0 W(e_m), so
    it dissipates (the second law) only if S1 <= W(e_m) / (e_m T_m) at every peak.  The
    ratio is 1/2 on a linear segment from the origin and above it on a softening curve;
    it is evaluated at the nodes and inside each segment (piecewise linear: exact enough
    on 64 points per segment) and far out on the extended last segment."""
    strain: tuple[float, ...] = (0.0, 1.0)
    load: tuple[float, ...] = (0.0, float(mat.ea or 0.0))
    if mat.ea is None:
        strain, load = tuple(map(float, mat.strain)), tuple(map(float, mat.load))
    u = np.asarray(mat.unload_strain, dtype=float)
    f = np.asarray(mat.unload_load, dtype=float)
    if u[-1] <= 0.0 or f[-1] <= 0.0:
        return None
    u, f = u / u[-1], f / f[-1]  # normalised to end at (1, 1); zero load below u[0]
    s1 = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(u)))
    e_nodes = np.asarray(strain)
    t_nodes = np.asarray(load)
    pieces = [np.linspace(a, b, 65) for a, b in zip(e_nodes[:-1], e_nodes[1:], strict=True)]
    pieces.append(e_nodes[-1] * np.array([1.5, 2.0, 4.0, 10.0, 100.0, 1e4]))
    e = np.unique(np.concatenate(pieces))
    slope = (t_nodes[-1] - t_nodes[-2]) / (e_nodes[-1] - e_nodes[-2])
    t = np.where(e <= e_nodes[-1], np.interp(e, e_nodes, t_nodes), 0.0)
    t = np.where(e > e_nodes[-1], t_nodes[-1] + slope * (e - e_nodes[-1]), t)
    w = np.concatenate([[0.0], np.cumsum(0.5 * (t[1:] + t[:-1]) * np.diff(e))])
    ok = (e > 0.0) & (t > 0.0)
    if not ok.any():
        return None
    ratio = w[ok] / (e[ok] * t[ok])
    i = int(np.argmin(ratio))
    if s1 <= ratio[i] * (1.0 + 1e-9):
        return None
    return (
        f"unloading curve of {who} lies above its loading curve: a load-unload cycle to "
        f"strain {e[ok][i]:.4g} would return {s1 / ratio[i]:.4g} times the work it took "
        "(energy from nowhere); a hysteresis loop must dissipate (unloading at or below "
        "loading, the normalised unloading curve's area at most that of the loading curve)"
    )


def _check_added_mass_model(b, add) -> None:
    """Added-mass values that body ``b``'s model would ignore, refused where they are set:
    with ``inflated_diameter`` the added mass and inertia come from geometry (a given
    ``added_mass`` was silently replaced by k rho (pi/6) D^3), without it the geometric
    coefficients act on nothing, and a point mass has one added mass and no inertia."""
    n = b.name
    geometry = b.inflated_diameter > 0
    defaults = Body.__dataclass_fields__
    if geometry:
        for key in ("added_mass", "added_mass_lateral", "added_inertia"):
            if getattr(b, key):
                add(
                    f"{n}.{key}",
                    f"'{n}' takes its added mass and inertia from inflated_diameter: "
                    f"{key} would not be used (give one or the other)",
                )
    else:
        for key in (
            "added_mass_coefficient",
            "added_mass_coefficient_lateral",
            "added_inertia_coefficient",
        ):
            if getattr(b, key) != defaults[key].default:
                add(
                    f"{n}.{key}",
                    f"'{n}' has no inflated_diameter: {key} would not be used "
                    "(it scales the geometric added mass k rho (pi/6) D^3 or I = k rho D^5)",
                )
    if b.dof == 3:
        if b.added_mass_lateral is not None:
            add(
                f"{n}.added_mass_lateral",
                f"'{n}' is a point mass (dof = 3): it uses the axial added mass in every "
                "direction, added_mass_lateral would not be used",
            )
        for key in ("added_inertia", "added_inertia_coefficient"):
            if getattr(b, key):
                add(f"{n}.{key}", f"'{n}' is a point mass (dof = 3): it has no {key}")


def _check_unused_aero(b, canopy: bool, add) -> None:
    """Aerodynamic values that body ``b``'s model would ignore, refused where they are set
    (as :func:`_check_added_mass_model`; ``canopy``: ``b`` has a $canopy group).

    A CD(Mach) table replaces ``cd`` (the drag area is CD(M) * sref), except on a canopy,
    whose stages' drag areas are scaled by CD(M) / cd; coefficient tables replace the whole
    CD model; ``lref`` and ``aero_axis`` act only with coefficient tables.  A given value
    that is not used was kept silently: a trade on it changed nothing."""
    n = b.name
    if b.has_coefficient_table:
        if b.cd and not canopy:
            add(
                f"{n}.cd",
                f"'{n}' has coefficient tables (ca, cn, cm), which replace the CD model: "
                f"cd = {b.cd!r} would not be used (leave cd out)",
            )
        return
    if b.cd_mach and b.cd and not canopy:
        add(
            f"{n}.cd",
            f"'{n}' has a CD vs Mach table, which replaces cd (its drag area is CD(Mach) * "
            f"sref): cd = {b.cd!r} would not be used (leave cd out; only a body with a "
            "$canopy group reads cd beside its table, to scale its stages' drag areas)",
        )
    if b.lref:
        add(
            f"{n}.lref",
            f"'{n}' has no coefficient tables: lref would not be used (the reference "
            "length of Cm and of the damping derivatives, with aero_table or ca, cn, cm)",
        )
    if b.aero_axis:
        add(
            f"{n}.aero_axis",
            f"'{n}' has no coefficient tables: aero_axis would not be used (the sign of "
            "the tables' axial force, with aero_table or ca, cn, cm)",
        )


def _check_aero(b, has_sound, add, canopy: bool = False) -> None:
    """Coefficient tables, damping derivatives and added mass of body ``b`` (``canopy``:
    it has a $canopy group)."""
    n = b.name
    if b.aero_axis not in (1, -1, 0):
        add(
            f"{n}.aero_axis",
            f"aero_axis of '{n}' must be 1, -1 or 0 (by shape), not {b.aero_axis!r}",
        )
    for key in ("added_mass", "inflated_diameter", "lref"):
        if not getattr(b, key) >= 0:
            add(f"{n}.{key}", f"{key} of '{n}' must be >= 0, not {getattr(b, key)!r}")
    if b.added_mass_lateral is not None and not b.added_mass_lateral >= 0:
        add(f"{n}.added_mass_lateral", f"added_mass_lateral of '{n}' must be >= 0")
    for key in (
        "added_mass_coefficient",
        "added_mass_coefficient_lateral",
        "added_inertia",
        "added_inertia_coefficient",
    ):
        if not getattr(b, key) >= 0:
            add(f"{n}.{key}", f"{key} of '{n}' must be >= 0, not {getattr(b, key)!r}")
    _check_added_mass_model(b, add)
    _check_unused_aero(b, canopy, add)
    if not b.has_coefficient_table:
        for key in ("ca", "cn", "cm", "aero_mach"):
            if getattr(b, key):
                add(f"{n}.{key}", f"'{n}' has {key} but no aero_alpha grid")
        if b.cmq or b.clp:
            add(
                f"{n}.cmq",
                f"damping derivatives of '{n}' need coefficient tables (aero_alpha, ca, ...)",
            )
        return
    na, nm = len(b.aero_alpha), max(1, len(b.aero_mach))
    # each problem names its value (aero_alpha[i]): the deck's value, or a long-form
    # aero_table's cell
    if where := _out_of_order(b.aero_alpha, unit="rad"):
        add(
            f"{n}.aero_alpha[{_disorder(b.aero_alpha)}]",
            f"angle-of-attack grid of '{n}' must be strictly increasing within 0..180 deg{where}",
        )
    elif outside := [i for i, a in enumerate(b.aero_alpha) if not 0 <= a <= math.pi]:
        i = outside[0]
        add(
            f"{n}.aero_alpha[{i}]",
            f"angle-of-attack grid of '{n}' must lie within 0..180 deg (the total angle of "
            f"attack), found {math.degrees(b.aero_alpha[i]):.6g} deg (value {i + 1} of "
            f"{len(b.aero_alpha)})",
        )
    if where := _out_of_order(b.aero_mach):
        add(
            f"{n}.aero_mach[{_disorder(b.aero_mach)}]",
            f"Mach grid of '{n}' must be strictly increasing{where}",
        )
    elif bad := _first_failing(b.aero_mach, lambda m: m >= 0):
        add(f"{n}.aero_mach[{bad[0]}]", f"Mach grid of '{n}' must be >= 0, {bad[1]}")
    for key in ("ca", "cn", "cm"):
        vals = getattr(b, key)
        if len(vals) != na * nm:
            add(
                f"{n}.{key}",
                f"{key} of '{n}' has {len(vals)} values; the grid needs {na} x {nm} = {na * nm}",
            )
        elif bad := _first_failing(vals, _finite):
            add(
                f"{n}.{key}[{bad[0]}]",
                f"{key} of '{n}' has a non-finite value (value {bad[0] + 1} of {len(vals)})",
            )
    if b.cd_mach:
        add(f"{n}.cd_mach", f"'{n}' has both a CD(Mach) table and coefficient tables: give one")
    if not b.sref > 0:
        add(f"{n}.sref", f"'{n}' has coefficient tables but sref is {b.sref!r} (needs > 0)")
    if not b.lref > 0 and (any(b.cm) or b.cmq or b.clp):
        add(f"{n}.lref", f"'{n}' has Cm or damping derivatives but no reference length lref > 0")
    if len(b.aero_mach) > 1 and not has_sound:
        add(
            f"{n}.aero_mach",
            f"'{n}' has coefficient tables versus Mach but the atmosphere gives no "
            "speed of sound (add speed_of_sound to the atmosphere)",
        )


def inertia_problem(values) -> str | None:
    """Why a 9-value inertia tensor is impossible (None if it is fine)."""
    m = np.array(values, dtype=float).reshape(3, 3)
    if not np.all(np.isfinite(m)):
        return "has a non-finite value"
    if not np.allclose(m, m.T, rtol=1e-12, atol=0.0):
        return "is not symmetric"
    moments = np.linalg.eigvalsh(m)
    if moments[0] <= 0:
        return (
            f"is not positive definite (principal moments {', '.join(f'{x:.6g}' for x in moments)})"
        )
    a, b, c = moments
    tol = 1e-9 * c
    if a + b < c - tol:
        return (
            f"violates the triangle inequality: principal moments {a:.6g} + {b:.6g} < {c:.6g}"
            " (no rigid body has these)"
        )
    return None


def check_run_choices(run) -> list[tuple[str, str]]:
    """Text values of a RunSpec outside their choices (``run.integrator``, each phase's
    ``integrator``, ``run.touchdown``): the executive would otherwise read any other
    text as one of them (an unknown integrator as dp54, an unknown touchdown as failure)."""
    out: list[tuple[str, str]] = []
    if run.integrator not in INTEGRATORS:
        out.append(
            (
                "run.integrator",
                f"integrator must be one of {', '.join(INTEGRATORS)}, not {run.integrator!r}",
            )
        )
    for ph in run.phases:
        if ph.integrator is not None and ph.integrator not in INTEGRATORS:
            out.append(
                (
                    f"phase.{ph.name}.integrator",
                    f"integrator of phase '{ph.name}' must be one of {', '.join(INTEGRATORS)}, "
                    f"not {ph.integrator!r}",
                )
            )
    if run.touchdown not in TOUCHDOWN:
        out.append(
            (
                "run.touchdown",
                f"touchdown must be one of {', '.join(TOUCHDOWN)}, not {run.touchdown!r}",
            )
        )
    return out


def check_run_steps(run) -> list[tuple[str, str]]:
    """Times no run can use (the deck check refuses them; a dispersion or ``--set`` of
    ``run.t_max``, a step or a phase time can still make one): ``t_max`` not after the
    start, a ``dt`` or ``output_dt`` (run or phase) not > 0, a ``phase_time`` end not > 0.
    The executive integrated such a run backwards, e.g. to ``t_max = -2.1 s``, and said
    LANDED at t = -2.1 s."""
    out: list[tuple[str, str]] = []
    t0, t_max = run.initial.time, run.t_max
    if not (_finite(t0) and _finite(t_max) and t_max > t0):
        out.append(("run.t_max", f"t_max = {t_max!r} s is not after the start t = {t0!r} s"))
    steps = [("run.", run.dt, run.output_dt)] + [
        (f"phase.{ph.name}.", ph.dt, ph.output_dt) for ph in run.phases
    ]
    for pre, dt, odt in steps:
        for name, v in (("dt", dt), ("output_dt", odt)):
            if v is not None and not (_finite(v) and v > 0):
                out.append((pre + name, f"{pre}{name} = {v!r} s: a step must be > 0"))
    for ph in run.phases:
        if ph.end.kind == "phase_time" and not (_finite(ph.end.value) and ph.end.value > 0):
            out.append(
                (
                    f"phase.{ph.name}.value",
                    f"phase '{ph.name}' ends after phase_time = {ph.end.value!r} s: it must be > 0",
                )
            )
    return out


def require_valid(system: System) -> None:
    """Raise ValueError naming every physically impossible value of ``system``."""
    problems = check_system(system)
    if problems:
        raise ValueError("; ".join(msg for _, msg in problems))


def _gust_enu(gust, t: float) -> tuple[float, ...]:
    """The 1-cosine gust's wind (east, north, up) [m/s] at time ``t`` [s], as
    ``core.environment.wind_enu`` adds it (zero outside its window)."""
    if gust is None or not gust.duration > 0:
        return (0.0, 0.0, 0.0)
    tau = t - gust.start_time
    if not 0.0 <= tau <= gust.duration:
        return (0.0, 0.0, 0.0)
    shape = 0.5 * (1.0 - math.cos(2.0 * math.pi * tau / gust.duration))
    return tuple(shape * a for a in gust.amplitude_enu)


def _gust_window(gust) -> str:
    if gust is None or not gust.duration > 0:
        return "no gust"
    return f"the gust blows over t = {gust.start_time:g} .. {gust.start_time + gust.duration:g} s"


def _gust_jump(old, new, start: tuple[float, float]) -> str | None:
    """How the gust's wind would change at a phase start in [lo, hi] [s] when the phase
    replaces gust ``old`` by ``new`` (None: it cannot change, both being still there, or
    the start known and the two equal at it)."""
    lo, hi = start
    if lo == hi:
        a, b = _gust_enu(old, lo), _gust_enu(new, lo)
        if a == b:
            return None
        enu = lambda v: "(" + ", ".join(f"{x:.4g}" for x in v) + ")"  # noqa: E731
        return (
            f"at the phase's start, t = {lo:g} s, the gust's wind (east, north, up) would "
            f"jump from {enu(a)} to {enu(b)} m/s"
        )

    def quiet(g) -> bool:  # no wind from g anywhere in [lo, hi]
        if g is None or not g.duration > 0:
            return True
        return not (g.start_time < hi and lo < g.start_time + g.duration)

    if (quiet(old) and quiet(new)) or old == new:
        return None
    return (
        f"the phase may start at any t in {lo:g} .. {hi:g} s (an event ends a phase before "
        f"it), while {_gust_window(old)} before the set and {_gust_window(new)} after it"
    )


def _table_wind_changes(old, new) -> bool:
    """True if the tabulated wind (times its scale) differs between winds ``old`` and
    ``new`` (a set of ``wind.*``): not when both are calm or the two are the same."""

    def calm(w) -> bool:
        return w.scale == 0 or not any(v != 0.0 for col in (w.east, w.north, w.up) for v in col)

    same = (old.altitude, old.east, old.north, old.up, old.scale) == (
        new.altitude,
        new.east,
        new.north,
        new.up,
        new.scale,
    )
    return not (same or (calm(old) and calm(new)))


def phase_start_bounds(run) -> list[tuple[float, float]]:
    """The earliest and latest time [s] each phase of ``run`` can start: exact after
    phases that end at a time (``time``, ``phase_time``), up to ``t_max`` after one that
    ends at an event."""
    lo = hi = float(run.initial.time)
    t_max = float(run.t_max)
    out = []
    for ph in run.phases:
        out.append((lo, hi))
        end = ph.end
        if end.kind == "time" and _finite(end.value):
            lo, hi = max(lo, end.value), max(hi, end.value)
        elif end.kind == "phase_time" and _finite(end.value):
            lo, hi = lo + max(end.value, 0.0), hi + max(end.value, 0.0)
        else:
            hi = t_max
        lo, hi = min(lo, t_max), min(hi, t_max)
    return out


def _added_mass_jump(
    system: System, path: str, after: System | None = None, start=None
) -> str | None:
    """Why a phase's ``set`` of ``path`` after the run's start would change at once a
    body's added mass or the velocity of the air it moves through (an impulse the
    equations do not carry: a body with added mass m_a would have to jump by
    m_a / (m + m_a) of the air's jump), or None.

    ``after``: the system once the phase's sets are applied, and ``start``: the bounds
    of the phase's start time (:func:`phase_start_bounds`): a gust that does not blow
    at the phase's start, before or after the set, or a wind table that is calm before
    and after, changes no air velocity there (without them, any such set is refused)."""
    added = [b for b in system.bodies if b.added_mass_model != "none"]
    if not added:
        return None
    names = path.split("[", 1)[0].split(".")
    geometric = [b for b in added if b.added_mass_model == "geometry"]
    tail = (
        "it would be an impulse the equations do not carry; change it for the whole run "
        f"(--set {path}=... or a $dispersion), or in the first phase"
    )
    if names[0] == "atmosphere" and names[-1] != "speed_of_sound" and geometric:
        return (
            f"the added mass of '{geometric[0].name}' (k rho D^3 from its inflated_diameter) "
            f"follows the density, so a phase setting '{path}' would change it at once: {tail}"
        )
    if names[0] in ("wind", "gust") or path == "planet.omega":
        how = ""
        if after is not None and start is not None and names[0] == "gust":
            jump = _gust_jump(system.wind.gust, after.wind.gust, start)
            if jump is None:
                return None
            how = f"; {jump}"
        elif after is not None and names[0] == "wind":
            if not _table_wind_changes(system.wind, after.wind):
                return None
        return (
            f"'{path}' would change at once the velocity of the air around "
            f"'{added[0].name}', which has added mass (the body would have to jump by "
            f"m_a / (m + m_a) of the air's change){how}; {tail}"
        )
    if path in ("planet.r_equator", "planet.r_polar") and (geometric or system.wind.blows):
        return (
            f"'{path}' moves every geodetic altitude at once, and with it the density and "
            f"wind that the added mass of '{added[0].name}' reads: {tail}"
        )
    # a canopy whose stages use cd * sref (one leaves its cds out): its fill fraction
    canopies = {c.body for c in system.canopies if any(st.cds is None for st in c.stages)}
    if len(names) == 2 and names[1] in ("cd", "sref") and names[0] in canopies:
        if any(b.name == names[0] for b in added):
            return (
                f"the added mass of canopy '{names[0]}' follows its fill fraction "
                f"CdS / CdS_full (its stages' drag area over cd * sref), which a phase "
                f"setting '{path}' would change at once: {tail}"
            )
    return None


def check_phase_added_mass(run) -> list[tuple[str, str]]:
    """Phases after the first whose ``set`` or ``fill`` would make a body's added mass
    (or the air velocity it moves through) jump: paths ``phase.<name>.set.<path>`` and
    ``phase.<name>.fill``.  At the first phase's start the model is set before the run
    begins, so no jump."""
    from posttraj.model import paths

    out: list[tuple[str, str]] = []
    system = run.system
    added = {b.name for b in system.bodies if b.added_mass_model != "none"}
    if not added:
        return out
    starts = phase_start_bounds(run)
    current = run
    for k, ph in enumerate(run.phases):
        try:  # the model each phase starts from: the sets before it applied in order
            after = paths.set_values(current, ph.set) if ph.set else current
        except paths.PathError:  # said by the phase's own check: refuse as before
            after = None
        if k > 0:
            for path, _value in ph.set:
                why = _added_mass_jump(
                    current.system,
                    path,
                    None if after is None else after.system,
                    starts[k],
                )
                if why:
                    out.append((f"phase.{ph.name}.set.{path}", why))
        if after is not None:
            current = after
    for ph in run.phases[1:]:
        for body in ph.fill:
            if body in added:
                out.append(
                    (
                        f"phase.{ph.name}.fill",
                        f"a fill of '{body}' starting at phase '{ph.name}' (not the first) "
                        "sets its inflated fraction to fill_initial_fraction at once, and its "
                        "added mass with it: an impulse the equations do not carry; fill it "
                        "in the first phase, or give it a $canopy with stages",
                    )
                )
    return out
