"""Command-line paths that are not what a command needs: a folder without decks, an
output folder that is a file or lies under one. Each is a clear message and exit 1 (the
documented deck / output-folder code), never a traceback, never exit 0 for nothing done,
never exit 2 (which means a run failed physically)."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from posttraj.cli import main

ROOT = Path(__file__).resolve().parents[2]
CASE2 = (ROOT / "decks" / "case2_pointmass.deck").read_text()


def _invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def _deck(tmp_path, name="short.deck") -> Path:
    deck = tmp_path / name
    deck.write_text(
        CASE2.replace("t_max = 60.0", "t_max = 0.05").replace("value = 60.0", "value = 0.05")
    )
    return deck


def test_a_folder_without_decks_is_an_error_not_a_silent_ok(tmp_path):
    empty = tmp_path / "no decks here"
    empty.mkdir()
    (empty / "notes.txt").write_text("x")
    (empty / "sub.deck").mkdir()  # a folder named like a deck is not a deck
    for command in ("check", "run"):
        res = _invoke(command, empty)
        assert res.exit_code == 1, (command, res.output)
        assert f"{empty}: no *.deck file in this folder" in res.output
        assert res.exception is None or isinstance(res.exception, SystemExit)


def test_an_empty_folder_beside_a_good_deck_still_fails_the_command(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    res = _invoke("check", empty, _deck(tmp_path))
    assert res.exit_code == 1 and "OK " in res.output and "no *.deck file" in res.output


def test_run_output_folder_that_is_a_file_exits_1(tmp_path):
    deck = _deck(tmp_path)
    afile = tmp_path / "afile"
    afile.write_text("keep me")
    res = _invoke("run", deck, "-o", afile, "--no-plots")
    assert res.exit_code == 1, res.output  # was click's usage error, exit 2
    assert "afile exists and is not a folder" in res.output
    assert afile.read_text() == "keep me"


def test_run_output_folder_under_a_file_is_a_message_not_a_traceback(tmp_path):
    deck = _deck(tmp_path)
    afile = tmp_path / "afile"
    afile.write_text("keep me")
    res = _invoke("run", deck, "-o", afile / "sub" / "deeper", "--no-plots")
    assert res.exit_code == 1, res.output  # was FileExistsError from mkdir
    assert not isinstance(res.exception, OSError)
    assert (
        f"cannot write the results to {afile / 'sub' / 'deeper'}: {afile} is a file" in res.output
    )
    assert afile.read_text() == "keep me"


def test_mc_and_replay_folders_that_are_files_exit_1(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    res = _invoke("mc", _deck(tmp_path), "-n", "2", "-o", afile / "x")
    assert res.exit_code == 1 and f"{afile} is a file, not a folder" in res.output
    for folder in (afile, tmp_path / "missing"):
        res = _invoke("replay", folder, "1")
        assert res.exit_code == 1, res.output  # 'not a campaign folder' is exit 1
        assert "not a Monte Carlo campaign folder" in res.output


def test_run_interrupted_says_what_is_kept_and_exits_130(tmp_path, monkeypatch):
    """Ctrl-C in posttraj run was click's 'Aborted!' (exit 1, the bad-deck code) or,
    inside a compiled phase, a segfault (tests/cli/test_interrupt.py)."""
    import posttraj.batch

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(posttraj.batch, "run_deck", interrupted)
    res = _invoke("run", _deck(tmp_path), "-o", tmp_path / "out")
    assert res.exit_code == 130, res.output
    assert "interrupted:" in res.output and "keeps what it held before" in res.output


def test_overwrite_never_replaces_the_working_folder_the_deck_or_foreign_files(
    tmp_path, monkeypatch
):
    """`posttraj run my.deck -o . --overwrite` (the refusal without it said "give
    --overwrite to replace it") replaced the working folder as a whole: the deck and the
    user's notes.txt beside it were deleted."""
    proj = tmp_path / "proj"
    proj.mkdir()
    deck = _deck(proj, "my.deck")
    (proj / "notes.txt").write_text("precious")
    (proj / "foreign").mkdir()
    (proj / "foreign" / "a.txt").write_text("mine")
    monkeypatch.chdir(proj)
    for target, message in [
        (".", "is or holds the working folder"),
        ("..", "is or holds the working folder"),
        ("foreign", "holds files that are not a posttraj run (a.txt)"),
    ]:
        res = _invoke("run", "my.deck", "-o", target, "--overwrite", "--no-plots")
        assert res.exit_code == 1 and message in res.output, (target, res.output)
    assert (proj / "notes.txt").read_text() == "precious" and deck.is_file()
    assert (proj / "foreign" / "a.txt").read_text() == "mine"
    # a run folder: a deck run from inside it may not replace it either
    assert _invoke("run", "my.deck", "-o", "out", "--no-plots").exit_code == 0
    res = _invoke("run", "out/my.deck", "-o", "out", "--overwrite", "--no-plots")
    assert res.exit_code == 1 and "holds out/my.deck, which this run reads" in res.output
    # another deck's run folder is still replaced with --overwrite
    other = _deck(proj, "other.deck")
    assert _invoke("run", other, "-o", "out", "--overwrite", "--no-plots").exit_code == 0
    assert (proj / "out" / "other.deck").is_file() and not (proj / "out" / "my.deck").exists()


def test_run_rerun_without_a_reachable_viewer_warns_and_keeps_the_run(tmp_path, monkeypatch):
    """`posttraj run --rerun` with no viewer executable on PATH (a virtual environment
    used without activating it) or nothing listening at $POSTTRAJ_RERUN_URL raised a
    RuntimeError traceback at the first block of rows and lost the run."""
    pytest.importorskip("rerun")
    import viewer.rerun_app

    class Unreachable:
        def connect_grpc(self, url, default_blueprint=None):
            raise RuntimeError("gRPC has been unable to connect for 6s\nmore lines")

    monkeypatch.setattr(viewer.rerun_app, "recording", lambda **kw: Unreachable())
    monkeypatch.setenv("POSTTRAJ_RERUN_URL", "rerun+http://127.0.0.1:1/proxy")
    res = _invoke("run", _deck(tmp_path), "-o", tmp_path / "out", "--rerun", "--no-plots")
    assert res.exit_code == 0, res.output
    assert res.output.count("warning: cannot stream to a rerun viewer (gRPC has been") == 1
    assert (tmp_path / "out" / "trajectory.parquet").is_file()


def test_check_warns_of_a_phase_ending_after_t_max(tmp_path):
    """A phase ending at t = 100 s with t_max = 60 s passed check with a plain OK; every
    run of it stops at t_max, status MAX_TIME, exit 2."""
    deck = tmp_path / "late.deck"
    deck.write_text(CASE2.replace("value = 60.0", "value = 100.0"))
    res = _invoke("check", deck)
    assert res.exit_code == 0 and "OK " in res.output
    assert (
        "phase 'descent' ends at t = 100 s, after run.t_max = 60 s: the run will stop "
        "at t_max with status MAX_TIME" in res.output
    )
    assert "warning" not in _invoke("check", ROOT / "decks" / "case2_pointmass.deck").output


def test_run_of_a_deck_with_dispersions_says_it_is_the_nominal_run(tmp_path):
    """posttraj run of a Monte Carlo deck ran the nominal and said nothing of its
    dispersions (a user could take one OK for the campaign)."""
    text = (ROOT / "decks" / "case3_montecarlo.deck").read_text()
    deck = tmp_path / "mc.deck"
    deck.write_text(
        text.replace("t_max = 60.0", "t_max = 0.05").replace("value = 60.0", "value = 0.05")
    )
    res = _invoke("run", deck, "-o", tmp_path / "out", "--no-plots")
    assert res.exit_code == 0, res.output
    assert "note: this is the nominal run; the deck's" in res.output
    assert "dispersion(s) are drawn by posttraj mc" in res.output
    assert (
        "note:" not in _invoke("run", _deck(tmp_path), "-o", tmp_path / "o2", "--no-plots").output
    )


@pytest.mark.parametrize(
    ("value", "direction", "warned"),
    [(9000.0, "falling", True), (8000.0, "falling", False), (8000.0, "rising", True)],
)
def test_check_warns_of_an_altitude_end_on_the_side_the_start_is(
    tmp_path, value, direction, warned
):
    """A first phase ending on the lander's altitude falling through 9000 m, the lander
    starting at 8400 m, passed check with a plain OK; the run went on to t_max (MAX_TIME,
    exit 2).  Now check warns; falling through 8000 m (reachable) is not warned."""
    deck = tmp_path / "side.deck"
    end = f"end = 'altitude', target = 'lander', value = {value}, direction = '{direction}'"
    deck.write_text(CASE2.replace("end = 'time', value = 60.0", end))
    res = _invoke("check", deck)
    assert res.exit_code == 0 and "OK " in res.output
    said = "but lander starts at 8400 m, on the side it crosses to" in res.output
    assert said is warned, res.output
    if warned:
        past = "climbs above 9000 m" if direction == "falling" else "falls below 8000 m"
        assert f"it ends only if lander first {past}" in res.output


def test_check_warns_of_a_stretch_line_that_does_not_end_on_its_canopy(tmp_path):
    """cluster_3mains with main_1's stretch_line = 'leg_1' (a capsule leg) passed check: its
    inflation would start when that leg goes taut."""
    text = (ROOT / "decks" / "cluster_3mains.deck").read_text()
    old = "body = 'main_1', stretch_line = 'riser_1'"
    assert old in text
    deck = tmp_path / "stretch.deck"
    deck.write_text(text.replace(old, "body = 'main_1', stretch_line = 'leg_1'"))
    res = _invoke("check", deck)
    assert res.exit_code == 0
    assert (
        "canopy 'main_1' starts inflating when line 'leg_1' goes taut, but that line runs "
        "from 'riser_conf' to 'capsule.leg_1': neither end is on 'main_1'" in res.output
    )
    assert "warning" not in _invoke("check", ROOT / "decks" / "cluster_3mains.deck").output
