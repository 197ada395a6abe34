"""Run products: trajectory and event parquet files, summary.json, manifest.

Only this package and ``cli.py`` write files.  Every file is written to a
temporary name and renamed, so an interrupted run never leaves half a file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from posttraj import __version__
from posttraj.io.atomic import write_text
from posttraj.io.parquet import write_table
from posttraj.model.system import line_load_roles

atomic_write_text = write_text  # the one atomic writer, posttraj.io.atomic


def file_meta(traj, deck_sha256: str | None = None, seed=None, extra: dict | None = None) -> dict:
    """The JSON stored under the parquet file metadata key ``posttraj``."""
    meta = dict(traj.meta)
    meta.update(
        version=__version__,
        deck_sha256=deck_sha256,
        seed=seed,
        status=traj.status.name,
        reason=traj.reason,
        partial=not traj.status.ok,
    )
    if extra:
        meta.update(extra)
    return meta


def write_trajectory(path, traj, deck_sha256=None, seed=None, extra=None) -> None:
    """``trajectory.parquet``: the time history with units/frames per column."""
    write_table(path, traj.columns, traj.units, file_meta(traj, deck_sha256, seed, extra))


def events_columns(traj) -> tuple[dict, dict]:
    ev = traj.events
    cols = {
        "time": np.array([e.time for e in ev], dtype=float),
        "event": np.array([e.event for e in ev], dtype=object).astype(str),
        "phase": np.array([e.phase for e in ev], dtype=object).astype(str),
        "target": np.array([e.target for e in ev], dtype=object).astype(str),
        "value": np.array([e.value for e in ev], dtype=float),
    }
    units = {
        "time": {"unit": "s", "description": "event time (located inside the step)"},
        "event": {"unit": "", "description": "event name, e.g. single_riser.taut, phase_end"},
        "phase": {"unit": "", "description": "phase in which the event happened"},
        "target": {"unit": "", "description": "line or body the event concerns, if any"},
        "value": {
            "unit": "SI of the criterion",
            "description": "criterion value (m, m/s, Pa, N, ...; docs/FORMATS.md)",
        },
    }
    return cols, units


def write_events(path, traj, deck_sha256=None, seed=None, extra=None) -> None:
    """``events.parquet``: time, event, phase, target, value."""
    cols, units = events_columns(traj)
    write_table(path, cols, units, file_meta(traj, deck_sha256, seed, extra))


def swing_angle_deg(traj, body: str) -> np.ndarray:
    """Angle [deg] between a 6DOF body's +x axis and the local vertical, per row."""
    cols = traj.columns
    if f"{body}.q_NB[0]" not in cols:
        return np.full(len(traj.time), np.nan)
    from posttraj.core.kinematics import dcm_NB_array

    q = np.column_stack([cols[f"{body}.q_NB[{i}]"] for i in range(4)])
    x_axis = dcm_NB_array(q)[:, :, 0]  # body +x in N
    lat = np.radians(cols[f"{body}.latitude"])
    lon = np.radians(cols[f"{body}.longitude"])
    omega = float(traj.meta.get("planet", {}).get("omega", 0.0))
    theta = lon + omega * traj.time  # P -> N rotation of the local up
    up = np.column_stack([np.cos(lat) * np.cos(theta), np.cos(lat) * np.sin(theta), np.sin(lat)])
    cosang = np.clip(np.sum(x_axis * up, axis=1), -1.0, 1.0)
    return np.degrees(np.arccos(cosang))


TOUCHDOWN_KEYS = (
    "body",
    "time",
    "vertical_speed",
    "horizontal_speed",
    "tilt_deg",
    "latitude_deg",
    "longitude_deg",
    "altitude",
    "drift_east",
    "drift_north",
    "drift",
)


