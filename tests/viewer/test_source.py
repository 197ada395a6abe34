"""Output folder detection and Monte Carlo run choice."""

from __future__ import annotations

import pytest
from viewer_synth import MC_RUNS, WORST_RUN

from viewer.source import WORST, load_run, open_folder


def test_single_run_folder(run_dir):
    f = open_folder(run_dir)
    assert f.kind == "run" and not f.is_montecarlo
    df, meta = load_run(f)
    assert len(df) == 301 and [b["name"] for b in meta["bodies"]] == ["parachute", "lander"]
    assert f.resolve_run(None) is None and f.resolve_run(WORST) is None
    with pytest.raises(ValueError, match="holds one run, not a Monte Carlo campaign: --run 3"):
        f.resolve_run("3")  # was ignored: the one run shown as if it were run 3


def test_montecarlo_folder_and_worst_run(mc_dir):
    f = open_folder(mc_dir)
    assert f.is_montecarlo and f.run_ids == tuple(range(len(MC_RUNS)))
    assert f.worst_run_id() == WORST_RUN
    assert f.resolve_run(WORST) == WORST_RUN and f.resolve_run("3") == 3
    assert f.status(4) == "EP_MAX_ITER"
    with pytest.raises(ValueError, match="no trajectory"):
        f.resolve_run(17)
    df, _ = load_run(f, 4)
    assert df["time"].iloc[-1] == pytest.approx(1.5)


def test_not_an_output_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="neither"):
        open_folder(tmp_path)
