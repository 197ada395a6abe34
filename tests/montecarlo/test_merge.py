"""The end-of-campaign merge streams the part files, and tasks carry the plan as bytes.

``consolidate`` writes ``samples.parquet`` and ``timings.parquet`` from ``RowIndex.chunks``,
a row group at a time.  Against the merge it replaced (every row read at once with
``read_rows`` and written in one piece, kept here as the reference), on a folder built
from part files directly (no simulation): a legacy ``samples.parquet``, parts of two calls
(the newer record of a rerun id wins), columns some parts lack, a column null in every row,
an int column that another part holds as float.  Same columns, types, units, metadata and
values in the same order; row groups of MERGE_ROWS rows; the bytes independent of how
the rows were split into parts.
"""

from __future__ import annotations

import hashlib
import math
import pickle
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from posttraj.io import campaign as fio
from posttraj.io.parquet import encode_table, write_table

LEADING = ["run_id", "seed", "status", "reason", "input.cd"]
UNITS = {"input.cd": {"unit": "1"}, "a.peak_tension": {"unit": "N"}}
META = {"seed": 5, "n": 40}


def _row(i: int, call: int) -> dict:
    rng = np.random.default_rng([i, call])
    row = {
        "run_id": i,
        "seed": 5,
        "status": "ok" if i % 5 else "unstable",
        "reason": "" if i % 5 else f"diverged at call {call}",
        "input.cd": float(rng.normal()),
        "a.peak_tension": float(rng.normal()),
        "never": None,  # null in every row: float64 in the merged file
        "full.bytes": 100 + i,
        "wall_time_s": float(rng.random()),
        "engine_time_s": float(rng.random()),
        "worker": f"host:{call}",
    }
    if i % 3 == 0:
        row["event_time.taut"] = 0.1 * i  # a column only some parts have
    row["mixed"] = float(i) if i >= 20 else i  # int64 in some parts, float64 in others
    return row


def _folder(out, layout: str) -> None:
    """Rows of ids 0..39.  ``split``: a legacy samples.parquet (ids 30..39, few columns),
    call-1 parts of uneven sizes (ids 0..29, 32, 33), and call-2 parts rerunning ids 4, 5,
    17 and 31 (which win); ``parts``: call-1 parts of ids 0..39, then the same call-2
    parts; ``one``: the rows that win in ``parts``, in a single part."""
    final = {i: _row(i, 2 if i in (4, 5, 17, 31) else 1) for i in range(40)}
    if layout == "one":
        fio.write_part(out, 1, 0, [final[i] for i in range(40)])
        return
    if layout == "split":
        legacy = {k: [] for k in LEADING + ["a.peak_tension"]}
        for i in range(30, 40):
            r = _row(i, 1)
            for k in legacy:
                legacy[k].append(r[k])
        write_table(out / "samples.parquet", legacy, UNITS, {"old": True})
        ids, cuts = list(range(0, 30)) + [32, 33], (0, 7, 8, 19, 32)
    else:
        ids, cuts = list(range(40)), (0, 7, 8, 19, 33, 40)
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        fio.write_part(out, 1, ids[a], [_row(i, 1) for i in ids[a:b]])
    fio.write_part(out, 2, 4, [_row(4, 2), _row(5, 2)])
    fio.write_part(out, 2, 17, [_row(31, 2), _row(17, 2)])


def _old_merge(out) -> tuple[pa.Table, pa.Table]:
    """The merge before it streamed: every row at once (read back from parquet bytes)."""
    table = fio.read_rows(out)
    names = table.column_names
    lead = [c for c in LEADING if c in names]
    timing = [c for c in fio.TIMING_COLUMNS if c in names]
    rest = sorted(c for c in names if c not in lead and c not in timing)
    samples = {c: table[c].combine_chunks() for c in lead + rest}
    for c, arr in samples.items():
        if pa.types.is_null(arr.type):
            samples[c] = pc.cast(arr, pa.float64())
    units = {**UNITS, **{c: {"unit": "B"} for c in samples if c.endswith(".bytes")}}
    tcols = {"run_id": table["run_id"].combine_chunks()}
    for c in timing:
        tcols[c] = table[c].combine_chunks()
    tunits = {"wall_time_s": {"unit": "s"}, "engine_time_s": {"unit": "s"}}
    tmeta = {"note": "per-run wall time; not deterministic"}
    return (
        pq.read_table(pa.BufferReader(encode_table(samples, units, META))),
        pq.read_table(pa.BufferReader(encode_table(tcols, tunits, tmeta))),
    )


