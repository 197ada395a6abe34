"""Worker side of a Monte Carlo campaign: what runs inside each worker process.

A task is ``run_batch(plan, ids)``: the worker draws each run's inputs
(``dispersions.sample_inputs``, one random stream per run id), builds and simulates
each run and returns one batch dict::

    {"first_id": int, "runs": [run result, ...], "trajectories": bytes | None}

with per run ``{"run_id", "row", "timing", "files"}``: ``row`` is the run's row of
``samples.parquet`` (inputs *read back from the built RunSpec*, status, reason, summary
metrics, and the row count and sha256 of its coarse trajectory), ``files`` its
per-run files as bytes (``full.parquet`` when the plan asks for it).  The coarse
trajectories of the whole batch are encoded once, as one parquet file with a
``run_id`` column (``trajectories``): one file per batch costs ~0.1 ms a run where a
file per run cost ~2 ms.  The parent writes everything.

Nothing here reads environment variables or files: tests inject their own runner into
``posttraj.montecarlo.scheduler.Scheduler`` instead.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import socket
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from posttraj.allocator import keep_freed_memory
from posttraj.deck.spec import DispersionSpec
from posttraj.model.spec import RunSpec
from posttraj.montecarlo import dispersions as mcd

# Float columns kept in float64 in the coarse trajectories: time and the planet-centred
# positions and angles, where float32 (24-bit mantissa) would lose ~0.2 m at Mars' radius
# (and the viewer draws lines ~0.7 m long between them).  Every other float channel
# (velocities, attitudes, rates, tensions, lengths, altitude, pressures) is stored
# float32: 7 significant digits, below anything a plot or an ensemble statistic shows.
# Full trajectories are always float64, as `posttraj run` writes them.
FLOAT64_COLUMNS = ("time", "r_BN_N", "r_CN_N", ".latitude", ".longitude")
# ... and of those, the positions and angles are rounded to a fixed absolute grid of about
# a micrometre (round-half-even to a multiple of the quantum, exact in float64; values of
# 2^52 quanta or more, 4.3e9 m or 6.6e4 deg, are left as they are): 2^-20 m (0.95 um) for
# r_BN_N and r_CN_N, 2^-36 deg (0.86 um on Mars, 1.6 um on Earth) for latitude and
# longitude.  The dropped low mantissa bits are noise to every reader (the engine's own
# error is far larger); without them these 13 columns of a case-3 run take ~45 % fewer
# bytes, and its coarse trajectory 15 % fewer.  Time is kept exactly.
COARSE_QUANTUM = (
    ("r_BN_N", 2.0**-20),
    ("r_CN_N", 2.0**-20),
    (".latitude", 2.0**-36),
    (".longitude", 2.0**-36),
)
# zstd level of the coarse trajectory parts (1.8 % smaller than Arrow's default level 1
# for ~0.15 ms more encoding per case-3 run; higher levels cost several times more).
COARSE_ZSTD_LEVEL = 3
# Columns the coarse trajectories leave out: each line's end points, which follow exactly
# from the body states, attach points and confluence positions kept in float64 (the viewer
# draws lines from those), and in float32 would be planet-centred to only ~0.25 m.  They
# were 16 % of a case-3 campaign's bytes.  Full trajectories keep them.
COARSE_LEFT_OUT = (".r_end_a_N[", ".r_end_b_N[")


@dataclass(frozen=True)
class OutputPolicy:
    """What a campaign stores per run (see docs/FORMATS.md, Monte Carlo folder).

    coarse : bool
        Write ``runs/run_id=<i>/trajectory.parquet``: the output rows on the
        ``coarse_dt`` grid (plus the last row), float32 where lossless for readers.
    coarse_dt : float
        Grid of the coarse trajectories [s]; 0 keeps every output row, in float64.
    full : str
        ``"none"``, ``"all"``, ``"ids"`` or ``"worst"``: which runs also get
        ``runs/run_id=<i>/full.parquet``, the float64 trajectory at the deck's output
        interval, bit for bit what ``posttraj run`` writes.
    full_ids : frozenset of int
        The run ids for ``full == "ids"``.
    worst_k, worst_metric :
        For ``full == "worst"``: the K runs with the largest ``worst_metric`` (a
        samples column; default the largest peak tension of any line), rerun at the end.
    """

    coarse: bool = True
    coarse_dt: float = 0.1
    full: str = "none"
    full_ids: frozenset = field(default_factory=frozenset)
    worst_k: int = 0
    worst_metric: str = ""

    def full_during_run(self, run_id: int) -> bool:
        return self.full == "all" or (self.full == "ids" and run_id in self.full_ids)

    def describe(self) -> dict:
        return {
            "coarse": self.coarse,
            "coarse_dt": self.coarse_dt,
            "full": self.full,
            "full_ids": sorted(self.full_ids),
            "worst_k": self.worst_k,
            "worst_metric": self.worst_metric,
        }

    @classmethod
    def from_record(cls, rec: dict | None) -> OutputPolicy:
        rec = dict(rec or {})
        rec["full_ids"] = frozenset(int(i) for i in rec.get("full_ids", ()))
        return cls(**rec)


@dataclass(frozen=True)
class Plan:
    """What every worker needs (pickled into each task)."""

    base: RunSpec
    dispersions: tuple[DispersionSpec, ...]
    n: int
    seed: int
    deck_sha256: str
    outputs: OutputPolicy = field(default_factory=OutputPolicy)


def status_name(status) -> str:
    """'ok' for a completed run, otherwise the lower-case RunStatus name."""
    return "ok" if status.ok else status.name.lower()


def summary_row(summary: dict) -> dict:
    """Flatten ``io.results.summarize`` into ``samples.parquet`` columns."""
    row: dict = {"t_final": summary.get("t_final")}
    for line, rec in summary.get("lines", {}).items():
        for k, v in rec.items():
            row[f"{line}.{k}"] = v
    for body, rec in summary.get("bodies", {}).items():
        for k, v in rec.items():
            row[f"{body}.{k}"] = v
    for k, v in summary.get("touchdown", {}).items():
        if k != "body":  # numbers only (the body is the deck's, the same in every run)
            row[f"touchdown.{k}"] = v
    for ev, t in summary.get("first_event_times", {}).items():
        row[f"event_time.{ev}"] = t
    for k, v in summary.get("solver", {}).items():
        if k != "wall_time_s":
            row[f"solver.{k}"] = v
    return row


def coarse_rows(time_s: np.ndarray, dt: float) -> np.ndarray:
    """Indices of the output rows on the ``dt`` grid: for each grid time ``k dt`` the
    first row at or after it (to 1e-9 s; the row at ``k dt`` itself when the output grid
    has one), plus the last row.  Rows are selected, never interpolated, so they equal
    the full trajectory's rows.  (Only rows *at* a grid time were kept: with an
    ``output_dt`` that does not divide ``dt`` the grid thinned to their common multiple,
    every 0.35 s for output_dt 0.05 s and dt 0.07 s, every 1.3 s for 0.013 s and 0.1 s.)"""
    time_s = np.asarray(time_s, dtype=float)
    if dt <= 0 or time_s.size == 0:
        return np.arange(time_s.size)
    t0, t1 = float(time_s[0]), float(time_s[-1])
    k0 = math.ceil((t0 - 1e-9 * max(1.0, abs(t0))) / dt)
    k1 = math.floor((t1 + 1e-9 * max(1.0, abs(t1))) / dt)
    grid = np.arange(k0, k1 + 1, dtype=float) * dt
    tol = 1e-9 * np.maximum(1.0, np.abs(grid))
    idx = np.searchsorted(time_s, grid - tol, side="left")
    out = np.unique(idx[idx < time_s.size])  # one row per grid time, in time order
    if out.size == 0 or out[-1] != time_s.size - 1:
        out = np.append(out, time_s.size - 1)
    return out.astype(np.int64)


def quantize(values: np.ndarray, quantum: float) -> np.ndarray:
    """``values`` rounded (half to even) to a multiple of ``quantum`` (a power of two, so
    the scaling is exact); magnitudes at or above 2^52 quanta, inf and NaN unchanged."""
    out = np.divide(values, quantum)
    np.rint(out, out=out)  # round half to even, as np.round
    np.multiply(out, quantum, out=out)
    kept = ~(np.abs(values) < 2.0**52 * quantum)  # (the scalings by a power of two are exact)
    if kept.any():
        out[kept] = values[kept]
    return out


@functools.lru_cache(maxsize=64)
def _coarse_plan(names: tuple[str, ...]) -> tuple[tuple[str, float | None], ...]:
    """Per kept column: ``(name, quantum)``: quantum 0.0 to store a float64 column as
    float32, a power of two to round it to, None to keep it as it is (dtypes are
    checked at use)."""
    out: list[tuple[str, float | None]] = []
    for name in names:
        if any(s in name for s in COARSE_LEFT_OUT):
            continue
        if not any(s in name for s in FLOAT64_COLUMNS):
            out.append((name, 0.0))
            continue
        out.append((name, next((q for key, q in COARSE_QUANTUM if key in name), None)))
    return tuple(out)


def coarse_columns(columns: dict, dt: float) -> dict:
    """The coarse trajectory: rows on the ``dt`` grid, float32 except FLOAT64_COLUMNS,
    those on the COARSE_QUANTUM grid but time, without the COARSE_LEFT_OUT columns
    (``dt`` <= 0: the columns unchanged, every row in float64)."""
    if dt <= 0:
        return dict(columns)
    idx = coarse_rows(columns["time"], dt)
    every = len(idx) == len(columns["time"])  # (the engine kept only these rows)
    out = {}
    for name, quantum in _coarse_plan(tuple(columns)):
        v = np.asarray(columns[name])
        if not every:
            v = v[idx]
        if v.dtype == np.float64:
            if quantum == 0.0:
                v = v.astype(np.float32)
            elif quantum is not None:
                v = quantize(v, quantum)
        out[name] = v
    return out


def encode_full(plan: Plan, run_id: int, traj) -> bytes:
    """``full.parquet`` bytes: the trajectory as ``posttraj run`` writes it."""
    from posttraj.io.parquet import encode_table
    from posttraj.io.results import file_meta

    extra = {"run_id": int(run_id), "resolution": "full"}  # not N: extending keeps files
    return encode_table(
        traj.columns, traj.units, file_meta(traj, plan.deck_sha256, plan.seed, extra)
    )


def encode_coarse_batch(plan: Plan, runs: list[dict]) -> bytes | None:
    """One parquet file of the batch's coarse trajectories: ``run_id`` then the columns,
    rows sorted by run_id then time."""
    from posttraj.io.parquet import encode_table

    have = sorted((r for r in runs if r.get("coarse") is not None), key=lambda r: r["run_id"])
    if not have:
        return None
    names = list(have[0]["coarse"])
    same = [r for r in have if list(r["coarse"]) == names]
    cols = {
        "run_id": np.concatenate(
            [np.full(len(r["coarse"]["time"]), r["run_id"], dtype=np.int64) for r in same]
        )
    }
    for name in names:
        cols[name] = np.concatenate([r["coarse"][name] for r in same])
    units = {"run_id": {"description": "campaign run id"}, **have[0]["units"]}
    meta = {  # the model description of the batch's first run (bodies, lines, ...)
        **{k: v for k, v in have[0]["meta"].items() if k not in ("status", "reason", "partial")},
        "kind": "posttraj-montecarlo-coarse",
        "resolution": "coarse",
        "coarse_dt": plan.outputs.coarse_dt,
    }
    return encode_table(cols, units, meta, compression_level=COARSE_ZSTD_LEVEL)


def run_one(
    plan: Plan, run_id: int, draws: dict | None = None, keep: bool = False, full: bool = False
) -> dict:
    """Run ``run_id`` of ``plan``: ``{"run_id", "row", "timing", "files"}``.

    Never raises for a bad run: the exception becomes the row's status and reason.
    ``keep`` adds the Trajectory and RunSpec (``"traj"``, ``"run"``) for replay;
    ``full`` forces the full-resolution file whatever the plan says.
    """
    from posttraj.executive.run import simulate
    from posttraj.io.campaign import file_record
    from posttraj.io.results import summarize

    t0 = time.perf_counter()
    engine_s = float("nan")
    row: dict = {"run_id": int(run_id), "seed": int(plan.seed)}
    files: dict[str, bytes] = {}
    coarse = None
    traj = run = None
    targets = [d.target for d in plan.dispersions]
    stage = "sampling"
    try:
        if draws is None:
            draws = mcd.sample_inputs(plan.dispersions, plan.n, plan.seed, ids=[run_id])[0]
        stage = "applying the dispersions"
        run = mcd.apply(plan.base, draws)
        for t, v in mcd.applied_values(run, targets, draws).items():
            row[f"input.{t}"] = v
        stage = "simulating"
        t1 = time.perf_counter()
        traj = simulate(run, keep_rows=_rows_kept(plan.outputs, keep or full, run_id))
        engine_s = time.perf_counter() - t1
        stage = "summarising"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            summary = summarize(traj)
        row["status"] = status_name(traj.status)
        row["reason"] = traj.reason or ""
        row.update(summary_row(summary))
        stage = "encoding the trajectory"
        if plan.outputs.coarse:
            coarse = coarse_columns(traj.columns, plan.outputs.coarse_dt)
            # lets a resume verify what it skips, whatever file the batch wrote it into
            row["trajectory.rows"] = len(coarse["time"])
            row["trajectory.sha256"] = columns_sha256(coarse)
        if full or plan.outputs.full_during_run(run_id):
            files["full.parquet"] = encode_full(plan, run_id, traj)
            row.update(file_record("full.parquet", files["full.parquet"]))
    except Exception as exc:  # noqa: BLE001 - a bad sample must not stop the campaign
        row["status"] = "exception"
        row["reason"] = f"{type(exc).__name__} while {stage}: {exc}"
        files, coarse = {}, None
        for k in [k for k in row if k.startswith(("trajectory.", "full."))]:
            del row[k]
        if draws is not None and not any(k.startswith("input.") for k in row):
            row["reason"] += f"; drawn values {draws!r}"
    timing = {
        "wall_time_s": time.perf_counter() - t0,
        "engine_time_s": engine_s,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    }
    out = {"run_id": int(run_id), "row": row, "timing": timing, "files": files}
    if coarse is not None:
        from posttraj.io.results import file_meta

        assert traj is not None  # coarse columns come from a trajectory
        out["coarse"], out["units"] = coarse, traj.units
        out["meta"] = file_meta(traj, plan.deck_sha256, plan.seed)
    if keep:
        out["traj"], out["run"] = traj, run
    return out


def _rows_kept(outputs: OutputPolicy, every_row: bool, run_id: int):
    """``simulate``'s ``keep_rows`` for a campaign run: the coarse grid's rows, or only the
    last row without a coarse trajectory (the summary's final values); None (every row)
    when the run's full trajectory is wanted or the coarse grid keeps every row.  The
    kept rows, the summary and so the run's row of samples.parquet are the same bit for
    bit as from every row."""
    if every_row or outputs.full_during_run(run_id):
        return None
    if not outputs.coarse:
        return _last_row
    if outputs.coarse_dt <= 0:
        return None
    return functools.partial(coarse_rows, dt=outputs.coarse_dt)


def _last_row(time_s: np.ndarray) -> np.ndarray:
    return np.arange(max(0, len(time_s) - 1), len(time_s))


def run_batch(plan: Plan, ids: Sequence[int]) -> dict:
    """The default task: run several ids (their inputs drawn together: one LHS design);
    returns the batch dict of the module docstring."""
    keep_freed_memory()  # this process runs many simulations (posttraj.allocator)
    ids = [int(i) for i in ids]
    try:
        all_draws = mcd.sample_inputs(plan.dispersions, plan.n, plan.seed, ids=ids)
    except Exception:  # noqa: BLE001 - let each run report its own sampling error
        all_draws = [None] * len(ids)  # type: ignore[list-item]  # run_one(draws=None) reports it
    runs = [run_one(plan, i, d) for i, d in zip(ids, all_draws, strict=True)]
    data = encode_coarse_batch(plan, runs)
    for r in runs:
        for k in ("coarse", "units", "meta"):
            r.pop(k, None)
    return {"first_id": ids[0] if ids else -1, "runs": runs, "trajectories": data}


def run_packed(runner, plan_bytes: bytes, ids: Sequence[int]) -> dict:
    """The task as the scheduler sends it: ``runner(plan, ids)`` with the plan pickled once
    by the parent (``Scheduler.run``), unpickled once per worker process (cached).

    A 5 kB bytes object per task instead of the plan's objects: dask keeps the last
    messages it sent each worker (``distributed.admin.low-level-log-length`` batches, in
    the scheduler, which a LocalCluster runs in the parent), and a deserialized plan in
    each was ~0.1 MB of the parent's memory per task, all through a 10^4-run campaign."""
    return runner(unpack_plan(plan_bytes), ids)


@functools.lru_cache(maxsize=4)
def unpack_plan(plan_bytes: bytes) -> Plan:
    import pickle

    return pickle.loads(plan_bytes)


def columns_sha256(columns: dict) -> str:
    """sha256 of a column set (names, dtypes, values): the same for the arrays a worker
    made and for the ones read back from any parquet file that holds them."""
    h = hashlib.sha256()
    for name, values in columns.items():
        v = np.asarray(values)
        h.update(name.encode() + b"\0")
        if v.dtype.kind in "UO":
            h.update(b"str\0" + "\0".join(str(x) for x in v.tolist()).encode() + b"\0")
        else:  # the array's own buffer, not a copy (tobytes was a fifth of the time)
            h.update(v.dtype.str.encode() + b"\0")
            h.update(np.ascontiguousarray(v).data)
    return h.hexdigest()


def warm(plan: Plan | None = None) -> float:
    """Load (or compile) the engine in this process: a 0.05 s simulation of the base run."""
    from dataclasses import replace

    from posttraj.executive.run import simulate

    t0 = time.perf_counter()
    if plan is not None:
        try:
            simulate(replace(plan.base, t_max=plan.base.initial.time + 0.05))
        except Exception:  # noqa: BLE001 - warming is best effort
            pass
    return time.perf_counter() - t0


# ----------------------------------------------------------------------------- process setup
PR_SET_PDEATHSIG = 1


def init_worker(parent_pid: int, plan: Plan | None = None) -> None:
    """Initializer of the campaign's own worker processes.

    - SIGINT is ignored: Ctrl-C reaches the whole foreground process group, and the
      parent alone decides (it stops the workers and says what is safe).
    - The worker dies with its parent: ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` on Linux,
      and everywhere a watchdog thread that exits when the parent pid goes away (an OOM
      kill of the parent must not leave ~300 MB workers behind).
    - The engine is loaded (compile cache) before the first task.
    - The worker leaves without Python's interpreter teardown (``os._exit`` from an
      atexit hook, after flushing stdout/stderr): unloading numba, llvmlite and pyarrow
      took ~0.3 s a worker, 0.6 s of every campaign's wall time on 2 cores.  A worker
      writes no files and has sent every result before it exits (the executor's result
      queue is written synchronously), so nothing is lost.
    """
    import atexit
    import signal
    import sys
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watchdog() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watchdog, name="posttraj-parent-watchdog", daemon=True).start()
    atexit.register(_exit_now)
    if plan is not None:
        warm(plan)


def ready() -> int:
    """A task that does nothing (``Scheduler.prestart``: makes the pool start a worker)."""
    return os.getpid()


def _exit_now() -> None:
    """End the process at once (see ``init_worker``).  atexit runs its hooks last in,
    first out: those registered after this one (numba's, loaded by ``warm``) still run,
    the earlier ones (logging's flush of handlers a worker does not use) are skipped."""
    import sys

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass
    os._exit(0)
