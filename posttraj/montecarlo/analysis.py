"""Analysis of a campaign folder: statistics, sensitivities, footprint, convergence.

Reads ``samples.parquet`` (one row per run: small) and, for the footprint heading, the
first row of ``nominal/trajectory.parquet``; never a run's trajectory (the envelope in
``posttraj.montecarlo.envelope`` reads those one file at a time).  The numbers come from
``posttraj.montecarlo.stats`` and ``posttraj.montecarlo.footprint``.

Which runs
    Statistics and correlations use the runs whose status is a success (``ok``, or
    ``landed`` where the engine records a touchdown); if there is none, every run with a
    finite value, and :attr:`CampaignData.over` says so.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from posttraj.montecarlo import footprint as fp
from posttraj.montecarlo import stats as st

GOOD_STATUSES = ("ok", "landed")
SKIP_COLUMNS = {"run_id", "seed", "status", "reason", "wall_time_s", "engine_time_s", "worker"}
SKIP_SUFFIXES = (".sha256", ".bytes")  # records of the run's files, not metrics

# suffix of a column -> description ({obj} is the line or body name)
_DESCRIPTIONS = {
    "peak_tension": "largest tension of line {obj} in the run",
    "peak_tension_time": "time of the largest tension of line {obj}",
    "final_tension": "tension of line {obj} at the end of the run",
    "final_altitude": "geodetic altitude of {obj} at the end of the run",
    "final_speed": "air-relative speed of {obj} at the end of the run",
    "final_latitude_deg": "geodetic latitude of {obj} at the end of the run",
    "final_longitude_deg": "longitude of {obj} at the end of the run",
    "max_swing_deg": "largest angle between {obj}'s +x axis and the local vertical (every step)",
    "max_alpha_total_deg": "largest total angle of attack of {obj} (every step; the "
    "alpha_total column's quantity, PHYSICS.md)",
    "max_alpha_total_time": "time of {obj}'s largest total angle of attack",
    "peak_acceleration": "largest non-gravitational acceleration of {obj} (every step)",
    "peak_acceleration_time": "time of {obj}'s largest acceleration",
    "peak_g_load": "largest g-load of {obj} (acceleration / standard gravity)",
    "peak_dynamic_pressure": "largest dynamic pressure on {obj} (every step)",
    "peak_dynamic_pressure_time": "time of {obj}'s largest dynamic pressure",
}
_TOUCHDOWN = {
    "time": "time of touchdown",
    "vertical_speed": "downward speed at touchdown (ground-relative)",
    "horizontal_speed": "speed over the ground at touchdown",
    "tilt_deg": "angle of the landing body's +x axis from the vertical at touchdown",
    "latitude_deg": "geodetic latitude of the touchdown point",
    "longitude_deg": "longitude of the touchdown point",
    "altitude": "geodetic altitude of the touchdown point",
    "drift_east": "east drift from the start to touchdown",
    "drift_north": "north drift from the start to touchdown",
    "drift": "horizontal drift from the start to touchdown",
}
_SOLVER = {
    "steps": "integration steps",
    "rhs_evals": "right-hand-side evaluations",
    "ep_iterations": "Newton iterations of the equilibrium point, total",
    "ep_iterations_max": "Newton iterations of the equilibrium point, most in one solve",
    "ep_iterations_mean": "Newton iterations of the equilibrium point per step",
    "ep_residual_max": "largest equilibrium-point force residual",
    "energy_excess_max": "instability guard: largest energy created, over the energy that "
    "flowed (<= 0 physically; 0.5 stops the run)",
}


@dataclass
class CampaignData:
    """A campaign folder read for analysis (immutable by convention)."""

    outdir: Path
    manifest: dict
    title: str
    seed: int | None
    lines: list[str]  # deck order
    bodies: list[str]  # deck order
    masses: dict[str, float]
    planet: dict  # r_equator, r_polar [m]
    run_ids: np.ndarray  # (n,) int, sorted
    status: list[str]
    reason: list[str]
    columns: dict[str, np.ndarray]  # numeric columns of samples.parquet, float (n,)
    units: dict[str, str]
    descriptions: dict[str, str]
    inputs: list[str]  # numeric dispersed inputs, "input.<path>" in deck order
    text_inputs: dict[str, list]  # non-numeric dispersed inputs (choices)
    text_columns: dict[str, list]  # other text columns (e.g. touchdown.body)
    metrics: list[str]  # deck order: lines, bodies, events, t_final, solver
    good: np.ndarray  # (n,) bool: rows used for statistics
    over: str  # which rows the statistics use, in words
    nominal: dict = field(default_factory=dict)  # metric -> value of the undispersed run
    nominal_start: dict = field(default_factory=dict)  # body -> (lat_deg, lon_deg, alt)

    @property
    def n(self) -> int:
        return int(self.run_ids.size)

    def values(self, name: str, good_only: bool = True) -> np.ndarray:
        v = self.columns[name]
        return v[self.good] if good_only else v


def _samples_table(outdir: Path):
    import pyarrow.parquet as pq

    from posttraj.io.campaign import read_rows

    main = outdir / "samples.parquet"
    if main.exists():
        return pq.read_table(main)
    t = read_rows(outdir)  # a campaign still running: its part files, one row per run
    if t is None:
        raise FileNotFoundError(f"{outdir}: no samples.parquet (not a Monte Carlo folder?)")
    return t


def _order_key(name: str, lines: list[str], bodies: list[str]) -> tuple:
    obj, _, rest = name.partition(".")
    if obj in lines:
        return (0, lines.index(obj), rest)
    if obj in bodies:
        return (1, bodies.index(obj), rest)
    if obj == "touchdown":
        return (2, 0, rest)
    if obj == "event_time":
        return (2, 1, rest)
    if obj == "solver":
        return (4, 0, rest)
    return (3, 0, name)


def describe_metric(name: str, field_description: str = "") -> str:
    """A sentence saying what a ``samples.parquet`` column is."""
    if field_description and not field_description.startswith(("normal", "uniform")):
        return field_description
    if name.startswith("input."):
        return f"dispersed input {name[6:]} (read back from the built run)"
    if name == "t_final":
        return "time at the end of the run"
    if name == "trajectory.rows":
        return "rows of the run's stored coarse trajectory (trajectories/ part files)"
    obj, _, rest = name.partition(".")
    if obj == "event_time":
        return f"first time of event {rest}"
    if obj == "solver":
        return _SOLVER.get(rest, f"solver statistic {rest}")
    if obj == "touchdown":
        return _TOUCHDOWN.get(rest, f"touchdown {rest}")
    if rest in _DESCRIPTIONS:
        return _DESCRIPTIONS[rest].format(obj=obj)
    return field_description


def load(outdir) -> CampaignData:
    """Read a campaign folder (``samples.parquet``, ``manifest.json``, ``base.deck``,
    ``nominal/``)."""
    import pyarrow as pa

    from posttraj.io.campaign import read_manifest

    outdir = Path(outdir)
    table = _samples_table(outdir)
    manifest = read_manifest(outdir) or {}
    lines: list[str] = []
    bodies: list[str] = []
    masses: dict[str, float] = {}
    planet: dict = {}
    title = ""
    try:
        from posttraj.montecarlo.replay import load_plan

        base = load_plan(outdir).base
        lines = [ln.name for ln in base.system.lines]
        bodies = [b.name for b in base.system.bodies]
        masses = {b.name: float(b.mass) for b in base.system.bodies}
        planet = {
            "r_equator": float(base.system.planet.r_equator),
            "r_polar": float(base.system.planet.r_polar),
        }
        title = base.title
    except Exception:  # noqa: BLE001 - an edited or missing base.deck: fall back on the nominal
        pass
    nom_traj = outdir / "nominal" / "trajectory.parquet"
    nominal_start: dict = {}
    if nom_traj.exists():
        import pyarrow.parquet as pq

        from posttraj.io.parquet import read_meta

        meta = read_meta(nom_traj)
        lines = lines or [ln["name"] for ln in meta.get("lines", [])]
        bodies = bodies or [b["name"] for b in meta.get("bodies", [])]
        masses = masses or {b["name"]: float(b.get("mass", 0.0)) for b in meta.get("bodies", [])}
        planet = planet or {
            k: float(meta.get("planet", {}).get(k, math.nan)) for k in ("r_equator", "r_polar")
        }
        title = title or meta.get("title", "")
        pf = pq.ParquetFile(nom_traj)
        names = set(pf.schema_arrow.names)
        cols = [
            f"{b}.{k}"
            for b in bodies
            for k in ("latitude", "longitude", "altitude")
            if f"{b}.{k}" in names
        ]
        if cols:
            first = next(pf.iter_batches(batch_size=1, columns=cols))
            for b in bodies:
                if f"{b}.latitude" in names:
                    nominal_start[b] = tuple(
                        float(first.column(f"{b}.{k}")[0].as_py())
                        for k in ("latitude", "longitude", "altitude")
                    )
    title = title or manifest.get("deck", "") or outdir.name
    nominal: dict = {}
    nom_sum = outdir / "nominal" / "summary.json"
    if nom_sum.exists():
        from posttraj.montecarlo.campaign import summary_row

        nominal = {
            k: float(v)
            for k, v in summary_row(json.loads(nom_sum.read_text())).items()
            if isinstance(v, int | float) and v is not None
        }

    run_ids = table["run_id"].to_numpy()
    status = [str(s) for s in table["status"].to_pylist()]
    reason = [("" if r is None else str(r)) for r in table["reason"].to_pylist()]
    columns: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    descriptions: dict[str, str] = {}
    text_inputs: dict[str, list] = {}
    text_columns: dict[str, list] = {}
    for f in table.schema:
        md = {k.decode(): v.decode() for k, v in (f.metadata or {}).items()}
        units[f.name] = md.get("unit", "")
        descriptions[f.name] = describe_metric(f.name, md.get("description", ""))
        if f.name in SKIP_COLUMNS or f.name.endswith(SKIP_SUFFIXES):
            continue
        is_num = pa.types.is_floating(f.type) or pa.types.is_integer(f.type)
        if is_num or pa.types.is_null(f.type):
            arr = table[f.name]
            columns[f.name] = np.array(
                [math.nan if x is None else float(x) for x in arr.to_pylist()], dtype=float
            )
        elif f.name.startswith("input."):
            text_inputs[f.name] = table[f.name].to_pylist()
        else:
            text_columns[f.name] = table[f.name].to_pylist()
    disp_order = [f"input.{d['target']}" for d in manifest.get("dispersions", [])]
    inputs = [c for c in disp_order if c in columns] + sorted(
        c for c in columns if c.startswith("input.") and c not in disp_order
    )
    metrics = sorted(
        (c for c in columns if not c.startswith("input.")),
        key=lambda c: _order_key(c, lines, bodies),
    )
    good = np.array([s in GOOD_STATUSES for s in status], dtype=bool)
    n_good = int(good.sum())
    if n_good == len(status):
        over = f"all {len(status)} runs (every run completed)"
    elif n_good:
        over = f"the {n_good} completed runs of {len(status)}"
    else:
        good = np.ones(len(status), dtype=bool)
        over = f"all {len(status)} runs, none of which completed"
    asked, state = manifest.get("n"), manifest.get("state")
    if state in ("running", "interrupted") or (isinstance(asked, int) and asked > len(status)):
        # a report of an interrupted (or still running) campaign: say so everywhere
        # 'over' is shown (console title, report, notes), not "every run completed"
        over += (
            f"; the campaign is not complete: {len(status)} of its {asked} runs have a row "
            f"(state '{state}'; rerun its posttraj mc command to finish it)"
        )
    if not any(units.get(c) for c in columns):  # the part files carry no units: the plan's
        units.update(_plan_units(outdir, columns))
    seed = manifest.get("seed")
    return CampaignData(
        outdir=outdir,
        manifest=manifest,
        title=title,
        seed=int(seed) if seed is not None else None,
        lines=lines,
        bodies=bodies,
        masses=masses,
        planet=planet,
        run_ids=run_ids,
        status=status,
        reason=reason,
        columns=columns,
        units=units,
        descriptions=descriptions,
        inputs=inputs,
        text_inputs=text_inputs,
        text_columns=text_columns,
        metrics=metrics,
        good=good,
        over=over,
        nominal=nominal,
        nominal_start=nominal_start,
    )


def _plan_units(outdir: Path, columns) -> dict[str, str]:
    """Units of ``columns`` from the campaign's plan (what ``finish`` writes into
    samples.parquet; a campaign not yet finished has only its part files)."""
    try:
        from posttraj.montecarlo.campaign import column_units
        from posttraj.montecarlo.replay import load_plan

        known = column_units(load_plan(outdir))
    except Exception:  # noqa: BLE001 - no plan: no units, as before
        return {}
    out = {c: known[c].get("unit", "") for c in columns if c in known}
    out.update({c: "s" for c in columns if c.startswith("event_time.")})
    return out


# ----------------------------------------------------------------------------- statistics
def statistics(data: CampaignData, n_boot: int = st.N_BOOT) -> list[dict]:
    """One row per metric: ``stats.summary`` of the runs used, the run ids at the min and
    max with their inputs, and bootstrap intervals of ``stats.CI_PERCENTILES``."""
    rows = []
    ids = data.run_ids[data.good]
    for name in data.metrics:
        v = data.values(name)
        rec = {
            "metric": name,
            "unit": data.units.get(name, ""),
            "description": data.descriptions.get(name, ""),
            **st.summary(v),
        }
        for which in ("min", "max"):
            i = rec.pop(f"arg{which}")
            rec[f"{which}_run"] = int(ids[i]) if i is not None else None
            rec[f"{which}_inputs"] = (
                {c: float(data.values(c)[i]) for c in data.inputs} if i is not None else {}
            )
        for q in st.CI_PERCENTILES:
            seed = data.seed if data.seed is not None else 0
            lo, hi = st.percentile_ci(v, q, st.boot_rng(seed, data.n), n_boot)
            lab = st.pct_label(q)
            rec[f"{lab}_ci"] = (lo, hi)
            rec[f"{lab}_tail_runs"] = st.tail_runs(rec["n"], q)
        rec["nominal"] = data.nominal.get(name, math.nan)
        rows.append(rec)
    return rows


def failures(data: CampaignData) -> list[dict]:
    """Runs whose status is not a success: run id, status, reason."""
    return [
        {"run_id": int(i), "status": s, "reason": r}
        for i, s, r in zip(data.run_ids, data.status, data.reason, strict=True)
        if s not in GOOD_STATUSES
    ]


# ----------------------------------------------------------------------------- sensitivities
def sensitivities(data: CampaignData) -> dict[str, list[dict]]:
    """Per metric: ``[{"input", "spearman", "prcc"}]`` sorted by |Spearman|, largest first.

    Uses the runs with a finite metric and finite inputs; inputs constant over them are
    left out (their correlation is undefined).  Metrics constant over the runs are left
    out.
    """
    out: dict[str, list[dict]] = {}
    X_all = np.column_stack([data.values(c) for c in data.inputs]) if data.inputs else None
    for name in data.metrics:
        if X_all is None:
            break
        y = data.values(name)
        ok = np.isfinite(y) & np.all(np.isfinite(X_all), axis=1)
        if ok.sum() < 3 or np.ptp(y[ok]) == 0:
            continue
        X = X_all[ok]
        keep = [j for j in range(X.shape[1]) if np.ptp(X[:, j]) > 0]
        if not keep:
            continue
        X = X[:, keep]
        rho = [st.spearman(X[:, j], y[ok]) for j in range(X.shape[1])]
        prcc = st.partial_rank_correlations(X, y[ok])
        rows: list[dict[str, Any]] = [
            {"input": data.inputs[keep[j]], "spearman": rho[j], "prcc": float(prcc[j])}
            for j in range(len(keep))
        ]
        rows.sort(key=lambda r: -abs(r["spearman"]) if math.isfinite(r["spearman"]) else 0.0)
        out[name] = rows
    return out


# ----------------------------------------------------------------------------- footprint
def _footprint_columns(data: CampaignData, body: str):
    """(kind, latitude, longitude, altitude columns) of ``body``'s map points: the
    touchdown point where the campaign has one for this body, else the final point."""
    td = ("touchdown.latitude_deg", "touchdown.longitude_deg", "touchdown.altitude")
    if all(c in data.columns for c in td) and np.isfinite(data.values(td[0])).any():
        bodies = set(data.text_columns.get("touchdown.body", []) or []) - {None}
        if not bodies or body in bodies:
            return ("touchdown", *td)
    lat, lon = f"{body}.final_latitude_deg", f"{body}.final_longitude_deg"
    if lat in data.columns and lon in data.columns:
        alt = f"{body}.final_altitude"
        return "final", lat, lon, alt if alt in data.columns else None
    return None


def footprint(data: CampaignData, body: str | None = None) -> dict | None:
    """Footprint of ``body`` (default: the heaviest body).

    Returns ``{"body", "kind" ('touchdown'|'final'), "run_ids", "east", "north"
    (m, from the nominal final point; the mean if there is no nominal), "nominal"
    (east, north of the nominal: (0, 0)), "runs_without_point" (runs used for the
    statistics that have no such point, e.g. completed without touching down: not on the
    map, not in the ellipses), "heading_deg" (downrange azimuth, clockwise
    from north: from the nominal's start to its end point, east if it did not move),
    "ellipses": {k: {"center", "semi_axes", "angle_deg", "outline", "inside",
    "expected"}}, "downrange"/"crossrange": ``stats.summary`` dicts, "down"/"cross"
    arrays}``, or None without latitude/longitude columns.
    """
    if body is None:
        cands = [b for b in data.bodies if _footprint_columns(data, b)]
        if not cands:
            return None
        body = max(cands, key=lambda b: data.masses.get(b, 0.0))
    cols = _footprint_columns(data, body)
    if cols is None:
        return None
    kind, lat_c, lon_c, alt_c = cols
    lat = data.values(lat_c)
    lon = data.values(lon_c)
    alt = data.values(alt_c) if alt_c else np.zeros_like(lat)
    ok = np.isfinite(lat) & np.isfinite(lon) & np.isfinite(alt)
    if ok.sum() < 3:
        return None
    r_eq = data.planet.get("r_equator", math.nan)
    r_pol = data.planet.get("r_polar", math.nan)
    nom: tuple[Any, Any, Any] = (
        data.nominal.get(lat_c),
        data.nominal.get(lon_c),
        data.nominal.get(alt_c, 0.0) if alt_c else 0.0,
    )
    has_nominal = all(x is not None and math.isfinite(x) for x in nom)
    ref = nom if has_nominal else (float(lat[ok].mean()), float(lon[ok].mean()), 0.0)
    # the map's plane is horizontal at the reference: heights do not enter east/north
    # beyond the tangent-plane projection, so project points at the reference's altitude
    alt_flat = np.full_like(lat, ref[2])
    east, north = fp.local_east_north(lat, lon, alt_flat, ref[0], ref[1], ref[2], r_eq, r_pol)
    heading = 90.0
    start = data.nominal_start.get(body)
    if has_nominal and start is not None:
        e0, n0 = fp.local_east_north(
            np.array([start[0]]),
            np.array([start[1]]),
            np.array([ref[2]]),
            ref[0],
            ref[1],
            ref[2],
            r_eq,
            r_pol,
        )
        de, dn = -float(e0[0]), -float(n0[0])
        if math.hypot(de, dn) > 1e-3:
            heading = math.degrees(math.atan2(de, dn)) % 360.0
    pts = np.column_stack([east[ok], north[ok]])
    cov = np.cov(pts, rowvar=False, ddof=1)
    ellipses = {}
    for k in (1, 2, 3):
        center, semi, angle, outline = fp.ellipse(pts, k)
        inside = fp.inside_ellipse(pts, center, cov, k)
        ellipses[k] = {
            "center": center,
            "semi_axes": semi,
            "angle_deg": angle,
            "outline": outline,
            "inside": float(inside.mean()),
            "expected": fp.sigma_probability(k),
        }
    down, cross = fp.downrange_crossrange(east[ok], north[ok], heading)
    return {
        "body": body,
        "kind": kind,
        "columns": (lat_c, lon_c),
        "runs_without_point": int(ok.size - ok.sum()),  # of the runs used, off the map
        "run_ids": data.run_ids[data.good][ok],
        "east": east[ok],
        "north": north[ok],
        "nominal": (0.0, 0.0) if has_nominal else None,
        "reference": ref,
        "heading_deg": heading,
        "ellipses": ellipses,
        "down": down,
        "cross": cross,
        "downrange": st.summary(down),
        "crossrange": st.summary(cross),
    }


# ----------------------------------------------------------------------------- convergence
def convergence(
    data: CampaignData, metric: str, qs=st.CI_PERCENTILES, points: int = 25, n_boot: int = 1000
) -> dict:
    """Running estimate of percentiles ``qs`` of ``metric`` over the first N runs (in run
    id order, successful runs only), with bootstrap intervals:
    ``{"n": (k,), q: {"estimate", "lo", "hi": (k,)}}``."""
    v = data.values(metric)
    v = v[np.isfinite(v)]
    total = v.size
    if total < 2:
        return {"n": np.array([], dtype=int)}
    ns = np.unique(np.geomspace(min(10, total), total, points).round().astype(int))
    out: dict = {"n": ns}
    seed = data.seed if data.seed is not None else 0
    for q in qs:
        est, lo, hi = [], [], []
        for n in ns:
            x = v[:n]
            est.append(float(np.percentile(x, q)))
            a, b = st.percentile_ci(x, q, st.boot_rng(seed, int(n)), n_boot)
            lo.append(a)
            hi.append(b)
        out[q] = {"estimate": np.array(est), "lo": np.array(lo), "hi": np.array(hi)}
    return out
