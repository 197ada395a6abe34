"""Campaign report: statistics, sensitivities, footprint, convergence, envelope and
histograms, written as CSV tables, PNG plots and one self-contained ``report.html``.

Everything is computed from the files on disk (``samples.parquet``, the trajectories,
one at a time), so a resumed campaign's report covers all of its runs.  Files written:
``statistics.csv``, ``percentiles.csv`` (p1, p50, p99, max: the console table),
``sensitivities.csv``, ``footprint.csv``, ``plots/*.png`` and ``report.html``.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from posttraj.io.plots import plain_text
from posttraj.montecarlo import analysis as an
from posttraj.montecarlo import stats as st


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def _csv(head: list[str], rows: list[list]) -> str:
    def cell(x):
        if isinstance(x, float):
            return repr(x)
        s = "" if x is None else str(x)
        return '"' + s.replace('"', '""') + '"' if ("," in s or '"' in s) else s

    return "\n".join(",".join(cell(x) for x in r) for r in [head, *rows]) + "\n"


def statistics_csv(rows: list[dict]) -> str:
    labs = [st.pct_label(q) for q in st.PERCENTILES]
    cis = [f"{st.pct_label(q)}_ci_{e}" for q in st.CI_PERCENTILES for e in ("lo", "hi")]
    head = ["metric", "unit", "n", "min", "mean", "std", *labs, "max", "nominal", *cis]
    head += ["min_run", "max_run", "description"]
    out = []
    for r in rows:
        ci = [x for q in st.CI_PERCENTILES for x in r[f"{st.pct_label(q)}_ci"]]
        out.append(
            [r["metric"], r["unit"], r["n"], r["min"], r["mean"], r["std"]]
            + [r[lab] for lab in labs]
            + [r["max"], r["nominal"], *ci, r["min_run"], r["max_run"], r["description"]]
        )
    return _csv(head, out)


def percentile_rows(stat_rows: list[dict]) -> list[dict]:
    """The console table's rows (metric, unit, count, p1, p50, p99, max)."""
    return [
        {
            "metric": r["metric"],
            "unit": r["unit"],
            "count": r["n"],
            "p1": r["p1"],
            "p50": r["p50"],
            "p99": r["p99"],
            "max": r["max"],
        }
        for r in stat_rows
    ]


def headline_metrics(data: an.CampaignData, foot: dict | None) -> list[str]:
    """The metrics plotted: every line's peak tension (deck order), then the touchdown
    speeds (or the footprint body's final speed) and its largest swing angle."""
    out = [f"{ln}.peak_tension" for ln in data.lines if f"{ln}.peak_tension" in data.columns]
    if foot is not None:
        b = foot["body"]
        if foot["kind"] == "touchdown":
            out += ["touchdown.vertical_speed", "touchdown.horizontal_speed"]
        else:
            out.append(f"{b}.final_speed")
        out.append(f"{b}.max_swing_deg")
    return [m for m in out if m in data.columns and np.isfinite(data.values(m)).any()]


def _nominal_curves(outdir: Path, lines: list[str]):
    """The nominal run's time, tensions, phase spans and first events (or Nones)."""
    import pyarrow.parquet as pq

    from posttraj.io.plots import first_events, phase_spans

    path = outdir / "nominal" / "trajectory.parquet"
    if not path.exists():
        return None, [], []
    names = set(pq.read_schema(path).names)
    cols = ["time"] + [c for c in ("phase",) if c in names]
    cols += [f"{ln}.tension" for ln in lines if f"{ln}.tension" in names]
    t = pq.read_table(path, columns=cols)
    curves = {c: t[c].to_numpy(zero_copy_only=False) for c in cols if c != "phase"}
    spans = phase_spans(curves["time"], t["phase"].to_pylist()) if "phase" in names else []
    events = []
    summ = outdir / "nominal" / "summary.json"
    if summ.exists():
        import json

        ev = json.loads(summ.read_text()).get("events", [])
        events = first_events([(e["time"], e["event"]) for e in ev])
    return curves, spans, events


def envelope(data: an.CampaignData, n_bins: int = 1500):
    """The report's tension envelope (``envelope.tension_envelope``) over the runs the
    statistics use (``data.good``: the completed runs, or every run if none completed),
    each with its true peaks from ``samples.parquet``.  A failed run's trajectory is left
    out: a numerically unstable run's 1e7 N blow-up was drawn as the envelope's maximum
    while the statistics (over the completed runs) said 2924 N."""
    from posttraj.montecarlo import envelope as envm

    ids = data.run_ids[data.good]
    run_peaks: dict = {}
    for ln in data.lines:
        pk, pt = f"{ln}.peak_tension", f"{ln}.peak_tension_time"
        if pk in data.columns and pt in data.columns:
            for i, v, tt in zip(ids, data.values(pk), data.values(pt), strict=True):
                run_peaks.setdefault(int(i), {})[ln] = (float(v), float(tt))
    return envm.tension_envelope(
        data.outdir, list(data.lines), n_bins=n_bins, run_peaks=run_peaks, run_ids=ids
    )


