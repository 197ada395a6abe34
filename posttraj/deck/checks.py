"""Physical plausibility of a whole RunSpec (phases, initial state) for the deck validator."""

from __future__ import annotations

import math

from posttraj.model import paths
from posttraj.model.checks import (  # noqa: F401
    GUST_STEPS,
    _finite,
    check_phase_added_mass,
    check_run_choices,
    check_system,
    inertia_problem,
    never_reached,
)
from posttraj.model.plausibility import implausible_values
from posttraj.model.spec import RunSpec
from posttraj.model.stability import initial_load_problems, stability_problems


def check_run(run: RunSpec, estimates: bool = True) -> list[tuple[str, str]]:
    """Every physical problem of a run, including those a phase's ``set`` would create;
    ``estimates=False`` leaves out the step-stability and initial-load estimates (the
    values alone: what a dispersion's bounds are checked with)."""
    out = check_system(run.system)
    out.extend(check_run_choices(run))
    out.extend(check_phase_added_mass(run))
    for name in ("t_max", "dt", "output_dt"):
        v = getattr(run, name)
        if not (_finite(v) and v > 0):
            out.append((f"run.{name}", f"{name} must be > 0, not {v!r} s"))
    out.extend(check_times(run))
    bodies = {bi.name: bi for bi in run.initial.bodies}
    ground = run.ground_altitude if _finite(run.ground_altitude) else 0.0
    for bi in run.initial.bodies:
        if bi.relative_to is None:
            if not bi.altitude >= 0:
                out.append(
                    (
                        f"initial.{bi.name}.altitude",
                        f"initial altitude of '{bi.name}' is {bi.altitude!r} m: below the surface",
                    )
                )
            elif not bi.altitude >= ground:
                out.append(
                    (
                        f"initial.{bi.name}.altitude",
                        f"initial altitude of '{bi.name}' is {bi.altitude!r} m: below the "
                        f"ground (run.ground_altitude = {ground!r} m); a body must start at "
                        "or above the ground",
                    )
                )
            if not -math.pi / 2 <= bi.latitude <= math.pi / 2:
                out.append(
                    (
                        f"initial.{bi.name}.latitude",
                        f"latitude of '{bi.name}' must be within +-90 deg",
                    )
                )
        else:
            alt = _altitude_of(bi, bodies)
            if alt is not None and alt < 0:
                out.append(
                    (
                        f"initial.{bi.name}.offset_enu",
                        f"initial position of '{bi.name}' is {-alt:.6g} m below the surface",
                    )
                )
            elif alt is not None and alt < ground:
                out.append(
                    (
                        f"initial.{bi.name}.offset_enu",
                        f"initial position of '{bi.name}' is {ground - alt:.6g} m below the "
                        f"ground (run.ground_altitude = {ground!r} m); a body must start at "
                        "or above the ground",
                    )
                )
    seen = {p for p, _ in out}
    current = run
    for ph in run.phases:
        pre = f"phase.{ph.name}."
        for name in ("dt", "output_dt"):
            v = getattr(ph, name)
            if v is not None and not (_finite(v) and v > 0):
                out.append((pre + name, f"{name} of phase '{ph.name}' must be > 0, not {v!r} s"))
        if not ph.fill_time >= 0:
            out.append((pre + "fill_time", f"fill_time must be >= 0, not {ph.fill_time!r} s"))
        if ph.fill and not ph.fill_time > 0:
            out.append(
                (
                    pre + "fill_time",
                    f"fill_time must be > 0 when fill is given, not {ph.fill_time!r} s",
                )
            )
        if not 0 <= ph.fill_initial_fraction <= 1:
            out.append(
                (
                    pre + "fill_initial_fraction",
                    f"fill_initial_fraction must be within [0, 1], not {ph.fill_initial_fraction!r}",
                )
            )
        if (
            ph.end.kind in ("time", "phase_time")
            and ph.end.kind == "phase_time"
            and not ph.end.value > 0
        ):
            out.append((pre + "value", f"phase_time of phase '{ph.name}' must be > 0"))
        never = never_reached(ph.end)
        if never:
            out.append(
                (
                    pre + "value",
                    f"phase '{ph.name}' would never end: {never} (the run would go on to t_max)",
                )
            )
        if ph.set:
            current = paths.set_values(current, ph.set)
            for path, msg in check_system(current.system):
                if path not in seen:
                    seen.add(path)
                    out.append((pre + "set", f"after phase '{ph.name}' sets its values: {msg}"))
            if ph is run.phases[0]:
                out.extend(_point_mass_initials(current, pre + "set"))
    if not out and estimates:  # the estimates below need a physically possible model
        import numpy as np

        for estimate in (stability_problems, initial_load_problems):
            # estimates of a model whose values are absurd (the value checks name them)
            # may overflow: no estimate then, never a traceback
            with np.errstate(all="ignore"):
                try:
                    out.extend(estimate(run))
                except (ArithmeticError, ValueError, np.linalg.LinAlgError):
                    pass
    return out


