"""Files of a Monte Carlo campaign: writing (the parent process is their only writer),
reading, verifying and the folder lock.

Layout of ``OUTDIR`` (see docs/FORMATS.md and ``posttraj.montecarlo.campaign``)::

    manifest.json                       campaign identity and state
    .lock                               who runs the campaign now (flock; see CampaignLock)
    base.deck                           the undispersed run, written by runspec_to_deck
    deck.deck                           the user's deck text, as read
    nominal/trajectory.parquet          the undispersed run (report overlay)
    samples/part-<call>-<first_id>.parquet       rows of one finished task (the record)
    trajectories/part-<call>-<first_id>.parquet  the same task's coarse trajectories
                                        (a run_id column; one file per task)
    samples.parquet                     all rows, sorted by run_id (merged from the parts)
    timings.parquet                     run_id, wall/engine time, worker (not deterministic)
    runs/run_id=<i>/full.parquet        one run's full time history (on request)
    percentiles.csv, plots/*.png        the report

Every file is written to a temporary name in its folder and ``os.replace``d, so a
killed campaign leaves whole files (and at most a stray ``.*.tmp``, removed on resume).
The part files are the campaign's record: ``samples.parquet`` is rebuilt from them, so
a damaged ``samples.parquet`` costs nothing.  A task's samples part and trajectories
part share a name; the samples part is written last (the commit).  A task whose part
files are damaged, or whose runs' trajectories or full files do not match the row
counts and sha256 recorded in its rows, is set aside (``damaged-part-...``) and its runs
are run again: a run id therefore lives in exactly one live part of each kind.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import socket
import time
from pathlib import Path
from typing import Any

import numpy as np

from posttraj.io.atomic import save_figure, write_bytes  # noqa: F401  (re-exported)
from posttraj.io.parquet import META_KEY, build_table, encode_table  # noqa: F401
from posttraj.io.results import atomic_write_text

TIMING_COLUMNS = ("wall_time_s", "engine_time_s", "worker")
FILE_COLUMNS = {"full.parquet": "full"}  # per-run files whose size and sha256 rows record
_PART = re.compile(r"^part-(\d+)-(\d+)\.parquet$")
_LEGACY_PART = re.compile(r"^part-(\d+)\.parquet$")


class CampaignFileError(OSError):
    """A campaign file is missing, unreadable or does not match its record."""


# ----------------------------------------------------------------------------- paths
def run_dir(outdir, run_id: int) -> Path:
    return Path(outdir) / "runs" / f"run_id={int(run_id)}"


def full_path(outdir, run_id: int) -> Path:
    """The run's full-resolution trajectory (``full.parquet``, on request)."""
    return run_dir(outdir, run_id) / "full.parquet"


# ----------------------------------------------------------------------------- writing
def file_record(name: str, data: bytes) -> dict:
    """Row columns that let a resume verify a run file: sha256 and byte size."""
    key = FILE_COLUMNS[name]
    return {f"{key}.sha256": hashlib.sha256(data).hexdigest(), f"{key}.bytes": len(data)}


def write_run_file(outdir, run_id: int, name: str, data: bytes) -> Path:
    path = run_dir(outdir, run_id) / name
    write_bytes(path, data)
    return path


def rows_to_columns(rows: list[dict]) -> dict:
    """Column lists (union of keys, None where a row lacks one), in first-seen order."""
    names: dict[str, None] = {}
    for r in rows:
        for k in r:
            names.setdefault(k, None)
    return {k: [r.get(k) for r in rows] for k in names}


def part_path(outdir, call: int, first_id: int, kind: str = "samples") -> Path:
    """``<kind>/part-<call>-<first_id>.parquet`` (kind: samples or trajectories)."""
    return Path(outdir) / kind / f"part-{int(call):04d}-{int(first_id):08d}.parquet"


def write_trajectory_part(outdir, call: int, first_id: int, data: bytes) -> Path:
    path = part_path(outdir, call, first_id, "trajectories")
    write_bytes(path, data)
    return path


def write_part(outdir, call: int, first_id: int, rows: list[dict]) -> Path:
    """``samples/part-<call>-<first_id>.parquet``: the rows of one finished task.

    ``call`` numbers the campaign calls on this folder, so a run rerun by a later call
    (its file was broken) has a newer row that wins the merge.
    """
    path = part_path(outdir, call, first_id)
    write_bytes(path, encode_table(rows_to_columns(rows)))
    return path


