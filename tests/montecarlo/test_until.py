"""``--until``: a campaign that runs blocks until a percentile's interval is narrow enough
stops at the same N, with the same samples.parquet bytes, for 1 and 2 workers (other
batch sizes) and a Dask cluster; the stopping N is what the rule gives on the rows."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pyarrow.parquet as pq
import pytest
from mc_common import MC_DECK, POSTTRAJ, SHORT, sha

from posttraj.montecarlo import stats as st
from posttraj.montecarlo.campaign import CampaignError
from posttraj.montecarlo.until import rule_values, run_until

RULE = "lander.max_swing_deg:p50:12%"
N_MAX, STEP, SEED = 40, 10, 5


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory):
    out = tmp_path_factory.mktemp("until") / "w1"
    res, checks = run_until(
        MC_DECK, RULE, N_MAX, SEED, out, step=STEP, workers=1, batch_size=3, overrides=SHORT
    )
    return out, res, checks


def test_stops_where_the_rule_says(one_worker):
    out, res, checks = one_worker
    n = checks[-1].n
    assert checks[-1].met and n < N_MAX and len(checks) >= 2
    assert [c.n for c in checks] == list(range(STEP, n + 1, STEP))
    t = pq.read_table(out / "samples.parquet")
    assert t["run_id"].to_pylist() == list(range(n)) and res.n == n
    # a fresh folder: every run ran once, none was "skipped" (each block counted the
    # earlier blocks' runs as skipped again: "ran 12, skipped 12")
    assert res.ran == n and res.skipped == 0
    rule = st.parse_until(RULE)
    # the rule, evaluated afresh on samples.parquet's rows at every block, stops here
    first = next(k for k in range(STEP, N_MAX + 1, STEP)
                 if st.check_until(rule, rule_values(t, rule, k), SEED, k).met)  # fmt: skip
    assert first == n
    v = rule_values(t, rule, n)
    assert checks[-1].estimate == np.percentile(v, 50)
    m = json.loads((out / "manifest.json").read_text())
    assert m["until"]["met"] and m["until"]["n"] == n and m["n"] == n
    assert len(m["until"]["checks"]) == len(checks)


def test_two_workers_other_batches_same_n_and_bytes(one_worker, tmp_path):
    out1, _, checks1 = one_worker
    res, checks = run_until(
        MC_DECK, RULE, N_MAX, SEED, tmp_path / "w2", step=STEP, workers=2, batch_size=7,
        overrides=SHORT,
    )  # fmt: skip
    assert [c.n for c in checks] == [c.n for c in checks1]
    assert checks == checks1
    assert sha(tmp_path / "w2" / "samples.parquet") == sha(out1 / "samples.parquet")


def test_dask_cluster_same_n_and_bytes(one_worker, tmp_path):
    from dask.distributed import Client, LocalCluster

    out1, _, checks1 = one_worker
    with (
        LocalCluster(
            processes=True, n_workers=2, threads_per_worker=1, dashboard_address="127.0.0.1:0"
        ) as cluster,
        Client(cluster) as client,
    ):
        res, checks = run_until(
            MC_DECK, RULE, N_MAX, SEED, tmp_path / "dask", step=STEP,
            executor=client.get_executor(pure=False), workers=2, overrides=SHORT,
        )  # fmt: skip
    assert res.pools_started == 0
    assert checks[-1].n == checks1[-1].n
    assert sha(tmp_path / "dask" / "samples.parquet") == sha(out1 / "samples.parquet")


def test_resume_of_a_stopped_campaign_runs_nothing(one_worker):
    out1, _, checks1 = one_worker
    before = sha(out1 / "samples.parquet")
    res, checks = run_until(MC_DECK, RULE, N_MAX, SEED, out1, step=STEP, workers=1, overrides=SHORT)
    assert res.ran == 0 and checks == checks1
    assert sha(out1 / "samples.parquet") == before


def test_rule_not_met_runs_to_n_max_and_says_so(tmp_path):
    # p99.865 of 20 runs: 0.03 runs expected beyond it; the rule cannot stop
    res, checks = run_until(
        MC_DECK, "single_riser.peak_tension:p99.865:50%", 20, SEED, tmp_path / "x",
        step=STEP, workers=1, overrides=SHORT,
    )  # fmt: skip
    assert [c.n for c in checks] == [10, 20] and not checks[-1].met
    assert "runs expected beyond" in checks[-1].why
    m = json.loads((tmp_path / "x" / "manifest.json").read_text())
    assert m["until"]["met"] is False and m["n"] == 20


def test_bad_metric_is_refused_with_a_suggestion(tmp_path):
    """Refused before the folder is touched (it held a lock, manifest and nominal run)."""
    with pytest.raises(CampaignError, match="did you mean single_riser.peak_tension"):
        run_until(MC_DECK, "single_riser.peak_tensoin:p50:5%", 20, SEED, tmp_path / "y",
                  step=STEP, workers=1, overrides=SHORT)  # fmt: skip
    assert not (tmp_path / "y").exists()


def test_cli_until_writes_the_report(tmp_path):
    out = tmp_path / "cli"
    r = subprocess.run(
        [POSTTRAJ, "mc", str(MC_DECK), "-n", str(N_MAX), "--seed", str(SEED), "--until", RULE,
         "--until-step", str(STEP), "--workers", "2", "-o", str(out)]
        + [a for s in SHORT for a in ("--set", s)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "until N=10:" in r.stderr and ": met (" in r.stderr
    assert (out / "report.html").exists()
    page = (out / "report.html").read_text()
    assert "stopping rule" in page and "met at N =" in page
    r = subprocess.run(
        [POSTTRAJ, "mc", str(MC_DECK), "--until", "x:p99", "-o", str(tmp_path / "bad")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 1 and "expected METRIC:pQ:TOL" in r.stderr
    assert "Traceback" not in r.stderr