def run_warnings(run: RunSpec) -> list[tuple[str, str]]:
    """Possible but implausible values of a run (:mod:`posttraj.model.plausibility`),
    including those a phase's ``set`` brings (located at that ``set``)."""
    ground = run.ground_altitude if _finite(run.ground_altitude) else 0.0
    out = implausible_values(run.system, ground)
    seen = {p for p, _ in out}
    current = run
    for ph in run.phases:
        if not ph.set:
            continue
        current = paths.set_values(current, ph.set)
        for path, msg in implausible_values(current.system, ground):
            if path not in seen:
                seen.add(path)
                out.append(
                    (f"phase.{ph.name}.set", f"after phase '{ph.name}' sets its values: {msg}")
                )
    return out


def unused_confluence_initials(run: RunSpec, dispersed=()) -> list[str]:
    """Confluences with an $initial that no run reads: equilibrium points in the deck and
    at the start (after the first phase's ``set``; the point is solved from its lines,
    and a later switch to a point mass starts from the solved point), whose model no
    dispersion among the targets ``dispersed`` chooses."""
    start = paths.set_values(run, run.phases[0].set) if run.phases and run.phases[0].set else run
    pm = {c.name for s in (run, start) for c in s.system.confluences if c.model == "point_mass"}
    return [
        ci.name
        for ci in run.initial.confluences
        if ci.name not in pm and f"{ci.name}.model" not in set(dispersed)
    ]


def _point_mass_initials(run: RunSpec, where: str) -> list[tuple[str, str]]:
    """A confluence the first phase makes a point mass needs an $initial (its state)."""
    have = {ci.name for ci in run.initial.confluences}
    return [
        (
            where,
            f"the first phase makes '{c.name}' a point mass, which needs an $initial group "
            f"(confluence = '{c.name}', relative_to = '<body>', offset_enu = ...)",
        )
        for c in run.system.confluences
        if c.model == "point_mass" and c.name not in have
    ]


MIN_DT = 1e-9  # s; also at least 2^-40 of the largest time (~1e-12 relative)
MAX_OUTPUT_ROWS = 5_000_000  # rows a run may write (~ 8 bytes x columns each)


def _min_step(run: RunSpec) -> float:
    scale = max(1.0, abs(run.initial.time), abs(run.t_max) if _finite(run.t_max) else 1.0)
    return max(MIN_DT, scale * 2.0**-40)


