"""``simulate(run, keep_rows=...)`` (what a Monte Carlo campaign runs): the columns at the
kept rows are those of the run with every row kept, bit for bit, and what a run reads
from its rows (table range exits, the largest swing and angle of attack, paid-out lengths)
still comes from every row.

Reference: the same run with every row kept (the rows the engine computes do not depend
on which are kept)."""

from __future__ import annotations

import dataclasses
import functools
import warnings
from pathlib import Path

import numpy as np
import pytest

from posttraj.deck.load import load_deck
from posttraj.executive.run import simulate
from posttraj.io.results import summarize
from posttraj.montecarlo.worker import coarse_rows

from .test_canopy import _bag_run
from .test_table_ranges import _fall, _pitch

DECKS = Path(__file__).resolve().parents[2] / "decks"


def _deck(name, t_max):
    run = load_deck(DECKS / name).run
    return dataclasses.replace(run, t_max=t_max)


def _runs():
    pitch, _ = _pitch(5.0)  # a 6DOF body leaving its coefficient table's alpha range
    return {
        "atmosphere exit": _fall(800.0),
        "alpha exit, swing": pitch,
        "bag deployment": dataclasses.replace(_bag_run(), t_max=0.6),
        "cluster, stages": _deck("cluster_3mains.deck", 2.0),
        "case 3": _deck("case3_montecarlo.deck", 3.0),
    }


KEEPS = {
    "grid 0.1 s": functools.partial(coarse_rows, dt=0.1),
    "every 7th": lambda t: np.unique(np.append(np.arange(0, len(t), 7), len(t) - 1)),
    "last row": lambda t: np.arange(len(t) - 1, len(t)),
}


def _bits(a):
    a = np.asarray(a)
    return a.view(np.uint64) if a.dtype == np.float64 else a


def _summary(traj):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        s = summarize(traj)
    s["solver"].pop("wall_time_s", None)
    s.pop("canopies", None)  # documented as read from the output rows
    return s


@pytest.fixture(scope="module")
def full_runs():
    return {name: (run, simulate(run)) for name, run in _runs().items()}


@pytest.mark.parametrize("keep", list(KEEPS))
@pytest.mark.parametrize("name", list(_runs()))
def test_kept_rows_are_the_full_runs_rows_bit_for_bit(full_runs, name, keep):
    run, full = full_runs[name]
    part = simulate(run, keep_rows=KEEPS[keep])
    idx = KEEPS[keep](full.time)
    assert len(idx) < len(full.time)
    assert list(part.columns) == list(full.columns)
    for col, values in full.columns.items():
        a, b = np.asarray(values)[idx], np.asarray(part.columns[col])
        assert a.dtype == b.dtype and np.array_equal(_bits(a), _bits(b)), col
    assert part.units == full.units
    assert repr(part.events) == repr(full.events) and part.warnings == full.warnings
    assert part.status is full.status and part.reason == full.reason
    assert repr(_summary(part)) == repr(_summary(full))


def test_extremes_and_exits_come_from_every_row(full_runs):
    """Kept at its last row only, the pitching body's largest swing and angle of attack and
    its exit from the alpha table are those of every row, not of the one kept."""
    run, full = full_runs["alpha exit, swing"]
    last = simulate(run, keep_rows=KEEPS["last row"])
    assert len(last.time) == 1
    s_full, s_last = _summary(full)["bodies"]["b"], _summary(last)["bodies"]["b"]
    assert s_last["max_alpha_total_deg"] == s_full["max_alpha_total_deg"]
    assert s_last["max_alpha_total_time"] == s_full["max_alpha_total_time"] < run.t_max - 1
    assert s_last["max_swing_deg"] == s_full["max_swing_deg"]
    # the kept row alone would say something else
    assert np.degrees(last.columns["b.alpha_total"][0]) < s_full["max_alpha_total_deg"] - 0.1
    assert [e for e in last.events if e.event == "b.coefficients_range"]
    bag_run, bag = full_runs["bag deployment"]
    kept = simulate(bag_run, keep_rows=KEEPS["every 7th"])
    idx = KEEPS["every 7th"](bag.time)
    # the running maximum of the paid-out length is over every row
    assert np.array_equal(kept["suspension.paid_out"], bag["suspension.paid_out"][idx])


def test_keep_rows_with_a_live_viewer_is_refused():
    with pytest.raises(ValueError, match="keep_rows and on_chunk"):
        simulate(_fall(800.0, t_end=0.1), keep_rows=KEEPS["last row"], on_chunk=print)


def test_coarse_grid_keeps_a_row_per_grid_time_when_output_dt_does_not_divide_it():
    # output_dt 0.05 s and --coarse-dt 0.07 s: only rows *at* a multiple of 0.07 were
    # kept, so the coarse trajectory had a row every 0.35 s (7 rows over 2 s, not 29);
    # with output_dt 0.013 s and the default 0.1 s, one every 1.3 s
    t = np.arange(41) * 0.05
    idx = coarse_rows(t, 0.07)
    grid = np.arange(29) * 0.07
    want = [int(np.searchsorted(t, g - 1e-9)) for g in grid] + [40]
    assert idx.tolist() == sorted(set(want))
    assert len(idx) == 29 and np.all(np.diff(t[idx]) <= 0.1 + 1e-12)
    t2 = np.arange(4616) * 0.013  # 60 s
    assert np.max(np.diff(t2[coarse_rows(t2, 0.1)])) <= 0.1 + 0.013
    # a grid the rows divide keeps exactly the rows at its multiples (and the last)
    t3 = np.sort(np.concatenate([np.arange(601) * 0.01, [0.7126, 3.0]]))
    idx3 = coarse_rows(t3, 0.1)
    assert np.allclose(t3[idx3], np.arange(61) * 0.1, rtol=0, atol=1e-12)
