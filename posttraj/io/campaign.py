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
# Rows per row group of the merged samples.parquet and timings.parquet: the merge holds
# about this many rows (and the few part files they come from) in memory at a time,
# whatever the campaign size.  The files' bytes depend on it, so it is a constant.
MERGE_ROWS = 1024


class RowIndex:
    """Where every run id's newest row is, from the sample files' footers and run_id
    columns only (``read_rows``' rule: ``samples.parquet`` first, then the parts, oldest
    call first; the last occurrence of an id wins).

    ``schema`` is the files' schemas unified as ``pyarrow.concat_tables(...,
    promote_options="permissive")`` unifies them; ``ids`` the run ids, sorted.
    ``chunks`` then reads the rows a few files (row groups) at a time.  A file whose
    footer or run_id column does not read is reported to ``on_damaged(path, error)``
    and skipped, as by ``read_rows``; one replaced or changed after it was indexed is
    not read (CampaignFileError).
    """

    def __init__(self, outdir, on_damaged=None):
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.files: list[Path] = []
        self.stats: list[tuple] = []
        self.names: list[set[str]] = []
        self.group_starts: list[np.ndarray] = []
        schemas, ids, where, rows = [], [], [], []
        for f in sample_files(outdir):
            try:
                try:
                    pf = pq.ParquetFile(f)
                    rid = pf.read(columns=["run_id"])["run_id"].to_numpy()
                except Exception as exc:  # noqa: BLE001 - ArrowInvalid, OSError, KeyError
                    raise CampaignFileError(
                        f"{f}: unreadable ({type(exc).__name__}: {exc})"
                    ) from exc
            except CampaignFileError as exc:
                if on_damaged is not None:
                    on_damaged(f, exc)
                continue
            k = len(self.files)
            self.files.append(f)
            self.stats.append(_identity(f))
            schema = pf.schema_arrow
            schemas.append(schema)
            self.names.append(set(schema.names))
            md = pf.metadata
            sizes = [md.row_group(g).num_rows for g in range(md.num_row_groups)]
            self.group_starts.append(np.cumsum([0, *sizes]))
            ids.append(np.asarray(rid, dtype=np.int64))
            where.append(np.full(len(rid), k, dtype=np.int64))
            rows.append(np.arange(len(rid), dtype=np.int64))
        self.schema = (
            pa.unify_schemas(schemas, promote_options="permissive") if schemas else pa.schema([])
        )
        all_ids = np.concatenate(ids) if ids else np.zeros(0, np.int64)
        # the newest record of each id: the last occurrence in file order
        rev = np.arange(len(all_ids))[::-1]
        _, last_rev = np.unique(all_ids[rev], return_index=True)
        keep = np.sort(rev[last_rev])
        keep = keep[np.argsort(all_ids[keep], kind="stable")]
        self.ids = all_ids[keep]
        self.file = (np.concatenate(where) if where else all_ids)[keep]
        self.row = (np.concatenate(rows) if rows else all_ids)[keep]

    def __len__(self) -> int:
        return len(self.ids)

    def chunks(self, columns: list[str], types: dict | None = None, size: int = 0):
        """Dicts ``name -> pyarrow.Array`` of the newest rows, ``size`` (default
        MERGE_ROWS) rows at a time in run_id order: the ``columns`` (names of
        ``schema``) in that order, each of its type in ``types`` (default its unified
        type; a column a file lacks is null there).  Holds at most the row groups that
        rows of the current chunk come from, and those rows of later chunks are in."""
        import pyarrow as pa

        size = int(size or MERGE_ROWS)
        types = {c: (types or {}).get(c, self.schema.field(c).type) for c in columns}
        # the row group of every row, and the last position each group is needed at
        group = np.zeros(len(self.ids), dtype=np.int64)
        for k in np.unique(self.file):
            sel = self.file == k
            group[sel] = np.searchsorted(self.group_starts[k], self.row[sel], side="right") - 1
        key = self.file * (1 << 32) + group
        last: dict[int, int] = {}
        for pos, kk in enumerate(key.tolist()):
            last[kk] = pos
        cache: dict[int, Any] = {}
        for a in range(0, len(self.ids), size):
            b = min(len(self.ids), a + size)
            pieces, order = [], []
            for kk in np.unique(key[a:b]).tolist():
                k, g = divmod(kk, 1 << 32)
                if kk not in cache:
                    want = [c for c in columns if c in self.names[k]] or ["run_id"]
                    cache[kk] = self._read_group(k, g, want)
                sel = np.flatnonzero(key[a:b] == kk)
                local = self.row[a:b][sel] - self.group_starts[k][g]
                pieces.append(cache[kk].take(pa.array(local)))
                order.append(sel)
            for kk in [kk for kk in cache if last[kk] < b]:
                del cache[kk]
            table = pa.concat_tables(pieces, promote_options="permissive")
            table = table.take(pa.array(np.argsort(np.concatenate(order), kind="stable")))
            out = {}
            for c in columns:
                if c in table.column_names:
                    arr = table[c].combine_chunks()
                    out[c] = arr if arr.type == types[c] else arr.cast(types[c])
                else:
                    out[c] = pa.nulls(table.num_rows, types[c])
            yield out

    def _read_group(self, k: int, g: int, columns: list[str]):
        import pyarrow.parquet as pq

        f = self.files[k]
        try:
            if _identity(f) != self.stats[k]:
                raise CampaignFileError(f"{f} changed since its rows were indexed")
            return pq.ParquetFile(f).read_row_group(g, columns=columns)
        except CampaignFileError:
            raise
        except Exception as exc:  # noqa: BLE001 - a file damaged after its footer was read
            raise CampaignFileError(f"{f}: unreadable ({type(exc).__name__}: {exc})") from exc

    def table(self, columns: list[str]):
        """The newest rows' ``columns`` (those the files have) as one pyarrow Table, sorted
        by run_id: for a few columns (the worst-K metric, the status)."""
        import pyarrow as pa

        cols = [c for c in columns if c in self.schema.names]
        parts = [pa.table(ch) for ch in self.chunks(cols)]
        if not parts:
            return pa.table({c: pa.array([], self.schema.field(c).type) for c in cols})
        return pa.concat_tables(parts)