def envelope_runs_text(data: an.CampaignData, used) -> str:
    """Which runs the envelope shows, for its title: '12 runs', or '5 completed runs; 3
    failed runs left out' (the statistics' runs)."""
    n_used = len(used)
    left_out = data.n - int(data.good.sum())
    if left_out == 0 or not data.good.any():
        return f"{n_used} runs" + ("" if data.good.any() or not data.n else ", none completed")
    return f"{n_used} completed runs; {left_out} failed runs left out"


def write_report(outdir, until_metric: str | None = None, html: bool = True) -> dict:
    """Analyse the campaign in ``outdir`` and write its tables, plots and report.html.

    Returns ``{"percentiles": console rows, "statistics": rows, "plots": [paths],
    "html": path or None, "over": str, "n_rows": int}``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from posttraj import __version__
    from posttraj.io.atomic import write_bytes, write_text
    from posttraj.montecarlo import figures as figm
    from posttraj.montecarlo.html import render

    outdir = Path(outdir)
    data = an.load(outdir)
    stats_rows = an.statistics(data)
    write_text(outdir / "statistics.csv", statistics_csv(stats_rows))
    prow = percentile_rows(stats_rows)
    write_text(
        outdir / "percentiles.csv",
        _csv(
            ["metric", "unit", "count", "p1", "p50", "p99", "max"],
            [[r[k] for k in ("metric", "unit", "count", "p1", "p50", "p99", "max")] for r in prow],
        ),
    )
    sens = an.sensitivities(data)
    write_text(
        outdir / "sensitivities.csv",
        _csv(
            ["metric", "input", "spearman", "prcc"],
            [[m, r["input"], r["spearman"], r["prcc"]] for m, rows in sens.items() for r in rows],
        ),
    )
    foot = an.footprint(data)
    if foot is not None:
        write_text(
            outdir / "footprint.csv",
            _csv(
                ["run_id", "east", "north", "downrange", "crossrange"],
                [
                    [int(i), float(e), float(n), float(d), float(c)]
                    for i, e, n, d, c in zip(
                        foot["run_ids"],
                        foot["east"],
                        foot["north"],
                        foot["down"],
                        foot["cross"],
                        strict=True,
                    )  # fmt: skip
                ],
            ),
        )
    heads = headline_metrics(data, foot)
    figures: dict[str, bytes] = {}
    title = plain_text(data.title)

    def keep(name, fig):
        png = _png(fig)
        plt.close(fig)
        figures[name] = png
        write_bytes(outdir / "plots" / f"{name}.png", png)

    lines = list(data.lines)
    centers, env, used, _peaks = envelope(data)
    if centers is not None:
        nominal, spans, events = _nominal_curves(outdir, lines)
        keep(
            "tension_envelope",
            figm.envelope_figure(
                title, centers, env, lines, envelope_runs_text(data, used), nominal, spans, events
            ),
        )
    if heads:
        by_name = {r["metric"]: r for r in stats_rows}
        items = [
            (m, data.units.get(m, ""), data.values(m), data.nominal.get(m), by_name[m])
            for m in heads
        ]
        keep("histograms", figm.histogram_figure(title, items))
    conv_metrics = [m for m in heads if m.endswith(".peak_tension")]
    if until_metric and until_metric in data.columns and until_metric not in conv_metrics:
        conv_metrics.insert(0, until_metric)
    series = [
        (m, data.units.get(m, ""), an.convergence(data, m))
        for m in conv_metrics
        if np.isfinite(data.values(m)).sum() >= 2
    ]
    if series:
        keep("convergence", figm.convergence_figure(title, series))
    if sens and heads:
        tm = [m for m in heads if m in sens]
        if tm:
            keep("tornado", figm.tornado_figure(title, sens, tm))
    if foot is not None:
        keep("footprint", figm.footprint_figure(title, foot))
    html_path = None
    if html:
        deck_text = ""
        for name in ("deck.deck", "base.deck"):
            if (outdir / name).exists():
                deck_text = (outdir / name).read_text()
                break
        page = render(
            {
                "data": data,
                "version": __version__,
                "statistics": stats_rows,
                "sensitivities": sens,
                "footprint": foot,
                "failures": an.failures(data),
                "figures": figures,
                "deck_text": deck_text,
            }
        )
        html_path = outdir / "report.html"
        write_text(html_path, page)
    n_good = int(data.good.sum())
    return {
        "percentiles": prow,
        "statistics": stats_rows,
        "plots": [str(outdir / "plots" / f"{k}.png") for k in figures],
        "html": str(html_path) if html_path else None,
        "over": data.over,
        "n_rows": n_good,
        "n": data.n,
        "nan_metrics": [r["metric"] for r in stats_rows if r["n"] == 0 or math.isnan(r["max"])],
    }
