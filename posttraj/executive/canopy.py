"""Canopy stages during a run: line stretch, reefed inflation, disreef, deployment.

A canopy's stages (``model.spec.Canopy``) start at events, not at phase starts:
stage 1 at line stretch, each later stage (a disreef) a delay after line stretch or
at an event of its own.  The executive arms the next stage's trigger as an extra
terminal event (or a stop time, for timers) of the compiled phase loop; when it
fires, :func:`start_stage` records the start time, the fill time (given, or fill
distance / speed then) and the drag area the inflation starts from in
``PhaseModel.canopy_state``, new parameters are built and integration restarts at
that instant.  The state belongs to the run: phase changes carry it over as it is.

Event names: ``<body>.line_stretch`` (value: the canopy body's air-relative speed
[m/s]), ``<body>.disreef`` (target: the stage's name, value: its drag area [m^2]),
``<body>.inflated`` (the stage's fill time is over; value: drag area [m^2]),
``<name>`` of a ``Recontact`` (value: the distance threshold [m]).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from posttraj.core.canopy import canopy_cds
from posttraj.core.rhs import air_velocity_N, body_dcms
from posttraj.executive.result import EventRecord
from posttraj.model.spec import EVENT_UNITS, Event, System
from posttraj.model.system import PhaseModel, stage_cds


@dataclass(frozen=True)
class Armed:
    """A pending canopy trigger: stage ``stage`` of the canopy on ``body`` starts at
    ``time`` [s] (a timer; nan if ``event`` decides), or the end of the fill of a started
    stage is marked at ``time`` (``marker`` True)."""

    body: str
    stage: int
    time: float
    event: Event | None = None
    marker: bool = False


def _started(state, body):
    return {k: (t0, tf, frm) for b, k, t0, tf, frm in state if b == body}


def armed(system: System, state, t_run0: float, marked: frozenset) -> list[Armed]:
    """The triggers pending after the stages in ``state`` have started."""
    out = []
    for can in system.canopies:
        started = _started(state, can.body)
        nxt = max(started, default=0) + 1
        if started:
            k = max(started)
            t0, tf, _ = started[k]
            if tf > 0.0 and (can.body, k) not in marked:
                out.append(Armed(can.body, k, t0 + tf, marker=True))
        if nxt > len(can.stages):
            continue
        if nxt == 1:
            ev = can.line_stretch
            if ev is None:
                out.append(Armed(can.body, 1, t_run0))
            elif ev.kind == "time":
                out.append(Armed(can.body, 1, float(ev.value)))
            else:
                out.append(Armed(can.body, 1, math.nan, ev))
            continue
        stage = can.stages[nxt - 1]
        if stage.delay is not None:
            out.append(Armed(can.body, nxt, started[1][0] + float(stage.delay)))
        elif stage.event is None:  # checks.py: a later stage has a delay or an event
            raise ValueError(f"stage {stage.name!r} of canopy {can.body!r} has no delay or event")
        elif stage.event.kind == "time":
            out.append(Armed(can.body, nxt, float(stage.event.value)))
        else:
            out.append(Armed(can.body, nxt, math.nan, stage.event))
    return out


def start_stage(pm: PhaseModel, P, t: float, y: np.ndarray, trig: Armed, phase: str):
    """(new PhaseModel, [EventRecord]) once ``trig`` fired at t (state y, params P)."""
    system = pm.system
    can = next(c for c in system.canopies if c.body == trig.body)
    names = [b.name for b in system.bodies]
    i = names.index(can.body)
    stage = can.stages[trig.stage - 1]
    if trig.marker:
        cds = stage_cds(system, can.body, stage)
        return pm, [EventRecord(t, f"{can.body}.inflated", phase, stage.name, cds)]
    o = int(P.body_offset[i])
    v_air, _alt = air_velocity_N(y[o : o + 3].copy(), y[o + 3 : o + 6].copy(), t, P)
    speed = float(np.sqrt(np.sum(v_air * v_air)))
    inf = stage.inflation
    if inf.law == "instant":
        t_fill = 0.0
    elif inf.fill_time > 0.0:
        t_fill = float(inf.fill_time)
    else:  # constant fill distance n_fill D0: t_fill = n_fill D0 / V
        t_fill = float(inf.fill_distance) / speed if speed > 0.0 else math.inf
    cds_from = float(canopy_cds(t, P, i))
    state = pm.canopy_state + ((can.body, trig.stage, t, t_fill, cds_from),)
    records = []
    if trig.stage == 1:
        records.append(EventRecord(t, f"{can.body}.line_stretch", phase, can.body, speed))
    else:
        records.append(
            EventRecord(
                t, f"{can.body}.disreef", phase, stage.name, stage_cds(system, can.body, stage)
            )
        )
    if t_fill == 0.0:
        records.append(
            EventRecord(
                t, f"{can.body}.inflated", phase, stage.name, stage_cds(system, can.body, stage)
            )
        )
    return dataclasses.replace(pm, canopy_state=state), records


def never_filling(pm: PhaseModel) -> tuple[str, ...]:
    """Warnings for the canopy stages of ``pm`` (a run's last model) that started at zero
    air-relative speed with a fill_distance law: their fill time n_fill D0 / V is
    infinite, so they never filled (the drag area stayed where the stage started)."""
    out = []
    for body, k, t0, t_fill, _cds in pm.canopy_state:
        if math.isinf(t_fill):
            can = next(c for c in pm.system.canopies if c.body == body)
            out.append(
                f"stage '{can.stages[k - 1].name}' of canopy '{body}' started at t = {t0:.6f} s "
                "at zero air-relative speed: its fill time fill_distance / V is infinite and "
                "it never filled (give fill_time for a start from rest)"
            )
    return tuple(out)


def _trigger_text(can, stage) -> str:
    if stage is None:  # line stretch
        ev = can.line_stretch
        if ev is None:
            return "at the run's start"
        if ev.kind == "taut":
            return f"when line '{ev.target}' comes taut"
        return f"at t = {ev.value!r} s"
    if stage.delay is not None:
        return f"{stage.delay!r} s after line stretch"
    ev = stage.event
    if ev.kind in ("taut", "slack"):
        return f"when line '{ev.target}' goes {ev.kind}"
    way = {1: " rising", -1: " falling"}.get(ev.direction, "")
    on = f" of '{ev.target}'" if ev.target else ""
    if ev.kind in ("time", "phase_time"):
        return f"at {ev.kind.replace('_', ' ')} {ev.value!r} s"
    return (
        f"at its {ev.kind.replace('_', ' ')}{on}{way} through {ev.value!r} "
        f"{EVENT_UNITS.get(ev.kind, '')}"
    ).rstrip()


def stages_never_started(pm: PhaseModel) -> tuple[str, ...]:
    """Warnings for the canopies of ``pm`` (a run's last model) that ended the run before
    their last stage: a run that ends well with its canopy still bagged or reefed (a
    disreef event that never came) is told so, not only by an empty ``disreef_times``."""
    out = []
    for can in pm.system.canopies:
        started = [k for b, k, *_ in pm.canopy_state if b == can.body]
        n = max(started, default=0)
        if n >= len(can.stages):
            continue
        if n == 0:
            out.append(
                f"canopy '{can.body}' never reached line stretch ({_trigger_text(can, None)}): "
                "it flew the whole run at its cds_initial"
            )
            continue
        nxt = can.stages[n]
        out.append(
            f"canopy '{can.body}' ended the run in stage '{can.stages[n - 1].name}' ({n} of "
            f"{len(can.stages)}): stage '{nxt.name}' never started ({_trigger_text(can, nxt)})"
        )
    return tuple(out)


def apply_deployments(system: System, P, y: np.ndarray) -> np.ndarray:
    """Initial state with every deployed bag's velocity set to its vehicle's plus the
    ejection velocity (``speed`` along ``direction_B`` of the vehicle's B frame)."""
    if not system.deployments:
        return y
    y = y.copy()
    names = [b.name for b in system.bodies]
    dcms = body_dcms(y, P.body_i)
    for dep in system.deployments:
        iv, ib = names.index(dep.vehicle), names.index(dep.bag)
        ov, ob = int(P.body_offset[iv]), int(P.body_offset[ib])
        d = np.asarray(dep.direction_B, dtype=float)
        d = d / np.max(np.abs(d))  # first to O(1): the norm of (1e300, 0, 0) overflows
        d = dcms[iv] @ (d / np.linalg.norm(d))
        y[ob + 3 : ob + 6] = y[ov + 3 : ov + 6] + dep.speed * d
    return y
