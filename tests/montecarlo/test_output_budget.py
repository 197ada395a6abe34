"""A default campaign's folder stays within issue 11's budget (<= 150 MB per 1000 case-3
runs), extrapolated from two full-length runs; the coarse trajectories lose nothing a
reader sees (positions to a micrometre, float32 channels the rounded float64 values)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from mc_common import MC_DECK

from posttraj.io.campaign import rows_to_columns
from posttraj.io.parquet import encode_table
from posttraj.io.results import summarize, swing_angle_deg
from posttraj.montecarlo.campaign import Campaign, default_batch_size, guided_batches
from posttraj.montecarlo.worker import encode_coarse_batch, quantize, run_one

BUDGET_PER_1000 = 150e6  # bytes (issue 11, item 3)
N = 1000
IDS = (0, 1)


@pytest.fixture(scope="module")
def default_runs():
    """Two runs of the default campaign (the whole 60 s, default outputs), run 0 also
    with its full trajectory (the size of the nominal/ file)."""
    plan = Campaign.prepare(MC_DECK, N, 7, "unused").plan
    runs = [run_one(plan, i, keep=True, full=(i == 0)) for i in IDS]
    assert all(r["row"]["status"] == "ok" for r in runs), [r["row"]["reason"] for r in runs]
    return plan, runs


def _column_bytes(data: bytes) -> int:
    md = pq.read_metadata(pa.BufferReader(data))
    return sum(
        md.row_group(g).column(c).total_compressed_size
        for g in range(md.num_row_groups)
        for c in range(md.num_columns)
    )


def test_default_campaign_within_budget(default_runs):
    plan, runs = default_runs
    k = len(runs)
    traj = encode_coarse_batch(plan, runs)
    assert traj is not None
    rows = [{**r["row"], **r["timing"]} for r in runs]
    cols = rows_to_columns(rows)
    samples = encode_table(cols)
    tasks = len(guided_batches(range(N), default_batch_size(N, 2), 2))
    per_run = {  # bytes per run: column data scale with N, footers with the tasks
        "trajectories": _column_bytes(traj) / k,
        # two rows' compressed chunks are mostly per-chunk overhead: count the raw values
        # instead (an upper bound), in the parts and again in samples.parquet
        "samples": 2 * pa.table(cols).nbytes / k,
    }
    fixed = {
        "trajectory footers": tasks * (len(traj) - _column_bytes(traj)),
        "samples footers": (tasks + 1) * (len(samples) - _column_bytes(samples)),
        # a dispersed run's full file: about the undispersed run's (which compresses better)
        "nominal/trajectory.parquet": len(runs[0]["files"]["full.parquet"]),
        "timings.parquet": 40 * N,  # run_id, two float64 times and a worker string
    }
    total = N * sum(per_run.values()) + sum(fixed.values())
    assert total <= BUDGET_PER_1000, (
        f"{total / 1e6:.1f} MB per {N} runs > {BUDGET_PER_1000 / 1e6:.0f} MB: "
        f"per run {per_run}, fixed {fixed}"
    )
    # the trajectories are most of it: the estimate is not vacuous
    assert per_run["trajectories"] * N > 0.7 * total


def test_coarse_rows_lose_nothing_a_reader_sees(default_runs):
    plan, runs = default_runs
    for r in runs:
        full = r["traj"].columns
        t = np.asarray(full["time"])
        stored = pq.read_table(pa.BufferReader(encode_coarse_batch(plan, [r])))
        idx = np.searchsorted(t, stored["time"].to_numpy())
        assert np.array_equal(t[idx], stored["time"].to_numpy())  # selected, exact times
        for name in stored.column_names:
            if name in ("run_id", "time", "phase") or stored[name].type == pa.bool_():
                continue
            got = stored[name].to_numpy()
            want = np.asarray(full[name])[idx]
            if "r_BN_N" in name or "r_CN_N" in name:
                assert got.dtype == np.float64
                assert np.max(np.abs(got - want)) <= 2.0**-21, name  # half a 0.95 um step
                assert np.array_equal(got, np.round(got * 2.0**20) / 2.0**20), name
            elif name.endswith((".latitude", ".longitude")):
                assert got.dtype == np.float64
                assert np.max(np.abs(got - want)) <= 2.0**-37, name
            elif got.dtype == np.float32:  # (a flow angle at zero air speed is NaN)
                assert np.array_equal(got, want.astype(np.float32), equal_nan=True), name
            else:
                assert np.array_equal(got, want, equal_nan=True), name


def test_quantize_edges():
    x = np.array([0.3 * 2.0**-20, 0.5 * 2.0**-20, 1.5 * 2.0**-20, -3.4e6 - 0.7 * 2.0**-20])
    assert quantize(x, 2.0**-20).tolist() == [0.0, 0.0, 2.0 * 2.0**-20, -3.4e6 - 2.0**-20]
    big = np.array([2.0**40, np.inf, -np.inf, np.nan])
    out = quantize(big, 2.0**-20)
    assert out[0] == 2.0**40 and np.isposinf(out[1]) and np.isneginf(out[2])
    assert np.isnan(out[3])


def test_summary_swing_is_the_swing_column(default_runs):
    """summarize takes max_swing_deg from the engine's swing_angle column; an independent
    derivation (io.results.swing_angle_deg: q_NB and latitude/longitude) agrees."""
    _, runs = default_runs
    for r in runs:
        traj = r["traj"]
        s = summarize(traj)
        for b in ("parachute", "lander"):
            mine = swing_angle_deg(traj, b)
            col = np.degrees(traj.columns[f"{b}.swing_angle"])
            assert np.max(np.abs(mine - col)) < 1e-9
            assert s["bodies"][b]["max_swing_deg"] == float(np.max(col))
            assert 1.0 < s["bodies"][b]["max_swing_deg"] < 60.0  # a swing happened


def test_guided_batches():
    """Every id once, in order; full batches while plenty remain, then shrinking to 1."""
    for n, size, w in ((1000, 25, 2), (10, 1, 2), (100, 5, 2), (7, 3, 1), (0, 4, 2)):
        b = guided_batches(range(n), size, w)
        assert [i for part in b for i in part] == list(range(n))
        sizes = [len(part) for part in b]
        assert all(1 <= k <= size for k in sizes)
        assert sizes == sorted(sizes, reverse=True)
        if n:
            assert sizes[-1] == 1 and sizes[0] == min(size, max(1, -(-n // (4 * w))))
    assert len(guided_batches(range(1000), 25, 2)) < 1.6 * 1000 / 25  # not many more tasks
