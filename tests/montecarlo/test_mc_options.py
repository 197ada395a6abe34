"""``posttraj mc`` options refused before the output folder is touched, and what
``--trajectories ids:`` keeps: ids beyond N are said at the end (a campaign can be
extended, so they are not refused), and a resume with new ids writes their full files."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from mc_common import MC_DECK, SHORT

from posttraj import cli
from posttraj.io import campaign as fio

SETS = [a for s in SHORT for a in ("--set", s)]


def _mc(*args):
    return CliRunner().invoke(cli.main, ["mc", str(MC_DECK), *SETS, *args])


@pytest.fixture(scope="module")
def lhs_deck(tmp_path_factory):
    p = tmp_path_factory.mktemp("lhs") / "lhs.deck"
    p.write_text(MC_DECK.read_text().replace("sampling = 'random'", "sampling = 'lhs'"))
    return p


@pytest.mark.parametrize(
    "args, message",
    [
        (["--seed", "-1"], "'--seed': -1 is not in the range"),  # every run was 'exception'
        (["--seed", str(2**64)], "is not in the range"),  # a traceback (int64 column)
        (["--verify-dt", "-2"], "'--verify-dt': -2 is not in the range"),  # ignored silently
        (["--until-step", "1", "--until", "lander.final_speed:p50:5%"], "'--until-step'"),
        (["--scheduler", "tcp://127.0.0.1:1", "--scheduler-timeout", "-1"], "must be a number"),
    ],
)
def test_bad_option_is_a_usage_error_before_any_file(tmp_path, args, message):
    out = tmp_path / "o"
    r = _mc("-n", "4", "-o", str(out), *args)
    assert r.exit_code == 2, r.output
    assert message in r.output and "Traceback" not in r.output
    assert not out.exists()


def test_until_on_a_latin_hypercube_is_refused_before_any_file(tmp_path, lhs_deck):
    out = tmp_path / "o"
    r = CliRunner().invoke(
        cli.main,
        ["mc", str(lhs_deck), *SETS, "-n", "4", "-o", str(out), "--until", "lander.final_speed:p50:5%"],
    )  # fmt: skip
    assert r.exit_code == 1 and "--until needs random sampling" in r.output
    assert "parachute.cd" in r.output  # names the Latin hypercube dispersions
    assert not out.exists()  # it was refused after the lock, manifest and nominal run


@pytest.fixture(scope="module")
def six_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("ids") / "c"
    r = _mc("-n", "6", "--seed", "3", "--workers", "1", "-o", str(out), "--no-report",
            "--trajectories", "ids:99")  # fmt: skip
    return out, r


def test_ids_beyond_the_campaign_are_said_at_the_end(six_runs):
    out, r = six_runs
    assert r.exit_code == 0, r.output
    assert "warning: --trajectories ids: no full trajectory kept for run ids 99" in r.output
    assert "-n 100 or more" in r.output
    assert not (out / "runs").exists()


def test_resume_with_new_ids_writes_their_full_trajectories(six_runs):
    out, _ = six_runs
    # the campaign is complete: before, "ran 0, skipped 6" and no file for run 2, silently
    r = _mc("-n", "6", "--seed", "3", "--workers", "1", "-o", str(out), "--no-report",
            "--trajectories", "ids:2,4")  # fmt: skip
    assert r.exit_code == 0, r.output and "warning" not in r.output
    for rid in (2, 4):
        assert fio.full_path(out, rid).exists()
    assert not fio.full_path(out, 3).exists()
    m = json.loads((out / "manifest.json").read_text())
    assert sorted(m["full_files"]) == ["2", "4"]
    from posttraj.montecarlo.replay import compare, replay

    row, traj, _ = replay(out, 2)
    cmp = compare(out, 2, row, traj)
    assert cmp.identical and "full trajectory" in cmp.matched


def test_a_refused_smaller_n_leaves_the_manifest_as_it_was(six_runs):
    out, _ = six_runs
    before = (out / "manifest.json").read_bytes()
    r = _mc("-n", "4", "--seed", "3", "-o", str(out), "--no-report")
    assert r.exit_code == 1 and "more than n = 4" in r.output
    # it was rewritten with n = 4 and state 'running': replay of run 5 was then refused
    assert (out / "manifest.json").read_bytes() == before
    assert json.loads(before)["n"] == 6