def canopy_summary(traj) -> dict:
    """Per canopy body (shape 'canopy' or a canopy model): its load, the sum of the
    tensions of the lines attached to it [N] (not a line from a canopy upstream of it, a
    drogue on a main: ``model.system.line_load_roles``) (peak and its time from every step and
    event, as the line peaks; final), its share of the total load of all canopies at the
    total's peak (every step) and at the last row (steady descent), the peak drag force
    [N] (every step) and its canopy events (line stretch, disreefs) [s]; and the total's
    peak and final load.  A trajectory without true peaks (one read back from rows)
    gives the rows' maxima instead."""
    cols = traj.columns
    t = traj.time
    bodies = traj.meta.get("bodies", [])
    names = [b["name"] for b in bodies if b.get("shape") == "canopy" or f"{b['name']}.cds" in cols]
    if not names or not len(t):
        return {}
    meta_lines = traj.meta.get("lines", [])
    roles = line_load_roles(
        set(names), [b["name"] for b in bodies], [(ln["end_a"], ln["end_b"]) for ln in meta_lines]
    )
    loads = {}
    total: np.ndarray = np.zeros(len(t))
    for name in names:
        lines = []  # (line, counts in the total): as core.integrate._line_load
        for ln, (ra, rb, rt) in zip(meta_lines, roles, strict=True):
            on_a = ln["end_a"].partition(".")[0] == name
            on_b = ln["end_b"].partition(".")[0] == name
            if (on_a and ra) or (on_b and rb):
                lines.append((ln["name"], rt))
        loads[name] = sum((cols[f"{ln}.tension"] for ln, _ in lines), np.zeros(len(t)))
        total = total + sum((cols[f"{ln}.tension"] for ln, rt in lines if rt), np.zeros(len(t)))
    i_peak = int(np.argmax(total))
    peaks = getattr(traj, "peaks", None)
    true_total = getattr(peaks, "canopy_load", None)
    at_peak = getattr(peaks, "canopy_load_at_peak", {}) if true_total else {}
    true_load = getattr(peaks, "line_load", {})
    true_drag = getattr(peaks, "drag", {})

    def ratio(a, b):
        return float(a / b) if b > 0 else None

    out = {}
    for name in names:
        load = loads[name]
        i = int(np.argmax(load))
        # every accepted step and event (Peaks); the rows only bound it from below
        p = true_load.get(name)
        rec = {
            "peak_load": float(p.value) if p else float(load[i]),
            "peak_load_time": float(p.time) if p else float(t[i]),
            "final_load": float(load[-1]),
            "load_share_at_total_peak": ratio(at_peak[name], true_total.value)
            if true_total and name in at_peak
            else ratio(load[i_peak], total[i_peak]),
            "load_share_final": ratio(load[-1], total[-1]),
        }
        if f"{name}.drag" in cols:
            d = true_drag.get(name)
            j = int(np.argmax(cols[f"{name}.drag"]))
            rec["peak_drag"] = float(d.value) if d else float(cols[f"{name}.drag"][j])
            rec["peak_drag_time"] = float(d.time) if d else float(t[j])
            stretch = [e.time for e in traj.events if e.event == f"{name}.line_stretch"]
            rec["line_stretch_time"] = stretch[0] if stretch else None
            rec["disreef_times"] = {
                e.target: e.time for e in traj.events if e.event == f"{name}.disreef"
            }
        out[name] = rec
    out["total"] = {
        "peak_load": float(true_total.value) if true_total else float(total[i_peak]),
        "peak_load_time": float(true_total.time) if true_total else float(t[i_peak]),
        "final_load": float(total[-1]),
    }
    return out


def summarize(traj) -> dict:
    """Summary metrics of one run (JSON-able; SI, angles in degrees as named)."""
    cols = traj.columns
    t = traj.time
    out: dict = {
        "status": traj.status.name,
        "reason": traj.reason,
        "t_final": float(t[-1]) if len(t) else None,
    }
    peaks = traj.peaks  # true peaks: every accepted step and event, not only output rows
    lines = {}
    for ln in traj.meta.get("lines", []):
        name = ln["name"]
        T = cols[f"{name}.tension"]
        if len(T):
            peak = peaks.tension.get(name)
            if peak is None:  # no accepted point (a run failing at its start)
                i = int(np.argmax(T))
                peak_value, peak_time = float(T[i]), float(t[i])
            else:
                peak_value, peak_time = peak.value, peak.time
            lines[name] = {
                "peak_tension": peak_value,
                "peak_tension_time": peak_time,
                "final_tension": float(T[-1]),
            }
    out["lines"] = lines
    bodies = {}
    for b in traj.meta.get("bodies", []):
        name = b["name"]
        if not len(t):
            continue
        rec: dict[str, Any] = {
            "final_altitude": float(cols[f"{name}.altitude"][-1]),
            "final_speed": float(cols[f"{name}.speed"][-1]),
            "final_latitude_deg": float(cols[f"{name}.latitude"][-1]),
            "final_longitude_deg": float(cols[f"{name}.longitude"][-1]),
        }
        if b.get("dof") == 6:
            # at every accepted step and event (Peaks.swing, Peaks.alpha_total), so
            # neither depends on output_dt nor on the rows kept; the rows' only for a
            # run without an accepted point (failed at its start)
            swing = peaks.swing.get(name)
            if swing is not None:
                rec["max_swing_deg"] = float(np.degrees(swing.value))
            else:
                rec["max_swing_deg"] = float(np.nanmax(swing_angle_deg(traj, name)))
            alpha = peaks.alpha_total.get(name)
            column = cols.get(f"{name}.alpha_total")
            if alpha is not None:
                rec["max_alpha_total_deg"] = float(np.degrees(alpha.value))
                rec["max_alpha_total_time"] = alpha.time
            elif column is not None and np.any(np.isfinite(column)):
                i = int(np.nanargmax(column))
                rec["max_alpha_total_deg"] = float(np.degrees(column[i]))
                rec["max_alpha_total_time"] = float(t[i])
        acc = peaks.acceleration.get(name)
        qbar = peaks.dynamic_pressure.get(name)
        rec["peak_acceleration"] = acc.value if acc else None
        rec["peak_acceleration_time"] = acc.time if acc else None
        rec["peak_g_load"] = peaks.g_load(name) if acc else None
        rec["peak_dynamic_pressure"] = qbar.value if qbar else None
        rec["peak_dynamic_pressure_time"] = qbar.time if qbar else None
        bodies[name] = rec
    out["bodies"] = bodies
    out["warnings"] = list(traj.warnings)
    td = traj.touchdown  # the same keys always (null without a touchdown): stable columns
    out["touchdown"] = {
        key: (getattr(td, key) if td is not None else None) for key in TOUCHDOWN_KEYS
    }
    canopies = canopy_summary(traj)
    if canopies:
        out["canopies"] = canopies
    final = {}
    if len(t):
        for b in traj.meta.get("bodies", []):
            name = b["name"]
            blocks = (
                ("r_BN_N", "v_BN_N", "q_NB", "omega_BN_B")
                if b.get("dof") == 6
                else ("r_BN_N", "v_BN_N")
            )
            final[name] = {
                blk: [
                    float(cols[f"{name}.{blk}[{i}]"][-1]) for i in range(4 if blk == "q_NB" else 3)
                ]
                for blk in blocks
            }
        for c in traj.meta.get("confluences", []):
            final[c["name"]] = {
                "r_CN_N": [float(cols[f"{c['name']}.r_CN_N[{i}]"][-1]) for i in range(3)]
            }
    out["final_state"] = final  # N frame, SI (q_NB scalar first)
    out["events"] = [
        {"time": e.time, "event": e.event, "phase": e.phase, "target": e.target}
        for e in traj.events
    ]
    first: dict[str, float] = {}
    for e in traj.events:
        first.setdefault(e.event, e.time)
    out["first_event_times"] = first
    st = dict(traj.stats)
    if st.get("steps"):
        st["ep_iterations_mean"] = st["ep_iterations"] / st["steps"]
    out["solver"] = st
    return out