@pytest.fixture
def small_groups(monkeypatch):
    monkeypatch.setattr(fio, "MERGE_ROWS", 4)
    return 4


def test_streamed_merge_equals_the_all_at_once_merge(tmp_path, small_groups):
    out = tmp_path / "c"
    _folder(out, "split")
    want_samples, want_timings = _old_merge(out)
    assert fio.consolidate(out, LEADING, UNITS, META) == 40
    got = pq.read_table(out / "samples.parquet")
    assert got.schema.equals(want_samples.schema, check_metadata=True)
    assert got.equals(want_samples, check_metadata=True)
    assert got["run_id"].to_pylist() == list(range(40))
    assert got["reason"][5].as_py() == "diverged at call 2"  # the rerun of id 5 won
    assert got.schema.field("never").type == pa.float64()
    assert got.schema.field("mixed").type == pa.float64()
    assert pq.read_table(out / "timings.parquet").equals(want_timings, check_metadata=True)
    for name in ("samples.parquet", "timings.parquet"):
        md = pq.ParquetFile(out / name).metadata
        assert md.num_row_groups == math.ceil(40 / small_groups)
        assert all(md.row_group(g).num_rows <= small_groups for g in range(md.num_row_groups))


def test_merged_bytes_do_not_depend_on_the_parts(tmp_path, small_groups):
    sums = []
    for layout in ("parts", "one"):
        out = tmp_path / layout
        _folder(out, layout)
        fio.consolidate(out, LEADING, UNITS, META)
        sums.append(hashlib.sha256((out / "samples.parquet").read_bytes()).hexdigest())
    assert sums[0] == sums[1]


def test_row_index_reads_a_few_columns_and_skips_damaged_files(tmp_path):
    out = tmp_path / "c"
    _folder(out, "split")
    bad = fio.part_path(out, 3, 0)
    bad.write_bytes(b"PAR1 not parquet")
    seen = []
    index = fio.RowIndex(out, on_damaged=lambda p, e: seen.append(p))
    assert seen == [bad]
    t = index.table(["run_id", "status", "no such column"])
    assert t.column_names == ["run_id", "status"]
    assert t["run_id"].to_pylist() == list(range(40))
    assert t["status"].to_pylist() == fio.read_rows(out)["status"].to_pylist()


# ----------------------------------------------------------------------------- the plan
def _echo(plan, ids):
    return {"first_id": ids[0], "runs": [], "seed": plan.seed, "ids": list(ids)}


class _Recording(ThreadPoolExecutor):
    def __init__(self):
        super().__init__(1)
        self.calls: list[tuple] = []

    def submit(self, fn, *args, **kwargs):
        self.calls.append(args)
        return super().submit(fn, *args, **kwargs)


def test_tasks_carry_the_plan_pickled_once(short_deck, tmp_path):
    """dask keeps the last messages it sent each worker: a task must not carry the plan's
    objects (they were ~0.1 MB of the parent's memory per task) but the same few kB."""
    from posttraj.montecarlo.campaign import Campaign
    from posttraj.montecarlo.scheduler import Scheduler
    from posttraj.montecarlo.worker import Plan

    plan = Campaign.prepare(short_deck, 10, 3, tmp_path / "c").plan
    got: list[dict] = []
    with _Recording() as ex:
        Scheduler(_echo, ex, workers=1).run(plan, [[0, 1], [2], [3, 4, 5]], got.append)
    assert sorted(i for g in got for i in g["ids"]) == list(range(6))
    assert {g["seed"] for g in got} == {3}
    blobs = [a for call in ex.calls for a in call if isinstance(a, bytes)]
    assert len(blobs) == len(ex.calls) == 3
    assert all(b is blobs[0] for b in blobs)  # pickled once
    assert pickle.loads(blobs[0]) == plan
    assert not any(isinstance(a, Plan) for call in ex.calls for a in call)