def check_times(run: RunSpec) -> list[tuple[str, str]]:
    """Start, end, steps and output rows of a run (issue 9 items 1 and 3)."""
    out: list[tuple[str, str]] = []
    t0, t_max = run.initial.time, run.t_max
    if not (_finite(t0) and _finite(t_max) and t_max > 0):
        return out
    if not t0 < t_max:
        out.append(("initial.time", f"t_start = {t0!r} s is not before t_max = {t_max!r} s"))
        return out
    for can in run.system.canopies:
        ls = can.line_stretch
        if ls is not None and ls.kind == "time" and _finite(ls.value) and not ls.value >= t0:
            out.append(
                (
                    f"canopy.{can.body}.stretch_time",
                    f"stretch_time = {ls.value!r} s of canopy '{can.body}' is before the run "
                    f"starts (t_start = {t0!r} s): it is an absolute time, as a phase's "
                    f"end = 'time' (write {t0 + ls.value!r} for {ls.value!r} s after the start)",
                )
            )
    gust = run.system.wind.gust
    if gust is not None and _finite(gust.start_time) and _finite(gust.duration):
        if gust.start_time + gust.duration <= t0:
            out.append(
                (
                    "gust.start_time",
                    f"the gust (t = {gust.start_time!r} to {gust.start_time + gust.duration!r} s) "
                    f"is over before the run starts (t_start = {t0!r} s), so no run feels it: "
                    f"start_time is an absolute time, as a phase's end = 'time' (write "
                    f"{t0 + gust.start_time!r} for {gust.start_time!r} s after the start)",
                )
            )
    small = _min_step(run)
    # the limit grows with the largest time (a float64 time resolves 2^-52 of itself): say
    # so, or "dt = 1e-07 s is below 9.09e-07 s" names no cause (t_max = 1e6 s)
    why = ""
    if small > MIN_DT:
        big = "t_max" if abs(t_max) >= abs(t0) else "t_start"
        why = (
            f" at times up to {big} = {max(abs(t_max), abs(t0)):g} s (a step must be at "
            f"least 2^-40 of the largest time; a t_max nearer the run's length lowers it)"
        )
    steps = [("run.", run.dt, run.output_dt)] + [
        (f"phase.{ph.name}.", ph.dt, ph.output_dt) for ph in run.phases
    ]
    for pre, dt, odt in steps:
        for name, v in (("dt", dt), ("output_dt", odt)):
            if v is not None and _finite(v) and 0 < v < small:
                out.append(
                    (
                        pre + name,
                        f"{name} = {v!r} s is below {small:.3g} s: time steps that small "
                        f"cannot be resolved{why} (use {name} >= {small:.3g} s)",
                    )
                )
    finest = min([run.dt, *(ph.dt for ph in run.phases if ph.dt is not None)])
    if gust is not None and _finite(gust.duration) and gust.duration > 0 and _finite(finest):
        if finest > gust.duration / GUST_STEPS:
            out.append(
                (
                    "gust.duration",
                    f"the gust lasts {gust.duration!r} s, but the finest step is {finest!r} s: "
                    f"the run would step over it (a step resolves a gust of at least "
                    f"{GUST_STEPS} steps); use dt <= {gust.duration / GUST_STEPS:.3g} s in "
                    f"the phases it spans, or a longer gust",
                )
            )
    if out:
        return out  # the row count below would only repeat it
    if run.dt > 0 and _finite(run.dt) and run.dt > t_max - t0:
        out.append(("run.dt", f"dt = {run.dt!r} s is longer than the whole run ({t_max - t0!r} s)"))
    # phases: a time end must lie after the phase can start; count the output rows
    t_lo = t0  # earliest time the phase can start
    odt = run.output_dt
    rows = 0.0
    for ph in run.phases:
        pre = f"phase.{ph.name}."
        odt = ph.output_dt if ph.output_dt is not None else odt
        end = ph.end
        if end.kind == "time":
            if not end.value > t_lo:
                start = "t_start" if t_lo == t0 else "the end of an earlier phase"
                out.append(
                    (
                        pre + "value",
                        f"phase '{ph.name}' ends at t = {end.value!r} s, before it starts "
                        f"(at t >= {t_lo!r} s, {start})",
                    )
                )
                return out
            span = min(end.value, t_max) - t_lo
            t_lo = end.value
        elif end.kind == "phase_time":
            span = min(end.value, t_max - t_lo) if end.value > 0 else 0.0
            t_lo += max(end.value, 0.0)
        else:
            span = t_max - t_lo
        if t_lo >= t_max:
            t_lo = t_max
        if _finite(odt) and odt > 0 and span > 0:
            rows += span / odt
    if rows > MAX_OUTPUT_ROWS:
        out.append(
            (
                "run.output_dt",
                f"output_dt would write up to {rows:.3g} rows (limit {MAX_OUTPUT_ROWS:,}) "
                f"over t = {t0!r} .. {t_max!r} s: raise output_dt or lower t_max",
            )
        )
    return out


def _altitude_of(bi, bodies, depth=0):
    """Approximate altitude of a relative_to body (offsets added along local up)."""
    if depth > len(bodies):
        return None
    if bi.relative_to is None:
        return bi.altitude
    base = bodies.get(bi.relative_to)
    if base is None:
        return None
    alt = _altitude_of(base, bodies, depth + 1)
    return None if alt is None else alt + bi.offset_enu[2]