def remove_stray_temps(outdir) -> int:
    """Delete ``.*.tmp`` files a killed campaign left behind; returns how many."""
    outdir = Path(outdir)
    count = 0
    for pattern in (
        ".*.tmp",
        "samples/.*.tmp",
        "trajectories/.*.tmp",
        "runs/run_id=*/.*.tmp",
        "nominal/.*.tmp",
        "plots/.*.tmp.png",
    ):
        for p in outdir.glob(pattern):
            p.unlink(missing_ok=True)
            count += 1
    return count


def write_manifest(outdir, manifest: dict) -> None:
    atomic_write_text(
        Path(outdir) / "manifest.json", json.dumps(manifest, indent=2, sort_keys=False) + "\n"
    )


def write_text(path, text: str) -> None:
    atomic_write_text(path, text)


# ----------------------------------------------------------------------------- reading
def read_manifest(outdir) -> dict | None:
    path = Path(outdir) / "manifest.json"
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise CampaignFileError(f"{path}: unreadable ({exc})") from exc


def part_files(outdir, kind: str = "samples") -> list[Path]:
    """The live part files, oldest call first (legacy ``part-<first_id>`` count as call 0)."""
    folder = Path(outdir) / kind
    keyed = []
    for p in folder.glob("part-*.parquet"):
        m = _PART.match(p.name)
        if m:
            keyed.append(((int(m[1]), int(m[2])), p))
        elif (m := _LEGACY_PART.match(p.name)) is not None:
            keyed.append(((0, int(m[1])), p))
    return [p for _, p in sorted(keyed)]


def sample_files(outdir) -> list[Path]:
    """Every file holding sample rows: ``samples.parquet`` (if merged), then the parts."""
    outdir = Path(outdir)
    files = [outdir / "samples.parquet"] if (outdir / "samples.parquet").exists() else []
    return files + part_files(outdir)


def _read_table(path, columns=None):
    import pyarrow.parquet as pq

    try:
        return pq.read_table(path, columns=columns)
    except Exception as exc:  # noqa: BLE001 - ArrowInvalid, OSError, ...: all mean "damaged"
        raise CampaignFileError(f"{path}: unreadable ({type(exc).__name__}: {exc})") from exc


def read_part(path):
    """The rows of one samples part (CampaignFileError if damaged)."""
    return _read_table(path)


def read_rows(outdir, on_damaged=None):
    """All rows of the campaign, one per run id (the newest record wins), sorted by id.

    Reads the part files; ``samples.parquet`` only supplies rows that no part holds (a
    folder merged by an older version).  A damaged file is reported to
    ``on_damaged(path, error)`` and skipped (its runs count as not done).  Returns a
    pyarrow Table (None if there are no rows).
    """
    import pyarrow as pa

    outdir = Path(outdir)
    tables = []
    merged = outdir / "samples.parquet"
    for f in ([merged] if merged.exists() else []) + part_files(outdir):
        try:
            tables.append(_read_table(f))
        except CampaignFileError as exc:
            if on_damaged is not None:
                on_damaged(f, exc)
    if not tables:
        return None
    table = pa.concat_tables(tables, promote_options="permissive")
    ids = table["run_id"].to_numpy()
    # the newest record of each id: the last occurrence in file order
    rev = np.arange(len(ids))[::-1]
    _, last_rev = np.unique(ids[rev], return_index=True)
    keep = np.sort(rev[last_rev])
    keep = keep[np.argsort(ids[keep], kind="stable")]
    return table.take(pa.array(keep))


def done_ids(outdir) -> set[int]:
    """Run ids that have a row (damaged files skipped)."""
    t = read_rows(outdir)
    return set() if t is None else {int(x) for x in t["run_id"].to_pylist()}


def verify_run_files(outdir, row: dict) -> list[str]:
    """Problems with the files a row records (missing, unreadable, checksum): [] if fine."""
    problems = []
    rid = int(row["run_id"])
    for name, key in FILE_COLUMNS.items():
        sha = row.get(f"{key}.sha256")
        if not sha:
            continue
        path = run_dir(outdir, rid) / name
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            problems.append(f"{path} is missing")
            continue
        except OSError as exc:
            problems.append(f"{path} is unreadable ({exc})")
            continue
        if len(data) != row.get(f"{key}.bytes", len(data)) or (
            hashlib.sha256(data).hexdigest() != sha
        ):
            problems.append(
                f"{path} does not match its record ({len(data)} bytes, "
                f"{row.get(f'{key}.bytes')} recorded; checksum differs)"
            )
    return problems