def _identity(path) -> tuple:
    st = os.stat(path)
    return (st.st_ino, st.st_size, st.st_mtime_ns)


def write_merged(path, index: RowIndex, columns: list[str], types, units, meta) -> None:
    """Write ``columns`` of the newest rows to ``path`` (atomic), one row group of
    MERGE_ROWS rows at a time (``build_table``'s units and metadata, ``encode_table``'s
    encoding)."""
    import pyarrow.parquet as pq

    from posttraj.io.atomic import write_with
    from posttraj.io.parquet import write_options

    def write(tmp: str) -> None:
        writer = None
        try:
            for cols in index.chunks(columns, types):
                table = build_table(cols, units, meta)
                if writer is None:
                    writer = pq.ParquetWriter(tmp, table.schema, **write_options(table.schema))
                writer.write_table(table, row_group_size=len(table))
        finally:
            if writer is not None:
                writer.close()

    write_with(path, write)


def consolidate(outdir, leading: list[str], units: dict, meta: dict, index=None) -> int:
    """Write ``samples.parquet`` (one row per id, sorted by run_id) and ``timings.parquet``
    from the part files (which stay: they are the record).  Returns the number of rows.

    Column order: ``leading`` first, then the others sorted by name, so the file's bytes
    depend only on the rows, not on the order in which tasks finished.  A column that
    is null in every row is float64.  Both files are written in row groups of
    MERGE_ROWS rows, read from the parts as they are needed (``RowIndex.chunks``), so
    the parent never holds every row at once.  ``index``: a ``RowIndex`` of the folder
    if the caller has one.
    """
    import pyarrow as pa

    outdir = Path(outdir)
    if index is None:
        index = RowIndex(outdir)
    if not len(index):
        return 0
    names = index.schema.names
    lead = [c for c in leading if c in names]
    timing = [c for c in TIMING_COLUMNS if c in names]
    rest = sorted(c for c in names if c not in lead and c not in timing)
    types = {c: index.schema.field(c).type for c in names}
    as_float = {c: pa.float64() if pa.types.is_null(t) else t for c, t in types.items()}
    units = {**units, **{c: {"unit": "B"} for c in lead + rest if c.endswith(".bytes")}}
    write_merged(
        outdir / "timings.parquet",
        index,
        ["run_id", *timing],
        types,
        {"wall_time_s": {"unit": "s"}, "engine_time_s": {"unit": "s"}},
        {"note": "per-run wall time; not deterministic"},
    )
    # last: samples.parquet may be one of the files read (an older folder's rows), and
    # the index no longer reads it once it is replaced
    write_merged(outdir / "samples.parquet", index, lead + rest, as_float, units, meta)
    return len(index)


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
