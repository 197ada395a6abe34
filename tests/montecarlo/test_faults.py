"""Faults: failing runs, a worker process dying (injected runner or killed from outside),
the whole campaign SIGKILLed then resumed, Ctrl-C, the parent killed alone, a second
campaign on a locked folder; each ends with exactly N rows and the right statuses.

What is in flight when a test acts is decided by a gated runner (runs from an id on
wait for a file the test creates), never by sleeps.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
from dataclasses import replace
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from mc_common import MC_DECK, POSTTRAJ, SHORT, sha
from mc_runners import CrashAt, GateFrom, alive, children, cli_with_runner, rows_in_parts, wait_for

from posttraj.deck.spec import DispersionSpec
from posttraj.montecarlo.campaign import Campaign, CampaignError, run_campaign


def rows(out) -> list[dict]:
    return pq.read_table(Path(out) / "samples.parquet").to_pylist()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An undisturbed 16-run campaign to compare the disturbed ones with."""
    out = tmp_path_factory.mktemp("ref") / "ref"
    run_campaign(MC_DECK, 16, 5, out, workers=2, overrides=SHORT, nominal=False)
    return out


def test_bad_samples_and_exceptions_are_rows(short_deck, tmp_path):
    # -5 kg is impossible (the engine refuses it); "heavy" cannot be set on a float
    # path (an exception while applying the dispersions)
    mass = DispersionSpec("lander.mass", "choice", 761.0, choices=(761.0, -5.0))
    cd = DispersionSpec("parachute.cd", "choice", 0.46, choices=(0.46, 0.46, 0.46, "heavy"))
    deck = replace(short_deck, dispersions=short_deck.dispersions + (mass, cd))
    res = run_campaign(deck, 8, 9, tmp_path / "bad", workers=2, batch_size=3, nominal=False)
    r = rows(tmp_path / "bad")
    assert [x["run_id"] for x in r] == list(range(8)) and sum(res.counts.values()) == 8
    raised = [x for x in r if x["status"] == "exception"]
    assert any("while applying the dispersions" in x["reason"] for x in raised)
    assert all(x["reason"] for x in raised)
    negative = [x for x in r if x["input.lander.mass"] == -5.0]
    assert negative and len(negative) < 8  # both choices were drawn
    for x in negative:
        assert x["status"] != "ok" and x["reason"], x  # rejected or failed, with a reason
    from posttraj.io.campaign import trajectory_run_ids

    have = set(trajectory_run_ids(tmp_path / "bad"))
    assert have == {x["run_id"] for x in r if x["status"] != "exception"}


def test_worker_dying_on_one_run(reference, tmp_path):
    """Run 5 kills its worker every time (os._exit, like a segfault): it alone is
    'worker_died'; the runs that shared its pool are retried and equal the reference."""
    res = run_campaign(
        MC_DECK,
        16,
        5,
        tmp_path / "crash",
        workers=2,
        batch_size=3,
        overrides=SHORT,
        nominal=False,
        runner=CrashAt(frozenset({5})),
    )
    r, ref = rows(tmp_path / "crash"), rows(reference)
    assert [x["run_id"] for x in r] == list(range(16))
    assert r[5]["status"] == "worker_died" and "died" in r[5]["reason"]
    assert 5 in res.retried and res.pools_started >= 3
    for a, b in zip(r, ref, strict=True):
        if a["run_id"] != 5:
            assert a == b


def test_worker_killed_from_outside(reference, tmp_path):
    """SIGKILL one worker while runs 4.. are held in flight: the pool is renewed, the
    lost runs are retried, the result equals the undisturbed campaign."""
    out = tmp_path / "killed"
    gate = tmp_path / "gate"
    killed = []

    def killer():
        wait_for(lambda: rows_in_parts(out) >= 4 and len(children(os.getpid())) == 2, what="parts")
        pid = children(os.getpid())[0]
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)
        gate.touch()

    th = threading.Thread(target=killer, daemon=True)
    th.start()
    res = run_campaign(
        MC_DECK,
        16,
        5,
        out,
        workers=2,
        batch_size=2,
        overrides=SHORT,
        nominal=False,
        runner=GateFrom(4, str(gate)),
    )
    th.join(30)
    assert killed, "no worker was killed"
    assert res.retried and res.pools_started >= 2
    assert sha(out / "samples.parquet") == sha(reference / "samples.parquet")


def _mc_args(out, extra=()):
    return [
        "mc",
        str(MC_DECK),
        "-n",
        "16",
        "--seed",
        "5",
        "--workers",
        "2",
        "--batch-size",
        "2",
        "-o",
        str(out),
        "--no-report",
        *extra,
    ] + [a for s in SHORT for a in ("--set", s)]