def run_slices(table) -> dict[int, Any]:
    """``run_id -> Table`` (without the run_id column) of a trajectories part."""
    out: dict[int, Any] = {}
    if table.num_rows == 0:
        return out
    ids = table["run_id"].to_numpy()
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    ends = np.r_[starts[1:], len(ids)]
    body = table.drop_columns(["run_id"])
    for a, b in zip(starts, ends, strict=True):
        out[int(ids[a])] = body.slice(int(a), int(b - a))
    return out


def table_sha256(table) -> str:
    """``columns_sha256`` of a table read back from parquet."""
    from posttraj.montecarlo.worker import columns_sha256

    cols = {}
    for name in table.column_names:
        col = table[name]
        cols[name] = (
            np.array(col.to_pylist(), dtype=object)
            if str(col.type) in ("string", "large_string")
            else col.to_numpy()
        )
    return columns_sha256(cols)


def verify_batch(outdir, part: Path, rows: list[dict]) -> list[str]:
    """Problems of one task's files (its trajectories part, its runs' full files): []
    when every run's row count and sha256 match its row."""
    problems = []
    want = {int(r["run_id"]): r for r in rows if r.get("trajectory.sha256")}
    if want:
        tpath = part.parent.parent / "trajectories" / part.name
        try:
            slices = run_slices(_read_table(tpath)) if tpath.exists() else None
        except CampaignFileError as exc:
            slices, problems = {}, [str(exc)]
        if slices is None:
            problems.append(f"{tpath} is missing")
        elif not problems:
            for rid, r in sorted(want.items()):
                t = slices.get(rid)
                if t is None:
                    problems.append(f"{tpath} has no rows of run {rid}")
                elif (
                    t.num_rows != r.get("trajectory.rows")
                    or table_sha256(t) != r["trajectory.sha256"]
                ):
                    problems.append(f"{tpath}: run {rid} does not match its record")
    for r in rows:
        problems += verify_run_files(outdir, r)
    return problems


def read_trajectory_table(outdir, run_id: int, columns=None):
    """One run's coarse trajectory (pyarrow Table, no run_id column); CampaignFileError if
    the campaign holds none for it or its file is damaged."""
    import pyarrow.compute as pc

    outdir = Path(outdir)
    legacy = run_dir(outdir, run_id) / "trajectory.parquet"
    if legacy.exists():  # a campaign written by an older version: a file per run
        return _read_table(legacy, columns)
    want = None if columns is None else ["run_id", *[c for c in columns if c != "run_id"]]
    damaged = []
    for f in part_files(outdir, "trajectories"):
        try:
            meta = _read_meta(f)
        except CampaignFileError:
            damaged.append(f.name)
            continue
        lo, hi = _id_range(meta)
        if lo is not None and hi is not None and not lo <= run_id <= hi:
            continue
        t = _read_table(f, want)
        t = t.filter(pc.equal(t["run_id"], int(run_id)))
        if t.num_rows:
            return t.drop_columns(["run_id"])
    hint = f" (unreadable, so not searched: {', '.join(damaged)})" if damaged else ""
    raise CampaignFileError(
        f"{outdir}: no coarse trajectory of run {run_id} in trajectories/{hint}"
    )


def _read_meta(path):
    import pyarrow.parquet as pq

    try:
        return pq.read_metadata(path)
    except Exception as exc:  # noqa: BLE001
        raise CampaignFileError(f"{path}: unreadable ({type(exc).__name__}: {exc})") from exc


def _id_range(meta) -> tuple[int | None, int | None]:
    """min/max run_id from the row-group statistics (None if not recorded)."""
    lo = hi = None
    for g in range(meta.num_row_groups):
        st = meta.row_group(g).column(0).statistics
        if st is None or not st.has_min_max:
            return None, None
        lo = st.min if lo is None else min(lo, st.min)
        hi = st.max if hi is None else max(hi, st.max)
    return lo, hi


def trajectory_run_ids(outdir) -> list[int]:
    """Run ids that have a coarse trajectory (reads only the run_id columns)."""
    outdir = Path(outdir)
    ids: set[int] = set()
    for f in part_files(outdir, "trajectories"):
        try:
            ids.update(int(x) for x in np.unique(_read_table(f, ["run_id"])["run_id"].to_numpy()))
        except CampaignFileError:
            continue
    for p in (outdir / "runs").glob("run_id=*/trajectory.parquet"):  # older layout
        ids.add(int(p.parent.name.split("=", 1)[1]))
    return sorted(ids)


