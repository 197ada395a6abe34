"""Matplotlib figures of the Monte Carlo report (Agg).  Each function takes analysed
numbers (``posttraj.montecarlo.analysis``, ``envelope``) and returns a Figure; the
caller saves it.  Titles start with the deck's title."""

from __future__ import annotations

import math

import numpy as np

from posttraj.io.plots import mark_phases_and_events, thin
from posttraj.montecarlo import stats as st

MARKED_PERCENTILES = (0.135, 50.0, 99.0, 99.865)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def short(name: str) -> str:
    return name[6:] if name.startswith("input.") else name


def envelope_figure(title, centers, env, lines, runs, nominal=None, spans=(), events=()):
    """Tension envelope per line (deck order): min-max and p1-p99 bands, median, the
    nominal run (min/max decimated), phases and first events of the nominal run.
    ``runs`` says which runs it covers ('40 runs'; an int N is 'N runs')."""
    plt = _plt()
    fig, axes = plt.subplots(
        len(lines), 1, figsize=(9, 2.5 * len(lines) + 0.6), sharex=True, squeeze=False
    )
    for ax, ln in zip(axes[:, 0], lines, strict=True):
        e = env[ln]
        ax.fill_between(
            centers, e["min"], e["max"], color="tab:blue", alpha=0.15, lw=0, label="min-max"
        )
        ax.fill_between(
            centers, e["p1"], e["p99"], color="tab:blue", alpha=0.35, lw=0, label="p1-p99"
        )
        ax.plot(centers, e["p50"], color="tab:blue", lw=1.0, label="median")
        if nominal is not None and f"{ln}.tension" in nominal:
            t, y = thin(nominal["time"], nominal[f"{ln}.tension"])
            ax.plot(t, y, color="k", lw=0.7, label="nominal")
        i = int(np.nanargmax(e["max"]))
        ax.plot([centers[i]], [e["max"][i]], "v", color="tab:red", ms=5)
        right = centers[i] > 0.5 * (centers[0] + centers[-1])
        ax.annotate(
            f"max {e['max'][i]:.6g} N", (centers[i], e["max"][i]), textcoords="offset points",
            xytext=(-6 if right else 6, -10), ha="right" if right else "left", fontsize=7,
            color="tab:red",
        )  # fmt: skip
        mark_phases_and_events(ax, spans, events)
        ax.set_ylabel(f"{ln}\ntension [N]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=7)
    if isinstance(runs, int):
        runs = f"{runs} runs"
    axes[0, 0].set_title(f"{title}: line tension envelope over {runs}")
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    return fig


def histogram_figure(title, items):
    """One histogram per ``(metric, unit, values, nominal, stats_row)``: nominal (solid
    black) and the p0.135, p50, p99, p99.865 markers (dashed, labelled)."""
    plt = _plt()
    k = len(items)
    ncol = min(3, k)
    nrow = math.ceil(k / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 3.0 * nrow + 0.5), squeeze=False)
    for ax in axes.ravel()[k:]:
        ax.set_visible(False)
    colors = {0.135: "tab:purple", 50.0: "tab:green", 99.0: "tab:orange", 99.865: "tab:red"}
    for ax, (name, unit, v, nominal, row) in zip(axes.ravel(), items, strict=False):
        v = v[np.isfinite(v)]
        if v.size:
            ax.hist(
                v,
                bins=min(60, max(8, int(math.sqrt(v.size)))),
                color="0.7",
                edgecolor="0.5",
                lw=0.3,
            )
        for q in MARKED_PERCENTILES:
            x = row.get(st.pct_label(q))
            if x is not None and math.isfinite(x):
                ax.axvline(x, color=colors[q], ls="--", lw=1.0, label=f"{st.pct_label(q)} {x:.5g}")
        if nominal is not None and math.isfinite(nominal):
            ax.axvline(nominal, color="k", lw=1.4, label=f"nominal {nominal:.5g}")
        ax.set_xlabel(f"{name} [{unit}]" if unit else name, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6, loc="best", framealpha=0.6)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("runs")
    fig.suptitle(f"{title}: distributions", fontsize=10)
    fig.tight_layout()
    return fig


