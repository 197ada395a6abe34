"""Extreme but finite deck values give a located answer, never a traceback or a silent
wrong one (every number of every bundled deck replaced by 1e300, -1e300, 1e-300, 1e200
through `posttraj check`: the one traceback left was a deployment's direction)."""

from __future__ import annotations

import dataclasses
import shutil
import warnings

import numpy as np
import pytest
from deck_helpers import DECKS, edit

from posttraj.deck.load import loads_deck
from posttraj.executive.run import simulate

DIRECTION = "direction = 1.0, 0.0, 0.0"


@pytest.mark.parametrize("scale", ["1e300", "1e-300"])
def test_a_deployment_direction_of_any_size_is_a_direction(scale):
    """(1e300, 0, 0): its norm overflowed (a RuntimeWarning, a traceback under -W error)
    and the executive's unit vector was (0, 0, 0), so the bag was not ejected; (1e-300,
    0, 0) underflowed to a norm of 0 and was refused as a zero direction."""
    text = (DECKS / "earth_droptest.deck").read_text()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scaled = loads_deck(edit(text, DIRECTION, f"direction = {scale}, 0.0, 0.0"), "x.deck")
    plain = loads_deck(text, "x.deck")
    v = []
    for deck in (scaled, plain):
        run = dataclasses.replace(deck.run, t_max=deck.run.initial.time + 1e-3)
        v.append(np.asarray(simulate(run).columns["main.v_BN_N[0]"])[0])
    assert v[0] == v[1]


@pytest.mark.parametrize("value", ["1e300", "0"])
def test_a_solver_max_iter_out_of_range_is_located(tmp_path, value):
    """max_iter = 1e300 passed check and `posttraj run` died with 'OverflowError: int too
    big to convert' in the compiled solver."""
    from click.testing import CliRunner

    from posttraj.cli import main

    text = edit((DECKS / "showcase.deck").read_text(), "max_iter = 50", f"max_iter = {value}")
    shutil.copytree(DECKS / "tables", tmp_path / "tables")
    path = tmp_path / "x.deck"
    path.write_text(text)
    result = CliRunner().invoke(main, ["check", str(path)])
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert "solver max_iter must be within 1..1,000,000" in result.output
    assert f"{path}:30:" in result.output


def test_a_campaign_too_large_to_hold_is_refused(tmp_path):
    """$montecarlo n = 1e15 (or -n 1e15) passed check, and posttraj mc listed every run id
    before the first run, filling the memory (no output for minutes)."""
    from click.testing import CliRunner

    from posttraj.cli import main

    text = (DECKS / "case3_montecarlo.deck").read_text()
    path = tmp_path / "big.deck"
    path.write_text(edit(text, "n = 100, seed", "n = 1e15, seed"))
    result = CliRunner().invoke(main, ["check", str(path)])
    assert result.exit_code == 1 and "n must be within 1..10,000,000, not 1e+15" in result.output
    path.write_text(text)
    result = CliRunner().invoke(
        main, ["mc", str(path), "-n", str(10**15), "-o", str(tmp_path / "c")]
    )
    assert result.exit_code == 1 and "n must be within 1..10,000,000" in result.output
