"""Step-size verification: rerun a deck at half its steps and estimate each peak's error.

``verify_dt(run, traj)`` reruns ``run`` with every fixed step (the run's ``dt`` and each
phase's) halved, and for each peak of the run (every line's tension, every body's dynamic
pressure and acceleration, the true peaks of ``Trajectory.peaks``) reports the change
``P(dt/2) - P(dt)`` and the Richardson estimate of the error of ``P(dt)``::

    err(P(dt)) ~ (P(dt) - P(dt/2)) 2^p / (2^p - 1),   p = 2

with p = 2, the order of the equilibrium-point damping rate (docs/PHYSICS.md; RK4 alone is
4th order, for which p = 2 overstates the error by 4/3 x 16/15, a safe side).  The change
itself is the tighter figure when the peaks are already converged; the estimate assumes
the run is in the asymptotic range, which a large relative change (> 10 %) says it is not.
"""

from __future__ import annotations

import dataclasses

import numpy as np

ORDER = 2  # the scheme's order in dt (docs/PHYSICS.md, damping rate 'bdf2')
# a peak that moves by more than this fraction at dt/2 is not resolved by the step: the run
# is outside the asymptotic range (the Richardson estimate does not hold either), and
# `posttraj run --verify-dt` says so as a warning (WARN, not OK)
UNRESOLVED_CHANGE = 0.10


def halve_steps(run):
    """``run`` (a RunSpec) with its dt and every phase's dt halved (output grid unchanged)."""
    phases = tuple(dataclasses.replace(ph, dt=ph.dt / 2 if ph.dt else None) for ph in run.phases)
    return dataclasses.replace(run, dt=run.dt / 2, phases=phases)


def peaks(traj) -> dict[str, tuple[float, float]]:
    """Peaks of a trajectory: name -> (value, time [s]) for every line's tension [N],
    every body's dynamic pressure [Pa] and acceleration [m/s^2] (non-gravitational specific
    force; true peaks only: no output column holds it).

    These are the run's true peaks (``traj.peaks``: every accepted step and located
    event), the figures summary.json reports, so the change is that of the reported
    peak whatever ``output_dt``; a trajectory without them (read back from a file)
    falls back to its output rows."""
    true = getattr(traj, "peaks", None)
    if true is not None and (true.tension or true.dynamic_pressure):
        out = {f"{k}.tension": (p.value, p.time) for k, p in true.tension.items()}
        out.update(
            {f"{k}.dynamic_pressure": (p.value, p.time) for k, p in true.dynamic_pressure.items()}
        )
        out.update(
            {
                f"{k}.acceleration": (p.value, p.time)
                for k, p in true.acceleration.items()
                if np.isfinite(p.value)
            }
        )
        return out
    out = {}
    t = traj.time
    if not len(t):
        return out
    for ln in traj.meta.get("lines", []):
        col = f"{ln['name']}.tension"
        if col in traj.columns:
            i = int(np.argmax(traj.columns[col]))
            out[col] = (float(traj.columns[col][i]), float(t[i]))
    for b in traj.meta.get("bodies", []):
        col = f"{b['name']}.dynamic_pressure"
        if col in traj.columns:
            x = traj.columns[col]
            if np.all(np.isnan(x)):
                continue
            i = int(np.nanargmax(x))
            out[col] = (float(x[i]), float(t[i]))
    return out


def compare(coarse: dict, fine: dict, order: int = ORDER) -> dict:
    """Per peak: value at dt and dt/2, their change (absolute, relative) and the Richardson
    error estimate of the dt value (JSON-able)."""
    factor = 2.0**order / (2.0**order - 1.0)
    out = {}
    for name, (p, t) in coarse.items():
        if name not in fine:
            continue
        q, tq = fine[name]
        change = q - p
        scale = max(abs(p), abs(q))
        out[name] = {
            "peak": p,
            "peak_time": t,
            "peak_half_dt": q,
            "peak_time_half_dt": tq,
            "change": change,
            "change_rel": change / scale if scale > 0 else 0.0,
            "error_estimate": abs(change) * factor,
            "error_estimate_rel": abs(change) * factor / scale if scale > 0 else 0.0,
        }
    return out


def verify_dt(run, traj, simulate=None) -> dict:
    """Rerun ``run`` at dt/2 and compare its peaks with ``traj``'s (``run``'s trajectory).

    Returns {"dt_halved": True, "order_assumed": p, "status_half_dt": ..., "peaks": {...},
    "worst": {name, error_estimate_rel}}; the half-step run's failure is reported, never
    raised."""
    if simulate is None:
        from posttraj.executive.run import simulate
    fine = simulate(halve_steps(run))
    res = {
        "order_assumed": ORDER,
        "dt": run.dt,
        "status_half_dt": fine.status.name,
        "reason_half_dt": fine.reason,
        "peaks": compare(peaks(traj), peaks(fine)) if fine.status.ok else {},
    }
    if res["peaks"]:
        name = max(res["peaks"], key=lambda k: res["peaks"][k]["error_estimate_rel"])
        res["worst"] = {"name": name, **res["peaks"][name]}
    return res


def unresolved_warning(result: dict) -> str | None:
    """A warning for ``verify_dt``'s ``result`` when a peak moved by more than
    ``UNRESOLVED_CHANGE`` at dt/2 (the worst one named), else None."""
    bad = {
        k: v for k, v in result.get("peaks", {}).items() if abs(v["change_rel"]) > UNRESOLVED_CHANGE
    }
    if not bad:
        return None
    name = max(bad, key=lambda k: abs(bad[k]["change_rel"]))
    rec = bad[name]
    more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
    return (
        f"verify-dt: the peak {name} moved {100 * rec['change_rel']:+.1f} % at dt/2 "
        f"({rec['peak']:.6g} -> {rec['peak_half_dt']:.6g}){more}: the step does not resolve "
        f"it (more than {100 * UNRESOLVED_CHANGE:.0f} %, outside the asymptotic range); "
        f"reduce dt"
    )
