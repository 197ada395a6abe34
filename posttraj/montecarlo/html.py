"""The self-contained ``report.html`` of a campaign: one file, no request outside it.

Plots are PNG ``data:`` URIs, the style sheet is inline, there is no script.  Every
number is shown with 6 significant digits and carries its exact value (``repr``) in a
``data-v`` attribute, so a test can compare the page with ``samples.parquet``.
"""

from __future__ import annotations

import base64
import html
import math

from posttraj.montecarlo import stats as st

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:1.5em auto;max-width:1250px;color:#222;padding:0 1em}
h1{font-size:1.5em;margin-bottom:.2em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:1.6em}
h3{font-size:1em}
table{border-collapse:collapse;font-size:12px;margin:.5em 0}
th,td{border:1px solid #ddd;padding:2px 6px;vertical-align:top}
th{background:#f2f2f2;position:sticky;top:0}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
tr.warn td{background:#fff4e0}
.scroll{overflow-x:auto;max-width:100%}
img{max-width:100%;border:1px solid #eee;margin:.4em 0}
pre{background:#f7f7f7;padding:.6em;font-size:11px;overflow-x:auto;max-height:32em}
.meta td:first-child{font-weight:600;white-space:nowrap}
.note{color:#555;font-size:12px}
td.metric .note{font-size:10px;max-width:22em}
.bad{color:#a00;font-weight:600}.good{color:#060;font-weight:600}
"""


def esc(x) -> str:
    return html.escape(str(x), quote=True)


def fmt(x) -> str:
    """Shown form of a number (6 significant digits; integers as they are)."""
    if x is None:
        return ""
    if isinstance(x, int):
        return str(x)
    x = float(x)
    if math.isnan(x):
        return "–"
    return f"{x:.6g}"


def _shown(x) -> str:
    """A dispersion parameter as shown (escaped with the row): a number by :func:`fmt`,
    anything else (the nominal of a text target, e.g. an integrator's name) as text."""
    if isinstance(x, bool) or not isinstance(x, int | float):
        return str(x)
    return fmt(x)


def num(x, cls: str = "num") -> str:
    """A table cell with a number: shown to 6 digits, exact in ``data-v``."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return f'<td class="{cls}" data-v="nan">–</td>'
    v = repr(int(x)) if isinstance(x, int) else repr(float(x))
    return f'<td class="{cls}" data-v="{v}">{fmt(x)}</td>'


def img(png: bytes, alt: str, name: str) -> str:
    b64 = base64.b64encode(png).decode()
    return f'<img alt="{esc(alt)}" data-name="{esc(name)}" src="data:image/png;base64,{b64}">'


def table(head: list[str], rows: list[str], cls: str = "") -> str:
    th = "".join(f"<th>{esc(h)}</th>" for h in head)
    body = "\n".join(rows)
    return f'<div class="scroll"><table class="{cls}"><thead><tr>{th}</tr></thead><tbody>\n{body}\n</tbody></table></div>'


def _stats_table(rows: list[dict]) -> str:
    head = ["metric", "unit", "n", "min", "mean", "σ"]
    head += [st.pct_label(q) for q in st.PERCENTILES] + ["max", "nominal"]
    head += [f"{st.pct_label(q)} 95 % CI" for q in st.CI_PERCENTILES]
    head += ["run at min", "run at max"]
    out = []
    for r in rows:
        if r["n"] == 0:
            continue
        weak = any(r[f"{st.pct_label(q)}_tail_runs"] < st.MIN_TAIL_RUNS for q in st.CI_PERCENTILES)
        cells = [
            f'<td class="metric">{esc(r["metric"])}<div class="note">{esc(r["description"])}</div></td>',
            f"<td>{esc(r['unit'])}</td>",
            num(r["n"]),
        ]
        cells += [num(r[k]) for k in ("min", "mean", "std")]
        cells += [num(r[st.pct_label(q)]) for q in st.PERCENTILES]
        cells += [num(r["max"]), num(r["nominal"])]
        for q in st.CI_PERCENTILES:
            lab = st.pct_label(q)
            lo, hi = r[f"{lab}_ci"]
            flag = "*" if r[f"{lab}_tail_runs"] < st.MIN_TAIL_RUNS else ""
            cells.append(
                f'<td class="num ci" data-lo="{lo!r}" data-hi="{hi!r}">[{fmt(lo)}, {fmt(hi)}]{flag}</td>'
            )
        cells += [num(r["min_run"]), num(r["max_run"])]
        out.append(
            f'<tr data-metric="{esc(r["metric"])}"{" class=weak" if weak else ""}>{"".join(cells)}</tr>'
        )
    return table(head, out, "stats")


def _extremes_table(rows: list[dict], inputs: list[str], units: dict) -> str:
    head = ["metric", "", "value", "run"] + [
        f"{i[6:]} [{units.get(i, '')}]" if units.get(i) else i[6:] for i in inputs
    ]
    out = []
    for r in rows:
        if r["n"] == 0:
            continue
        for which in ("min", "max"):
            cells = [f"<td>{esc(r['metric'])}</td>", f"<td>{which}</td>", num(r[which])]
            cells.append(num(r[f"{which}_run"]))
            cells += [num(r[f"{which}_inputs"].get(i)) for i in inputs]
            out.append(
                f'<tr data-metric="{esc(r["metric"])}" data-which="{which}">{"".join(cells)}</tr>'
            )
    return table(head, out, "extremes")


def _signed(x: float) -> str:
    """``+0.123``; a dash for an undefined correlation (NaN)."""
    return "–" if math.isnan(x) else f"{x:+.3f}"


def _sens_tables(sens: dict, units: dict, top: int = 4) -> str:
    head = ["metric"] + [f"#{k + 1} input: ρ (partial)" for k in range(top)]
    summary = []
    for m, rows in sens.items():
        cells = [f"<td>{esc(m)}</td>"]
        for r in rows[:top]:
            cells.append(
                f'<td data-input="{esc(r["input"])}" data-v="{r["spearman"]!r}">'
                f"{esc(r['input'][6:])}: <b>{r['spearman']:+.3f}</b> ({_signed(r['prcc'])})</td>"
            )
        summary.append(f'<tr data-metric="{esc(m)}">{"".join(cells)}</tr>')
    full = []
    for m, rows in sens.items():
        for r in rows:
            full.append(
                f'<tr data-metric="{esc(m)}" data-input="{esc(r["input"])}"><td>{esc(m)}</td>'
                f"<td>{esc(r['input'][6:])}</td>{num(r['spearman'])}{num(r['prcc'])}</tr>"
            )
    return (
        table(head, summary, "sens-top")
        + "<details><summary>every metric with every input (sorted by |ρ| per metric)</summary>"
        + table(["metric", "input", "Spearman ρ", "partial rank"], full, "sens")
        + "</details>"
    )


def _footprint_html(foot: dict) -> str:
    if foot is None:
        return "<p>No latitude/longitude columns: no footprint.</p>"
    rows = []
    for k, e in foot["ellipses"].items():
        rows.append(
            f"<tr><td>{k}σ</td>{num(e['semi_axes'][0])}{num(e['semi_axes'][1])}"
            f"{num(e['angle_deg'])}{num(e['center'][0])}{num(e['center'][1])}"
            f"{num(100 * e['inside'])}{num(100 * e['expected'])}</tr>"
        )
    ell = table(
        ["ellipse", "semi-major [m]", "semi-minor [m]", "major axis from east [deg]",
         "center east [m]", "center north [m]", "runs inside [%]", "normal [%]"],
        rows, "ellipses",
    )  # fmt: skip
    srows = []
    for name in ("downrange", "crossrange"):
        s = foot[name]
        srows.append(
            f"<tr><td>{name}</td>"
            + "".join(num(s[k]) for k in ("n", "min", "mean", "std"))
            + "".join(num(s[st.pct_label(q)]) for q in st.PERCENTILES)
            + num(s["max"])
            + "</tr>"
        )
    rng = table(
        ["", "n", "min [m]", "mean [m]", "σ [m]"]
        + [f"{st.pct_label(q)} [m]" for q in st.PERCENTILES]
        + ["max [m]"],
        srows,
        "ranges",
    )
    ref = foot["reference"]
    where = (
        f"the nominal run's {foot['kind']} point (latitude {fmt(ref[0])}°, longitude {fmt(ref[1])}°)"
        if foot["nominal"] is not None
        else "the mean point (no nominal run)"
    )
    return (
        f"<p>{esc(foot['body'])}, {foot['kind']} points ({esc(foot['columns'][0])}, "
        f"{esc(foot['columns'][1])}), east/north of {where}. Downrange is the azimuth "
        f"{fmt(foot['heading_deg'])}° (clockwise from north: the nominal run's direction of "
        f"travel); crossrange is to its right.</p>" + _off_map(foot) + ell + rng
    )


def _off_map(foot: dict) -> str:
    """A warning when runs used for the statistics have no footprint point."""
    k = foot.get("runs_without_point", 0)
    if not k:
        return ""
    n = len(foot["east"])
    return (
        f"<p class='warn'><b>{n} of the {n + k} runs used have a {foot['kind']} point</b>: "
        f"the other {k} (a success without one, e.g. the last phase ended before touchdown) "
        "are not on the map and not in the ellipses or ranges below.</p>"
    )


def dispersion_rows(dispersions: list[dict]) -> list[str]:
    """One table row per dispersion of the manifest: target, distribution, parameters
    (a text target's nominal, e.g. an integrator's name, shown as text), sampling."""
    rows = []
    for r in dispersions:
        params = ", ".join(
            f"{k} = {_shown(v)}"
            for k, v in r.items()
            if k not in ("target", "distribution", "lhs", "choices", "weights") and v is not None
        )
        if r.get("choices"):
            params += f"; choices {r['choices']} weights {r.get('weights')}"
        rows.append(
            f"<tr><td>{esc(r['target'])}</td><td>{esc(r['distribution'])}</td>"
            f"<td>{esc(params)}</td><td>{'LHS' if r.get('lhs') else 'random'}</td></tr>"
        )
    return rows


def render(ctx: dict) -> str:
    """The report page from the analysed numbers (see ``report.write_report``)."""
    d = ctx["data"]
    man = d.manifest
    title = d.title
    counts: dict[str, int] = {}
    for s in d.status:
        counts[s] = counts.get(s, 0) + 1
    count_txt = ", ".join(f"{v} {esc(k)}" for k, v in sorted(counts.items()))
    meta_rows = [
        ("deck", f"{esc(man.get('deck', ''))} (sha256 {esc(man.get('deck_sha256', ''))})"),
        ("software", f"posttraj {esc(ctx['version'])}"),
        (
            "seed",
            f'<span class="seed" data-v="{esc(man.get("seed"))}">{esc(man.get("seed"))}</span>',
        ),
        ("runs", f'<span class="nruns" data-v="{d.n}">{d.n}</span> ({count_txt})'),
        ("sampling", esc(man.get("sampling", ""))),
        ("statistics over", esc(d.over)),
        ("overrides", esc(", ".join(man.get("overrides", [])) or "none")),
        ("folder", esc(str(d.outdir))),
    ]
    until = man.get("until")
    if until:
        met = until.get("met")
        meta_rows.append(
            (
                "stopping rule",
                f"<code>{esc(until.get('rule'))}</code>: "
                + (
                    f'<span class="good">met at N = {esc(until.get("n"))}</span>'
                    if met
                    else f'<span class="bad">not met at N = {esc(until.get("n"))}</span>'
                )
                + f" ({esc(until.get('why', ''))})",
            )
        )
    meta = "".join(f"<tr><td>{k}</td><td>{v}</td></tr>" for k, v in meta_rows)
    fails = ctx["failures"]
    fail_rows = [
        f'<tr data-run="{f["run_id"]}">{num(f["run_id"])}<td>{esc(f["status"])}</td><td>{esc(f["reason"])}</td></tr>'
        for f in fails
    ]
    disp_rows = dispersion_rows(man.get("dispersions", []))
    figs = ctx["figures"]

    def fig(name, alt):
        return img(figs[name], alt, name) if name in figs else ""

    weak_note = (
        f"<p class='note'>* fewer than {st.MIN_TAIL_RUNS:g} runs are expected beyond this "
        "percentile: its percentile-bootstrap interval is too narrow (measured coverage of a "
        "nominal 95 % interval: 92 % with 10 runs beyond p99, 94.6 % with 40) and a stopping "
        "rule does not stop on it.</p>"
    )
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; img-src data:; style-src 'unsafe-inline'\">",
        f"<title>{esc(title)}: Monte Carlo report</title><style>{CSS}</style></head><body>",
        f"<h1>{esc(title)}</h1><p class='note'>Monte Carlo report written by posttraj "
        f"{esc(ctx['version'])} from the campaign folder.</p>",
        f'<table class="meta">{meta}</table>',
        "<h2 id='statistics'>Statistics per metric</h2>",
        f"<p class='note'>Over {esc(d.over)}. σ is the sample standard deviation (N−1); "
        "percentiles are numpy's linear interpolation; p0.135 and p99.865 are the ±3σ "
        "equivalents of a normal distribution. Intervals: percentile bootstrap, "
        f"{st.N_BOOT} resamples, seeded from the campaign seed.</p>",
        _stats_table(ctx["statistics"]),
        weak_note,
        "<h3>Inputs of the runs at the extremes</h3>",
        "<details><summary>every metric's minimum and maximum run, with its dispersed inputs"
        "</summary>" + _extremes_table(ctx["statistics"], d.inputs, d.units) + "</details>",
        "<h2 id='envelope'>Line tension envelope</h2>",
        fig("tension_envelope", "line tension envelope"),
        "<h2 id='histograms'>Distributions</h2>",
        fig("histograms", "histograms of the main metrics"),
        "<h2 id='convergence'>Convergence</h2>",
        fig("convergence", "running percentile estimates vs N"),
        "<h2 id='sensitivities'>Sensitivities</h2>",
        "<p class='note'>Spearman rank correlation (filled bars) and partial rank correlation "
        "(outlines; the other inputs' linear effect on the ranks removed) of each metric with "
        "each dispersed input, sorted by |Spearman|.</p>",
        fig("tornado", "tornado plot of the sensitivities"),
        _sens_tables(ctx["sensitivities"], d.units),
        "<h2 id='footprint'>Footprint</h2>",
        fig("footprint", "footprint map"),
        _footprint_html(ctx["footprint"]),
        "<h2 id='failures'>Failures</h2>",
        (
            table(["run", "status", "reason"], fail_rows, "failures")
            if fail_rows
            else "<p class='good' id='nofailures'>No failed run.</p>"
        ),
        "<h2 id='dispersions'>Dispersions</h2>",
        table(["target", "distribution", "parameters (SI)", "sampling"], disp_rows, "dispersions"),
        "<h2 id='deck'>Deck</h2>",
        f"<pre class='deck'>{esc(ctx['deck_text'])}</pre>",
        "</body></html>",
    ]
    return "\n".join(parts) + "\n"