def iter_trajectories(outdir, columns=None):
    """``(run_id, Table)`` for every run's coarse trajectory, one part file in memory at a
    time (flat memory for any campaign size), in run_id order within each file."""
    want = None if columns is None else ["run_id", *[c for c in columns if c != "run_id"]]
    for f in part_files(outdir, "trajectories"):
        try:
            t = _read_table(f, want)
        except CampaignFileError:
            continue
        yield from run_slices(t).items()


def read_run_file(outdir, run_id: int, name: str = "full.parquet", columns=None):
    """A run file as a pyarrow Table; CampaignFileError (clear message) if missing/damaged."""
    path = run_dir(outdir, run_id) / name
    if not path.exists():
        raise CampaignFileError(f"{path} is missing")
    return _read_table(path, columns)


def campaign_row(outdir, run_id: int) -> dict | None:
    """The row of ``run_id`` (None if the campaign has none)."""
    import pyarrow.compute as pc

    t = read_rows(outdir)
    if t is None:
        return None
    t = t.filter(pc.equal(t["run_id"], int(run_id)))
    if not t.num_rows:
        return None
    row = t.to_pylist()[0]
    for c in TIMING_COLUMNS:
        row.pop(c, None)
    return row


def status_counts(table) -> dict[str, int]:
    from collections import Counter

    if table is None:
        return {}
    return dict(Counter(table["status"].to_pylist()))


# ----------------------------------------------------------------------------- merging
def consolidate(outdir, leading: list[str], units: dict, meta: dict, table=None) -> int:
    """Write ``samples.parquet`` (one row per id, sorted by run_id) and ``timings.parquet``
    from the part files (which stay: they are the record).  Returns the number of rows.

    Column order: ``leading`` first, then the others sorted by name, so the file's bytes
    depend only on the rows, not on the order in which tasks finished.  ``table``: the
    rows if the caller has just read them (``read_rows``), so the parts are read once.
    """
    import pyarrow as pa
    import pyarrow.compute as pc

    outdir = Path(outdir)
    if table is None:
        table = read_rows(outdir)
    if table is None:
        return 0
    names = table.column_names
    lead = [c for c in leading if c in names]
    timing = [c for c in TIMING_COLUMNS if c in names]
    rest = sorted(c for c in names if c not in lead and c not in timing)
    samples = {c: table[c].combine_chunks() for c in lead + rest}
    for c, arr in samples.items():  # a column that is null in every row stays float
        if pa.types.is_null(arr.type):
            samples[c] = pc.cast(arr, pa.float64())
    units = {**units, **{c: {"unit": "B"} for c in samples if c.endswith(".bytes")}}
    write_bytes(outdir / "samples.parquet", encode_table(samples, units, meta))
    tcols = {"run_id": table["run_id"].combine_chunks()}
    for c in timing:
        tcols[c] = table[c].combine_chunks()
    write_bytes(
        outdir / "timings.parquet",
        encode_table(
            tcols,
            {"wall_time_s": {"unit": "s"}, "engine_time_s": {"unit": "s"}},
            {"note": "per-run wall time; not deterministic"},
        ),
    )
    return table.num_rows


# ----------------------------------------------------------------------------- lock
class CampaignLocked(RuntimeError):
    """Another process holds the campaign folder."""


class CampaignLock:
    """An exclusive ``flock`` on ``OUTDIR/.lock`` for the life of a campaign call.

    The file holds the holder's pid, host, start time and command, for the message a
    second campaign prints.  The kernel releases the lock when the holder exits in any
    way (SIGKILL included), so a lock is never stale.
    """

    def __init__(self, outdir, command: str = ""):
        self.path = Path(outdir) / ".lock"
        self.command = command
        self.fd: int | None = None

    def acquire(self) -> CampaignLock:
        import fcntl

        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                holder = json.loads(os.pread(fd, 65536, 0) or b"{}")
            except ValueError:
                holder = {}
            os.close(fd)
            who = (
                f"pid {holder.get('pid', '?')} on {holder.get('host', '?')}, "
                f"since {holder.get('since', '?')}"
            )
            if holder.get("command"):
                who += f": {holder['command']}"
            raise CampaignLocked(
                f"{self.path.parent} is in use by another campaign ({who}); "
                "wait for it to finish or stop it"
            ) from None
        info = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "since": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "command": self.command,
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing the descriptor drops the flock
            self.fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
        return False
