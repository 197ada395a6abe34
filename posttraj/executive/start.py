"""Check warnings about the run's start: events whose condition already holds at t0.

Each is ``(deck value path, message)``; ``posttraj check`` locates the path in the deck.
The start's values are the executive's own (:func:`posttraj.executive.run.start_events`:
the start as ``simulate`` builds it, the events evaluated by the compiled loop's code),
never a copy of the state or the geodetic conversion.
"""

from __future__ import annotations

from posttraj.executive.run import (
    start_distances,
    start_events,
    start_triggers,
    waits_for_crossing,
)
from posttraj.model.spec import EVENT_UNITS


def start_warnings(run) -> list[tuple[str, str]]:
    """Every warning of this module for ``run``."""
    return start_side_warnings(run) + trigger_start_warnings(run) + recontact_start_warnings(run)


def start_side_warnings(run) -> list[tuple[str, str]]:
    """(deck path, message) when the first phase ends on a crossing in one direction but
    its quantity starts on the side it crosses to (an altitude falling through a value
    above the start, a speed falling through one above it, a line taut at the start for a
    'taut' end): the phase ends only if the quantity first crosses back, else at t_max
    (MAX_TIME, a failure).  The start's values are the executive's own
    (``executive.run.start_events``).  A warning: a body can climb, a line can go slack.
    Not a line's way down ('slack', a 'tension' falling), which comes after its load."""
    ph = run.phases[0]
    end = ph.end
    if end.kind in ("time", "phase_time") or waits_for_crossing(end):
        return []
    try:
        values, _ = start_events(run, [end])
    except (ValueError, ArithmeticError):
        return []  # the start's own problems are check's errors
    if not values:
        return []  # the equilibrium points' solve failed at the start: the run says so
    g = values[0]
    rising = end.direction > 0 or end.kind == "taut"
    if not (g > 0 if rising else g < 0):
        return []
    tail = "else the run stops at t_max with status MAX_TIME (a failure)"
    if end.kind == "taut":
        return [
            (
                f"phase.{ph.name}.end",
                f"phase '{ph.name}' ends when line '{end.target}' comes taut, but it is already "
                f"taut at the start ({g:.3g} m past taut): it ends only if the line first goes "
                f"slack and comes taut again, {tail}",
            )
        ]
    value, now, who = end.value, end.value + g, end.target
    if end.kind == "altitude":
        way, past = ("rising", "falls below") if rising else ("falling", "climbs above")
        message = (
            f"phase '{ph.name}' ends on {who}'s altitude {way} through {value:g} m, but {who} "
            f"starts at {now:.6g} m, on the side it crosses to: it ends only if {who} first "
            f"{past} {value:g} m, {tail}"
        )
    else:
        unit = EVENT_UNITS.get(end.kind, "")
        quantity = {"speed": "air-relative speed"}.get(end.kind, end.kind.replace("_", " "))
        of = "line " if end.kind == "tension" else ""
        way, side, back = (
            ("rises", "above", "falls below") if rising else ("falls", "below", "rises above")
        )
        message = (
            f"phase '{ph.name}' ends when the {quantity} of {of}'{who}' {way} through "
            f"{value:g} {unit}, but it is already {now:.6g} {unit} at the start, {side} it (the "
            f"side it crosses to): it ends only if it first {back} {value:g} {unit}, {tail}"
        )
    return [(f"phase.{ph.name}.value", message)]


def trigger_start_warnings(run) -> list[tuple[str, str]]:
    """(deck path, message) for each canopy trigger (line stretch, disreef) whose condition
    already holds at the run's start (``executive.run.start_triggers``): the executive
    fires it at once when it is armed (docs/PHYSICS.md, Reefing), not at the crossing the
    deck describes, e.g. a disreef 'altitude' falling through 2990 m with the body at
    2980 m.  A warning: the deck may mean it."""
    if not run.system.canopies:
        return []  # no trigger to look at: the start is not built
    try:
        held, started = start_triggers(run)
    except (ValueError, ArithmeticError):
        return []  # the start's own problems are check's errors
    out = []
    canopies = {can.body: can for can in run.system.canopies}
    for body, k, g in held:
        can = canopies[body]
        stage = can.stages[k - 1]
        ev = can.line_stretch if k == 1 else stage.event
        what = "line stretch" if k == 1 else f"the disreef to stage '{stage.name}'"
        if ev.kind == "taut":
            now = f"line '{ev.target}' is already taut at the start ({g:.3g} m past taut)"
            when = f"when line '{ev.target}' comes taut"
        elif ev.kind == "time":
            now = f"the run starts at t = {ev.value + g:.6g} s, after it"
            when = (
                f"at t = {ev.value:.6g} s (an absolute time: {ev.value + (ev.value + g):.6g} "
                f"is {ev.value:.6g} s after the start)"
            )
        else:
            unit = EVENT_UNITS.get(ev.kind, "")
            way, side = ("rises", "above") if ev.direction > 0 else ("falls", "below")
            of = {"tension": "line ", "phase_time": ""}.get(ev.kind, "")
            who = f" of {of}'{ev.target}'" if ev.target else ""
            quantity = {"speed": "air-relative speed"}.get(ev.kind, ev.kind.replace("_", " "))
            threshold = f"{ev.value:.6g} {unit}".rstrip()
            when = f"when the {quantity}{who} {way} through {threshold}"
            now = f"it is already {ev.value + g:.6g} {unit} at the start, {side} {threshold}"
        over = "its time is past" if ev.kind == "time" else "its crossing is over"
        if (body, k) in started:
            then = "so it fires at once, at the run's start"
        else:
            armed = "at line stretch" if k == 2 else f"when stage '{can.stages[k - 2].name}' starts"
            then = f"so it fires as soon as it is armed ({armed})"
            if ev.kind != "time":
                then += " unless that changes first"
        if k == 1:
            path = f"canopy.{body}.stretch_{'line' if ev.kind == 'taut' else 'time'}"
        else:
            path = f"canopy.{body}.{stage.name}.{'disreef' if ev.kind == 'taut' else 'value'}"
        out.append(
            (
                path,
                f"canopy '{body}': {what} comes {when}, but {now}: {over}, "
                f"{then} (a trigger that holds when armed fires at once; docs/PHYSICS.md, "
                "Reefing)",
            )
        )
    return out


def recontact_start_warnings(run) -> list[tuple[str, str]]:
    """(deck path, message) for each recontact whose bodies start closer than its distance:
    its event is their distance falling below it, so the contact they start in is never
    logged, and a later one only after they first separate beyond it."""
    if not run.system.recontacts:
        return []
    try:
        distances = start_distances(run)
    except (ValueError, ArithmeticError):
        return []  # the start's own problems are check's errors
    out = []
    for rc in run.system.recontacts:
        d = distances[rc.name]
        if d < rc.distance * (1.0 - 1e-9):  # not a start at the distance (earth_droptest's)
            out.append(
                (
                    f"recontact.{rc.name}.distance",
                    f"recontact '{rc.name}': '{rc.body_a}' and '{rc.body_b}' start {d:.6g} m "
                    f"apart, within its distance {rc.distance:g} m: its event is their distance "
                    f"falling below {rc.distance:g} m, so the contact they start in is not "
                    "logged, and a later one only once they have first moved apart beyond it",
                )
            )
    return out
