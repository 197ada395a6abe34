"""Campaigns: same seed -> identical samples.parquet (1 worker, 2 workers, Dask LocalCluster);
replay equals the campaign bit for bit; the dataset layout the viewer reads."""

from __future__ import annotations

import gc
import json
import subprocess

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from mc_common import MC_DECK, POSTTRAJ, SHORT, same_table, sha

from posttraj.io.campaign import campaign_row, read_trajectory_table
from posttraj.montecarlo.campaign import CampaignError, OutputPolicy, run_campaign
from posttraj.montecarlo.replay import replay, row_differences, trajectory_differences

N = 10
SEED = 77
POLICY = OutputPolicy(full="ids", full_ids=frozenset({7}))  # --trajectories ids:7


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory):
    out = tmp_path_factory.mktemp("mc") / "w1"
    res = run_campaign(
        MC_DECK,
        N,
        SEED,
        out,
        workers=1,
        batch_size=3,
        overrides=SHORT,
        outputs=POLICY,
    )
    return out, res


def test_layout_and_rows(one_worker):
    out, res = one_worker
    assert res.n == N and sum(res.counts.values()) == N
    assert res.pools_started == 1  # the pool started before the nominal run is the one used
    t = pq.read_table(out / "samples.parquet")
    assert t["run_id"].to_pylist() == list(range(N))
    for col in (
        "seed",
        "status",
        "reason",
        "single_riser.peak_tension",
        "single_riser.peak_tension_time",
        "lander.final_altitude",
        "lander.final_speed",
        "lander.max_swing_deg",
        "input.parachute.cd",
        "input.initial.lander.heading",
        "solver.steps",
    ):
        assert col in t.column_names, col
    assert set(t["seed"].to_pylist()) == {SEED}
    assert t.schema.field("single_riser.peak_tension").metadata[b"unit"] == b"N"
    for i in range(N):
        traj = read_trajectory_table(out, i)
        assert traj.num_rows > 1 and "single_riser.tension" in traj.column_names
        assert traj.schema.field("single_riser.tension").type == pa.float32()
        assert traj.schema.field("lander.r_BN_N[0]").type == pa.float64()
    m = json.loads((out / "manifest.json").read_text())
    assert (
        m["n"] == N
        and m["seed"] == SEED
        and m["state"] == "complete"
        and len(m["dispersions"]) == 14
    )
    assert (out / "samples").is_dir()  # the parts stay: the record samples.parquet is built from
    assert sorted(p.name for p in out.glob("runs/*/full.parquet")) == ["full.parquet"]
    assert (out / "runs" / "run_id=7" / "full.parquet").exists()
    import duckdb

    q = duckdb.sql(
        f"select count(distinct run_id) from read_parquet('{out}/trajectories/part-*.parquet')"
    ).fetchall()[0]
    assert q[0] == N


def test_two_workers_same_bytes(one_worker, tmp_path):
    out1, _ = one_worker
    out2 = tmp_path / "w2"
    run_campaign(MC_DECK, N, SEED, out2, workers=2, batch_size=2, overrides=SHORT, outputs=POLICY)
    assert sha(out2 / "samples.parquet") == sha(out1 / "samples.parquet")
    for i in range(N):
        assert same_table(read_trajectory_table(out1, i), read_trajectory_table(out2, i))


def test_dask_local_cluster_same_bytes(one_worker, tmp_path):
    from dask.distributed import Client, LocalCluster

    out1, _ = one_worker
    out3 = tmp_path / "dask"
    with (
        LocalCluster(
            processes=True,
            n_workers=2,
            threads_per_worker=1,
            dashboard_address="127.0.0.1:0",  # None still tries 8787
        ) as cluster,
        Client(cluster) as client,
    ):
        ex = client.get_executor(pure=False)
        res = run_campaign(
            MC_DECK,
            N,
            SEED,
            out3,
            executor=ex,
            workers=2,
            batch_size=4,
            overrides=SHORT,
            outputs=POLICY,
        )
        workers = set(pq.read_table(out3 / "timings.parquet")["worker"].to_pylist())
        gc.collect()
        client.run_on_scheduler(len, [])  # a loop round trip: the releases queued before it ran
        assert not client.futures  # no task's future outlives the campaign
    assert res.pools_started == 0  # the dask executor did the work
    assert len(workers) >= 1
    assert sha(out3 / "samples.parquet") == sha(out1 / "samples.parquet")