def json_safe(obj, path: str = "", nulls: dict | None = None):
    """``obj`` with every NaN/inf float replaced by None (strict JSON has neither);
    ``nulls`` collects the dotted path of each replaced value and what it was."""
    if isinstance(obj, dict):
        return {k: json_safe(v, f"{path}.{k}" if path else str(k), nulls) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v, f"{path}[{i}]", nulls) for i, v in enumerate(obj)]
    if isinstance(obj, float | np.floating):
        x = float(obj)
        if not np.isfinite(x):
            if nulls is not None:
                nulls[path] = repr(x)
            return None
        return x
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def write_summary(path, summary: dict) -> None:
    """``summary.json``: strict JSON. A value that is not finite (a failed run's NaN state,
    an infinite residual) is written as null, and ``null_values`` maps its path to what it
    was and why."""
    nulls: dict[str, str] = {}
    clean = json_safe(summary, nulls=nulls)
    if nulls:
        why = f"not finite in a run that ended {summary.get('status')}"
        clean["null_values"] = {k: f"{v} ({why})" for k, v in nulls.items()}
    atomic_write_text(path, json.dumps(clean, indent=2, allow_nan=False) + "\n")


def write_run(
    outdir,
    traj,
    *,
    deck_text: str | None = None,
    deck_name: str = "deck.deck",
    deck_sha256: str | None = None,
    seed=None,
    plots: bool = True,
    extra: dict | None = None,
    trace: dict | None = None,
) -> dict:
    """Write every product of one run into ``outdir``; returns the summary dict.

    ``deck_sha256`` is the hash of ``deck_text``, the deck written beside the results;
    ``trace`` (the source deck's path and hash, the overrides, the tables copied) goes
    into summary.json and the parquet metadata. ``summary.json`` is written last (with
    ``extra`` merged in), so its presence means the other products are complete.
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    trace = dict(trace or {})
    write_trajectory(outdir / "trajectory.parquet", traj, deck_sha256, seed, trace)
    write_events(outdir / "events.parquet", traj, deck_sha256, seed, trace)
    if deck_text is not None:
        atomic_write_text(outdir / deck_name, deck_text)
    summary = summarize(traj)
    summary.update(
        version=__version__,
        deck=deck_name if deck_text is not None else None,
        deck_sha256=deck_sha256,
        seed=seed,
        partial=not traj.status.ok,
        **trace,
    )
    if plots and len(traj.time):
        from posttraj.io.plots import plot_run

        try:
            summary["plots"] = plot_run(traj, outdir, deck_name=Path(deck_name).stem)
        except Exception as exc:  # noqa: BLE001  a figure must never cost the run's results
            import matplotlib.pyplot as plt

            plt.close("all")
            summary["plots"] = sorted(p.name for p in outdir.glob("*.png"))
            summary["warnings"] = [
                *summary.get("warnings", []),
                f"the plots failed ({type(exc).__name__}: {exc}); every other product is "
                "complete (plot again with a fixed posttraj, or read the parquet files)",
            ]
    summary.update(extra or {})
    write_summary(outdir / "summary.json", summary)
    return summary
