"""Each canopy's line-stretch and disreef marks are told apart in the plots.

A cluster's three mains disreef at the same times (cluster_3mains.deck: +10 s and +16 s
after their line stretches): every disreef was one purple dotted line, so the three
canopies' marks were one line, and the legend listed near-identical entries per stage.
Now each canopy has its own colour and marker symbol (in its own row near the top, so
coincident lines stay apart), the kind its line style, the disreef's stage is written
beside its marker, and the legend has one entry per canopy and kind.
"""

from __future__ import annotations

from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from posttraj.executive.result import EventRecord  # noqa: E402
from posttraj.io.plots import _mark, canopy_marks  # noqa: E402


def _cluster_events():
    events = []
    for k in (1, 2, 3):
        events.append(EventRecord(0.4 + 0.01 * k, f"main_{k}.line_stretch", "inflation"))
        events.append(EventRecord(10.4, f"main_{k}.disreef", "inflation", "reef_2", 200.0))
        events.append(EventRecord(16.4, f"main_{k}.disreef", "inflation", "full", 787.0))
    events.append(EventRecord(0.4, "riser_1.taut", "inflation"))
    return SimpleNamespace(events=sorted(events, key=lambda e: e.time))  # as a run logs them


def test_each_canopys_marks_have_their_own_colour_and_marker():
    marks = canopy_marks(_cluster_events())
    assert len(marks) == 9
    disreefs = [m for m in marks if m.label.endswith("disreef")]
    at_10 = [m for m in disreefs if m.time == 10.4]
    assert len({(m.colour, m.marker) for m in at_10}) == 3  # three canopies, told apart
    assert len({m.level for m in at_10}) == 3  # each in its own row
    assert {m.note for m in disreefs} == {"reef_2", "full"}
    for k in (1, 2, 3):  # one canopy: one colour and marker for all its marks
        own = [m for m in marks if m.label.startswith(f"main_{k} ")]
        assert len({(m.colour, m.marker) for m in own}) == 1
    stretch = next(m for m in marks if m.label == "main_1 line stretch")
    assert stretch.style != disreefs[0].style  # the kind is the line style


def test_the_legend_names_each_canopy_and_kind_once_and_the_stages_are_written():
    fig, ax = plt.subplots()
    ax.plot([0.0, 20.0], [0.0, 1.0], label="riser_1")
    _mark(ax, canopy_marks(_cluster_events()), 0.0, 20.0)
    handles, labels = ax.get_legend_handles_labels()
    plt.close(fig)
    assert labels == [
        "riser_1",
        "main_1 line stretch",
        "main_2 line stretch",
        "main_3 line stretch",
        "main_1 disreef",
        "main_2 disreef",
        "main_3 disreef",
    ]
    shown = {
        (h.get_color(), h.get_marker())
        for h, lab in zip(handles, labels, strict=True)
        if "main" in lab
    }
    assert len(shown) == 3
    notes = [t.get_text().strip() for t in ax.texts]
    assert sorted(notes) == ["full"] * 3 + ["reef_2"] * 3


def test_the_marks_colours_are_not_the_curves():
    """The first marks were tab:red, tab:purple, tab:brown: the colours of the 4th to
    6th curves (a cluster's legs), so a leg and a canopy's marks looked alike."""
    import matplotlib as mpl

    cycle = {mpl.colors.to_hex(c) for c in mpl.rcParams["axes.prop_cycle"].by_key()["color"]}
    tab = {mpl.colors.to_hex(f"tab:{n}") for n in ("red", "purple", "brown", "olive", "cyan")}
    marks = {mpl.colors.to_hex(m.colour) for m in canopy_marks(_cluster_events())}
    assert not marks & (cycle | tab)