def test_replay_bit_for_bit(one_worker, tmp_path):
    out, _ = one_worker
    for rid in (0, 7):
        row, traj, run = replay(out, rid)
        assert row_differences(row, campaign_row(out, rid)) == []
        stored = read_trajectory_table(out, rid)
        assert trajectory_differences(traj, stored, coarse_dt=0.1) == []
    assert trajectory_differences(traj, out / "runs" / "run_id=7" / "full.parquet") == []
    # CLI: replay and write the run as a deck; that deck alone gives the same trajectory
    deck = tmp_path / "run7.deck"
    r = subprocess.run(
        [POSTTRAJ, "replay", str(out), "7", "--write-deck", str(deck)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert "identical to the campaign's row and trajectory and full trajectory (bit for bit)" in (
        r.stdout
    )
    from posttraj.deck.load import load_deck
    from posttraj.executive.run import simulate

    assert load_deck(deck).run == run
    assert (
        trajectory_differences(
            simulate(load_deck(deck).run), out / "runs" / "run_id=7" / "full.parquet"
        )
        == []
    )


def test_rerun_same_folder_skips_and_extends(one_worker, tmp_path):
    out1, _ = one_worker
    out = tmp_path / "ext"
    kw = dict(workers=1, overrides=SHORT, nominal=False, outputs=POLICY)
    run_campaign(MC_DECK, 4, SEED, out, **kw)
    res = run_campaign(MC_DECK, 4, SEED, out, **kw)
    assert res.ran == 0 and res.skipped == 4
    res = run_campaign(MC_DECK, N, SEED, out, **kw)  # random sampling: extendable
    assert res.ran == N - 4
    assert sha(out / "samples.parquet") == sha(out1 / "samples.parquet")
    with pytest.raises(CampaignError, match="different campaign"):
        run_campaign(MC_DECK, N, SEED + 1, out, workers=1, overrides=SHORT)
    with pytest.raises(CampaignError, match="already holds"):
        run_campaign(MC_DECK, N, SEED, out, workers=1, overrides=SHORT, resume=False)


def test_cli_deck_error_no_traceback(tmp_path):
    bad = tmp_path / "bad.deck"
    bad.write_text(
        MC_DECK.read_text().replace("target = 'parachute.cd'", "target = 'parachute.cdd'")
    )
    r = subprocess.run(
        [POSTTRAJ, "mc", str(bad), "-n", "2", "-o", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 1
    assert "Traceback" not in r.stderr and "parachute.cdd" in r.stderr and "bad.deck" in r.stderr


def test_cli_scheduler_address_same_bytes(one_worker, tmp_path):
    """``posttraj mc --scheduler ADDRESS`` against a real dask.distributed scheduler on
    loopback (its own worker processes) gives the same samples.parquet bytes."""
    from dask.distributed import LocalCluster

    out1, _ = one_worker
    out = tmp_path / "sched"
    with LocalCluster(
        processes=True,
        n_workers=2,
        threads_per_worker=1,
        host="127.0.0.1",
        scheduler_port=0,
        dashboard_address="127.0.0.1:0",  # None still tries 8787
    ) as cluster:
        cmd = [
            POSTTRAJ,
            "mc",
            str(MC_DECK),
            "-n",
            str(N),
            "--seed",
            str(SEED),
            "--batch-size",
            "4",
            "--scheduler",
            cluster.scheduler_address,
            "--trajectories",
            "ids:7",
            "-o",
            str(out),
            "--no-report",
        ]
        cmd += [a for s in SHORT for a in ("--set", s)]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    assert sha(out / "samples.parquet") == sha(out1 / "samples.parquet")


def test_cli_verify_dt_reports_the_worst_of_k_runs(tmp_path):
    """``posttraj mc --verify-dt K``: K runs spread over the campaign, each rerun at dt/2
    (issue 10, item 4); the worst peak is printed and verify_dt.json holds every run's."""
    out = tmp_path / "o"
    cmd = [POSTTRAJ, "mc", str(MC_DECK), "-n", "4", "--seed", "3", "--workers", "1"]
    cmd += ["-o", str(out), "--no-report", "--verify-dt", "2"]
    cmd += ["--set", "phase.descent.value=1.2", "--set", "run.t_max=1.5"]  # past the snatch
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "verify-dt over 2 runs: worst" in r.stdout
    v = json.loads((out / "verify_dt.json").read_text())
    assert v["run_ids"] == [0, 3]
    worst = v["worst"]
    per_run = [v["runs"][str(i)]["worst"]["error_estimate_rel"] for i in (0, 3)]
    assert worst["error_estimate_rel"] == max(per_run)
    assert worst["run_id"] in (0, 3) and worst["peak"] > 0.0
    assert 0.0 < worst["error_estimate_rel"] < 0.05  # converged to a few % at dt 0.01 s


def test_a_worst_metric_no_row_has_is_refused_before_the_runs(tmp_path):
    """`--trajectories worst:2:<typo>` was found only after every run had been done (and
    left the manifest 'running'): the nominal run's row names the columns first."""
    from posttraj.montecarlo.campaign import Campaign

    policy = OutputPolicy(full="worst", worst_k=2, worst_metric="single_riser.peak_tensoin")
    camp = Campaign.prepare(MC_DECK, 4, SEED, tmp_path / "x", overrides=SHORT, outputs=policy)
    with camp.open(resume=True), pytest.raises(CampaignError) as err:
        camp.run_nominal()
    assert "did you mean 'single_riser.peak_tension'?" in str(err.value)
    assert not camp.done  # no run was made
    ok = OutputPolicy(full="worst", worst_k=2, worst_metric="input.parachute.cd")
    camp = Campaign.prepare(MC_DECK, 4, SEED, tmp_path / "y", overrides=SHORT, outputs=ok)
    with camp.open(resume=True):
        camp.run_nominal()  # a dispersed input is a samples column: accepted


def test_a_misspelt_metric_is_refused_before_the_folder_is_touched(tmp_path):
    """`mc --trajectories worst:2:<typo>` or `--until <typo>:...` was refused after the
    lock, the manifest and the nominal run were in the folder."""
    from click.testing import CliRunner

    from posttraj.cli import main

    sets = [a for s in SHORT for a in ("--set", s)]
    for opts in (
        ["--trajectories", "worst:2:single_riser.peak_tensoin"],
        ["--until", "single_riser.peak_tensoin:p50:5%"],
    ):
        out = tmp_path / "x"
        r = CliRunner().invoke(main, ["mc", str(MC_DECK), "-n", "4", "-o", str(out), *opts, *sets])
        assert r.exit_code == 1, r.output
        assert "single_riser.peak_tension" in r.output and "did you mean" in r.output
        assert r.exception is None or isinstance(r.exception, SystemExit)
        assert not out.exists()


def test_replay_outdir_is_guarded_like_a_run_folder(one_worker, tmp_path):
    """`replay OUT i -o DIR` wrote into a folder holding another deck's run, leaving that
    deck beside the replay's results; `-o` on the campaign's own folder (or one holding
    it) must never be written, --overwrite or not."""
    from click.testing import CliRunner

    from posttraj.cli import main

    out, _ = one_worker
    other = tmp_path / "other"
    other.mkdir()
    (other / "summary.json").write_text(json.dumps({"deck_path": "/x/chain.deck"}))
    (other / "chain.deck").write_text("! another deck\n")
    cli = CliRunner()

    def replay(*args):
        return cli.invoke(main, ["replay", str(out), *args])

    r = replay("2", "-o", str(other))
    assert r.exit_code == 1 and "holds the results of /x/chain.deck" in r.output
    assert sorted(p.name for p in other.iterdir()) == ["chain.deck", "summary.json"]
    for target in (out, out.parent):
        r = replay("2", "-o", str(target), "--overwrite")
        assert r.exit_code == 1 and "is or holds the campaign folder" in r.output
    assert replay("2", "-o", str(other), "--overwrite").exit_code == 0
    assert not (other / "chain.deck").exists()  # replaced as a whole
    assert json.loads((other / "summary.json").read_text())["replay_of"]["run_id"] == 2
    assert replay("2", "-o", str(other)).exit_code == 0  # its own earlier replay: replaced
    r = replay("3", "-o", str(other))
    assert r.exit_code == 1 and "holds the replay of run 2" in r.output


def test_worst_k_are_the_worst_completed_runs():
    # --trajectories worst:2 on a campaign with 3 numerically unstable runs (a choice of
    # riser K = 2e7 N/m at dt 0.01 s) kept runs 4 and 6, the blow-ups (1.09e7, 3.9e6 N),
    # not the worst real loads; failed runs now come after every completed run
    import pyarrow as pa

    from posttraj.montecarlo.campaign import Campaign

    t = pa.table({
        "run_id": [0, 1, 2, 3, 4, 5],
        "status": ["numerical_instability", "ok", "landed", "ok", "numerical_instability", "ok"],
        "riser.peak_tension": [0.41, 2450.3, 2924.5, 2429.2, 1.09e7, 2741.2],
    })  # fmt: skip
    assert Campaign.worst_ids(t, 2) == [2, 5]
    assert Campaign.worst_ids(t, 5, "riser.peak_tension") == [2, 5, 1, 3, 4]
    assert Campaign.worst_ids(t.drop_columns(["status"]), 1) == [4]  # no status: as before
