"""PNG plots of one run (line tensions, whole run and first seconds; altitude; speed) and
the drawing helpers the Monte Carlo report shares: min/max decimation, phase and event
markers."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from posttraj.io.atomic import save_figure
from posttraj.io.decimate import minmax_decimate


def plain_text(text: str) -> str:
    """``text`` (a deck's title: data) as matplotlib shows it literally: a '$' opens
    mathtext there, so 'cost $\\frac{$' raised a ParseSyntaxException traceback from the
    plots and no run products were written."""
    return text.replace("$", r"\$")


MAX_DRAWN_POINTS = 4000  # a longer curve is drawn min/max-decimated (io.decimate)


def thin(t, y, max_points: int = MAX_DRAWN_POINTS):
    """``(t, y)`` min/max-decimated for drawing (``io.decimate``: no peak is lost)."""
    x, (yy,) = minmax_decimate(t, [y], max_points)
    return x, yy


def phase_spans(time, phase) -> list[tuple[str, float, float]]:
    """``[(name, t_start, t_end)]`` of consecutive rows with the same phase name."""
    time = np.asarray(time, dtype=float)
    phase = [str(p) for p in phase]
    if not len(phase):
        return []
    out = []
    start = 0
    for i in range(1, len(phase) + 1):
        if i == len(phase) or phase[i] != phase[start]:
            out.append((phase[start], float(time[start]), float(time[i - 1])))
            start = i
    return out


def first_events(events, skip=("run_end",)) -> list[tuple[float, str]]:
    """First occurrence of each event name, ``[(time, name)]`` in time order."""
    seen: dict[str, float] = {}
    for t, name in events:
        if name in skip or name in seen:
            continue
        seen[name] = float(t)
    return sorted((t, n) for n, t in seen.items())


def mark_phases_and_events(ax, spans, events, max_events: int = 12) -> None:
    """Shade alternate phases (name at the top) and draw a dotted line at the first
    occurrence of each event (name beside it), on a matplotlib axes."""
    import matplotlib.transforms as mtransforms

    trans = mtransforms.blended_transform_factory(ax.transData, ax.transAxes)
    if len(spans) > 1:
        for k, (name, t0, t1) in enumerate(spans):
            if k % 2:
                ax.axvspan(t0, t1, color="0.5", alpha=0.08, lw=0)
            ax.text(t0, 0.98, f" {name}", transform=trans, fontsize=7, va="top", color="0.3")
    shown = [e for e in events if not e[1].endswith(("phase_end",))][:max_events]
    lo, hi = ax.get_xlim()
    gap = 0.04 * (hi - lo)  # labels closer than this share one text
    groups: list[list] = []
    for t, name in shown:
        ax.axvline(t, color="tab:red", lw=0.6, ls=":", alpha=0.8)
        if groups and t - groups[-1][0] < gap:
            groups[-1][1].append(name)
        else:
            groups.append([t, [name]])
    for t, names in groups:
        label = names[0] if len(names) == 1 else f"{names[0]} +{len(names) - 1}"
        ax.text(
            t, 0.02, f" {label}", transform=trans, fontsize=6, rotation=90, va="bottom",
            color="tab:red", alpha=0.9,
        )  # fmt: skip


def _save(fig, path: Path) -> str:
    save_figure(fig, path)
    return path.name


#: event suffix -> (words, line style): the kind of a canopy mark is its line style
_MARKS = {
    ".line_stretch": ("line stretch", "--"),
    ".disreef": ("disreef", ":"),
}
#: each canopy's colour and marker symbol, in the order of the canopies' first events: a
#: cluster's canopies disreef together, and one colour for all made their lines one line.
#: Dark colours outside matplotlib's default cycle (tab:*), which draws the curves
_CANOPY_STYLES = (
    ("black", "v"),
    ("darkred", "^"),
    ("navy", "s"),
    ("darkgreen", "D"),
    ("darkmagenta", "o"),
    ("saddlebrown", "P"),
    ("darkcyan", "X"),
    ("darkgoldenrod", "*"),
)


class CanopyMark(NamedTuple):
    """A line-stretch or disreef event as drawn: the canopy's colour and marker, the kind's
    line style, the canopy's row of markers (``level``: 0 at the top) and a label."""

    time: float
    label: str  # legend text: canopy and kind ('main_2 disreef')
    colour: str
    style: str
    marker: str
    level: int
    note: str  # the stage a disreef starts ('reef_2'), written beside its marker


def canopy_marks(traj) -> list[CanopyMark]:
    """Every line-stretch and disreef event, each canopy in its own colour and marker
    symbol (cycled beyond eight canopies), each kind in its own line style."""
    out = []
    bodies: list[str] = []
    for e in traj.events:
        for suffix, (what, style) in _MARKS.items():
            if e.event.endswith(suffix):
                body = e.event[: -len(suffix)]
                if body not in bodies:
                    bodies.append(body)
                k = bodies.index(body)
                colour, marker = _CANOPY_STYLES[k % len(_CANOPY_STYLES)]
                note = e.target if suffix == ".disreef" else ""
                out.append(CanopyMark(e.time, f"{body} {what}", colour, style, marker, k, note))
    return out


def _mark(ax, marks, lo, hi) -> None:
    """Draw ``marks`` between ``lo`` and ``hi`` [s]: a line each, and the canopy's marker
    on it in the canopy's row near the top (coincident lines of several canopies stay
    apart), a disreef's stage beside it; one legend entry per canopy and kind."""
    import matplotlib.transforms as mtransforms

    trans = mtransforms.blended_transform_factory(ax.transData, ax.transAxes)
    labelled: set[str] = set()
    for m in marks:
        if not lo <= m.time <= hi:
            continue
        ax.axvline(m.time, color=m.colour, ls=m.style, lw=0.9)
        y = 0.9 - 0.07 * (m.level % 8)
        label = m.label if m.label not in labelled else "_nolegend_"
        labelled.add(m.label)
        ax.plot(
            [m.time], [y], transform=trans, color=m.colour, ls=m.style, marker=m.marker,
            ms=5, lw=0.9, clip_on=False, label=label,
        )  # fmt: skip
        if m.note:
            ax.text(
                m.time, y, f"  {m.note}", transform=trans, fontsize=6, va="center",
                color=m.colour,
            )  # fmt: skip


def _heading(title: str, what: str) -> str:
    """A plot title: ``"<deck title>: <what>"``, or ``what`` alone for an untitled deck."""
    return f"{title}: {what}" if title else what


def plot_run(traj, outdir, zoom_s: float = 2.0, deck_name: str = "") -> list[str]:
    """Write tensions.png, tensions_zoom.png (when the run has lines), altitude.png and
    speed.png into outdir.  Their titles start with the deck's title, or with ``deck_name``
    (the deck's file name) for an untitled deck.

    Curves are min/max-decimated (no peak is lost); phases are shaded and the first
    occurrence of each event is marked; every line stretch and disreef gets a labelled
    line; canopy.png (drag area and drag force) is written when a body has canopy stages.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outdir = Path(outdir)
    t = traj.time
    names = [ln["name"] for ln in traj.meta.get("lines", [])]
    written = []
    title = plain_text(traj.meta.get("title") or deck_name)
    spans = phase_spans(t, traj.columns["phase"]) if "phase" in traj.columns else []
    events = first_events([(e.time, e.event) for e in traj.events])
    t0 = t[0]
    first_taut = min((e.time for e in traj.events if e.event.endswith(".taut")), default=t0)
    marks = canopy_marks(traj)
    zoom_lo = max(t0, first_taut - 0.3 * zoom_s)
    windows = (("", t0, t[-1]), ("_zoom", zoom_lo, zoom_lo + zoom_s)) if names else ()
    for suffix, lo, hi in windows:
        fig, ax = plt.subplots(figsize=(8, 4.5))
        mask = (t >= lo) & (t <= hi)
        for name in names:
            ax.plot(*thin(t[mask], traj.columns[f"{name}.tension"][mask]), label=name, lw=1.0)
        _mark(ax, marks, lo, hi)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("line tension [N]")
        ax.set_title(
            _heading(title, "line tensions") + (f" ({lo:.2f}-{hi:.2f} s)" if suffix else "")
        )
        ax.grid(alpha=0.3)
        mark_phases_and_events(
            ax,
            [(n, max(a, lo), min(b, hi)) for n, a, b in spans if b >= lo and a <= hi],
            [(te, n) for te, n in events if lo <= te <= hi],
        )
        ax.legend(fontsize=8, loc="upper right")
        fig.tight_layout()
        written.append(_save(fig, outdir / f"tensions{suffix}.png"))
        plt.close(fig)
    for key, label, fname in (
        ("altitude", "geodetic altitude [m]", "altitude.png"),
        ("speed", "air-relative speed [m/s]", "speed.png"),
    ):
        fig, ax = plt.subplots(figsize=(8, 4.5))
        for b in traj.meta.get("bodies", []):
            ax.plot(*thin(t, traj.columns[f"{b['name']}.{key}"]), label=b["name"], lw=1.0)
        _mark(ax, marks, t0, t[-1])
        ax.set_xlabel("time [s]")
        ax.set_ylabel(label)
        ax.set_title(_heading(title, key))
        ax.grid(alpha=0.3)
        mark_phases_and_events(ax, spans, events)
        ax.legend(fontsize=8)
        fig.tight_layout()
        written.append(_save(fig, outdir / fname))
        plt.close(fig)
    canopies = [
        b["name"] for b in traj.meta.get("bodies", []) if f"{b['name']}.cds" in traj.columns
    ]
    if canopies:
        marks_end = max([m.time for m in marks], default=t0)
        hi = min(t[-1], marks_end + 0.25 * (marks_end - t0) + 2.0)
        mask = t <= hi
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
        for name in canopies:
            ax1.plot(t[mask], traj.columns[f"{name}.cds"][mask], label=name, lw=1.0)
            ax2.plot(t[mask], traj.columns[f"{name}.drag"][mask] / 1e3, label=name, lw=1.0)
        for ax in (ax1, ax2):
            _mark(ax, marks, t0, hi)
            ax.grid(alpha=0.3)
        ax1.set_ylabel("drag area CD*S [m^2]")
        ax2.set_ylabel("drag force [kN]")
        ax2.set_xlabel("time [s]")
        ax1.set_title(_heading(title, "canopy inflation"))
        ax1.legend(fontsize=8)
        fig.tight_layout()
        written.append(_save(fig, outdir / "canopy.png"))
        plt.close(fig)
    return written