def convergence_figure(title, series):
    """Running percentile estimates vs N with their bootstrap intervals, one panel per
    ``(metric, unit, convergence dict)``."""
    plt = _plt()
    k = len(series)
    fig, axes = plt.subplots(k, 1, figsize=(8, 2.6 * k + 0.5), squeeze=False)
    colors = {99.0: "tab:orange", 99.865: "tab:red"}
    for ax, (name, unit, conv) in zip(axes[:, 0], series, strict=True):
        n = conv["n"]
        for q in (q for q in conv if q != "n"):
            c = conv[q]
            col = colors.get(q, "tab:blue")
            ax.fill_between(n, c["lo"], c["hi"], color=col, alpha=0.2, lw=0)
            ax.plot(
                n, c["estimate"], "o-", color=col, ms=3, lw=1, label=f"{st.pct_label(q)} (95 % CI)"
            )
        ax.set_xscale("log")
        ax.set_ylabel(f"{name}\n[{unit}]", fontsize=8)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    axes[0, 0].set_title(f"{title}: convergence of the percentiles")
    axes[-1, 0].set_xlabel("runs N")
    fig.tight_layout()
    return fig


def tornado_figure(title, sens, metrics, top: int = 8):
    """Horizontal bars of Spearman (filled) and partial rank (outline) correlation of
    the ``top`` inputs of each metric."""
    plt = _plt()
    metrics = [m for m in metrics if m in sens]
    k = len(metrics)
    ncol = min(2, k)
    nrow = math.ceil(k / ncol)
    fig, axes = plt.subplots(
        nrow, ncol, figsize=(6.2 * ncol, 0.33 * top * nrow + 1.2 * nrow), squeeze=False
    )
    for ax in axes.ravel()[k:]:
        ax.set_visible(False)
    for ax, m in zip(axes.ravel(), metrics, strict=False):
        rows = sens[m][:top][::-1]
        y = np.arange(len(rows))
        rho = [r["spearman"] for r in rows]
        prcc = [r["prcc"] for r in rows]
        ax.barh(
            y,
            rho,
            color=["tab:red" if r > 0 else "tab:blue" for r in rho],
            alpha=0.8,
            label="Spearman",
        )
        ax.barh(y, prcc, fill=False, edgecolor="k", lw=0.8, label="partial rank")
        ax.set_yticks(y, [short(r["input"]) for r in rows], fontsize=7)
        ax.set_xlim(-1, 1)
        ax.axvline(0, color="k", lw=0.5)
        ax.set_title(m, fontsize=9)
        ax.tick_params(axis="x", labelsize=7)
        ax.grid(alpha=0.3, axis="x")
    axes[0, 0].legend(fontsize=7, loc="lower right")
    fig.suptitle(
        f"{title}: sensitivities (rank correlation with each dispersed input)", fontsize=10
    )
    fig.tight_layout()
    return fig


def footprint_figure(title, foot):
    """East/north points, 1/2/3-sigma ellipses (with the fraction of runs inside), the
    nominal point and the downrange direction."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 6.4))
    ax.plot(
        foot["east"],
        foot["north"],
        ".",
        color="tab:blue",
        ms=3,
        alpha=0.6,
        label=f"{foot['kind']} points ({foot['east'].size})",
    )
    styles = {1: "-", 2: "--", 3: ":"}
    for k, e in foot["ellipses"].items():
        o = e["outline"]
        ax.plot(o[:, 0], o[:, 1], styles[k], color="k", lw=1.0,
                label=f"{k}σ: {100 * e['inside']:.1f} % inside (normal {100 * e['expected']:.1f} %)")  # fmt: skip
    c = foot["ellipses"][1]["center"]
    ax.plot([c[0]], [c[1]], "+", color="k", ms=10, label="mean")
    if foot["nominal"] is not None:
        ax.plot([0.0], [0.0], "*", color="tab:red", ms=12, label="nominal")
    h = math.radians(foot["heading_deg"])
    r = 0.8 * max(foot["ellipses"][3]["semi_axes"][0], 1e-6)
    ax.annotate(
        "", xy=(r * math.sin(h), r * math.cos(h)), xytext=(0, 0),
        arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 1.0},
    )  # fmt: skip
    ax.text(r * math.sin(h), r * math.cos(h), " downrange", color="tab:red", fontsize=7)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title(f"{title}: {foot['body']} {foot['kind']} footprint", fontsize=10)
    fig.tight_layout()
    return fig
