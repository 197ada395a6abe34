"""The resume command that ``posttraj mc`` prints on Ctrl-C parses back to the options of
the interrupted campaign (issue 14: it dropped ``--until``, so a resumed campaign ran all
-n runs instead of stopping at its rule)."""

from __future__ import annotations

import shlex

from posttraj import cli


def _parsed(cmd: str) -> dict:
    argv = shlex.split(cmd)
    assert argv[:2] == ["posttraj", "mc"]
    ctx = cli.mc.make_context("mc", argv[2:])
    return ctx.params


def test_resume_command_repeats_the_stopping_rule_and_run_options(tmp_path):
    extra = ["--workers", "2"] + cli._repeat_options(
        until="single riser.peak_tension:p99:1%",
        until_step=50,
        verify_k=3,
        batch_size=7,
        no_report=True,
    )
    cmd = cli._resume_command(
        "decks/my deck.deck", 400, 5, tmp_path / "out", ["run.dt=0.005"], extra
    )
    p = _parsed(cmd)
    assert p["deck"] == "decks/my deck.deck" and p["n"] == 400 and p["seed"] == 5
    assert p["until"] == "single riser.peak_tension:p99:1%" and p["until_step"] == 50
    assert p["verify_k"] == 3 and p["batch_size"] == 7 and p["no_report"] is True
    assert p["workers"] == 2 and list(p["overrides"]) == ["run.dt=0.005"]


def test_resume_command_leaves_defaults_out():
    assert cli._repeat_options(None, 100, 0, None, False) == []
    p = _parsed(cli._resume_command("d.deck", 10, 1, "o", [], []))
    assert p["until"] is None and p["verify_k"] == 0 and p["no_report"] is False