def test_sigkill_campaign_then_resume(reference, tmp_path):
    out, gate = tmp_path / "sigkill", tmp_path / "never"
    proc = subprocess.Popen(
        cli_with_runner(f"GateFrom(6, {str(gate)!r})") + _mc_args(out),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        wait_for(lambda: rows_in_parts(out) >= 6, what="6 runs done")
        os.killpg(proc.pid, signal.SIGKILL)  # the campaign and its workers, mid-flight
        proc.wait(30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "samples.parquet").exists()
    assert rows_in_parts(out) == 6  # every part file is whole; runs 6.. were held
    r = subprocess.run([POSTTRAJ, *_mc_args(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "ran 10, skipped 6" in r.stdout
    assert [x["run_id"] for x in rows(out)] == list(range(16))
    assert sha(out / "samples.parquet") == sha(reference / "samples.parquet")
    assert not list(out.rglob(".*.tmp"))


def test_ctrl_c_says_what_is_safe_and_how_to_resume(reference, tmp_path):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) while runs
    6.. are in flight: exit 130, '6 of 16 runs are safe', the exact resume command;
    the manifest says interrupted; no worker is left; the printed command finishes it."""
    out, gate = tmp_path / "ctrlc", tmp_path / "never"
    proc = subprocess.Popen(
        cli_with_runner(f"GateFrom(6, {str(gate)!r})") + _mc_args(out),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        wait_for(lambda: rows_in_parts(out) >= 6 and len(children(proc.pid)) == 2, what="runs")
        workers = children(proc.pid)
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "Aborted" not in stderr
    assert "6 of 16 runs are safe" in stderr
    cmd = stderr.split("resume with:\n", 1)[1].strip().splitlines()[0]
    assert cmd.startswith("posttraj mc ") and "--seed 5" in cmd and str(out) in cmd
    m = json.loads((out / "manifest.json").read_text())
    assert m["state"] == "interrupted" and m["rows"] == 6
    wait_for(lambda: not any(alive(p) for p in workers), 30, "workers to exit")
    import shlex

    argv = shlex.split(cmd)
    r = subprocess.run(
        [POSTTRAJ, *argv[1:], "--no-report"], capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr
    assert "ran 10, skipped 6" in r.stdout
    assert sha(out / "samples.parquet") == sha(reference / "samples.parquet")
    assert json.loads((out / "manifest.json").read_text())["state"] == "complete"


def test_workers_exit_when_the_parent_is_killed(tmp_path):
    """SIGKILL of the parent alone (the OOM killer): its pool workers exit too."""
    out, gate = tmp_path / "orphans", tmp_path / "never"
    proc = subprocess.Popen(
        cli_with_runner(f"GateFrom(2, {str(gate)!r})") + _mc_args(out),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        wait_for(lambda: rows_in_parts(out) >= 2 and len(children(proc.pid)) == 2, what="runs")
        workers = children(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)  # the parent only
        proc.wait(30)
        wait_for(lambda: not any(alive(p) for p in workers), 60, "orphaned workers to exit")
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def test_second_campaign_on_a_locked_folder(tmp_path):
    """While a campaign holds the folder, another says who holds it and exits 1."""
    out = tmp_path / "locked"
    camp = Campaign.prepare(MC_DECK, 4, 5, out, overrides=SHORT)
    with camp.open(command="posttraj mc held-by-the-test"):
        r = subprocess.run([POSTTRAJ, *_mc_args(out)], capture_output=True, text=True, timeout=120)
        assert r.returncode == 1 and "Traceback" not in r.stderr
        assert f"pid {os.getpid()}" in r.stderr and "held-by-the-test" in r.stderr
        with pytest.raises(CampaignError, match="in use by another campaign"):
            Campaign.prepare(MC_DECK, 4, 5, out, overrides=SHORT).open()
    # released: the same folder opens again
    Campaign.prepare(MC_DECK, 4, 5, out, overrides=SHORT).open().close()


def test_ctrl_c_in_the_scheduler_is_taken_at_a_safe_point():
    """SIGINT while tasks are in flight only marks the interrupt; the scheduler's loop
    raises it between its waits (never inside concurrent.futures, where it could leave a
    lock held and hang the kill path); a second Ctrl-C raises at once; the handler is
    restored after."""
    from posttraj.montecarlo.scheduler import _DeferredInterrupt

    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        with _DeferredInterrupt() as intr:
            signal.raise_signal(signal.SIGINT)  # no exception here
            assert intr.hit
            intr.check()
    assert signal.getsignal(signal.SIGINT) is before
    with pytest.raises(KeyboardInterrupt):
        with _DeferredInterrupt():
            signal.raise_signal(signal.SIGINT)
            signal.raise_signal(signal.SIGINT)  # the second one raises
    with pytest.raises(KeyboardInterrupt):  # a Ctrl-C just before the end is not lost
        with _DeferredInterrupt():
            signal.raise_signal(signal.SIGINT)
    assert signal.getsignal(signal.SIGINT) is before
