"""Envelope of line tensions over every run of a campaign, out of core and peak-safe.

The campaign's time span is cut into ``n_bins`` equal bins.  Each trajectory file is
read alone (time and the tension columns only) and reduced to, per bin, its largest and
smallest value (samples inside the bin and the curve interpolated at the bin edges, so a
bin the run crosses between two samples is never empty) and its value at the bin centre.
These ``(runs, bins)`` arrays live in memory-mapped temporary files, and the percentiles
across runs are taken a block of bins at a time: memory stays bounded whatever N.  A
mapping's touched pages count in the process's resident memory until it is unmapped
(file-backed, but ``top`` shows them: 1.45 GB for the report of 10^4 runs), so the files
are mapped again every REMAP_RUNS runs written, and each block is read through a mapping
of its own.

The upper curves (max, p99) are taken over the bins' maxima and the lower ones (min, p1)
over their minima.  A campaign may store coarse trajectories (a 0.1 s grid) while its
``samples.parquet`` holds each run's true peak and its time: those peaks are put into
their bins too, so the drawn max envelope reaches every run's largest tension exactly
(its time kept to within one bin) whatever the trajectories' resolution.
"""

from __future__ import annotations

import math
import tempfile
import warnings
from pathlib import Path

import numpy as np

UPPER = ("max", "p99")
LOWER = ("min", "p1")
# runs written through one mapping of the envelope's files (12 kB per run and array at
# 1500 bins: 256 runs x 12 arrays of 4 lines is 37 MB of resident pages at most)
REMAP_RUNS = 256


def trajectory_files(outdir) -> list[tuple[int, Path]]:
    """``[(first run_id, path)]`` of every file holding coarse trajectories: the campaign's
    ``trajectories/part-*.parquet`` (many runs each, a run_id column), or an older
    campaign's ``runs/run_id=*/trajectory.parquet`` (one run each)."""
    from posttraj.io.campaign import part_files

    out = [(-1, p) for p in part_files(outdir, "trajectories")]
    for p in Path(outdir).glob("runs/run_id=*/trajectory.parquet"):
        try:
            out.append((int(p.parent.name.split("=", 1)[1]), p))
        except ValueError:
            continue
    return sorted(out, key=lambda x: (x[0], str(x[1])))


def _runs_of(run_id: int, path: Path, lines):
    """``(run_id, Table of time + the tension columns present)`` of every run in a file."""
    import pyarrow.parquet as pq

    from posttraj.io.campaign import run_slices

    names = set(pq.read_schema(path).names)
    cols = ["time"] + [f"{ln}.tension" for ln in lines if f"{ln}.tension" in names]
    if "run_id" in names:
        yield from run_slices(pq.read_table(path, columns=["run_id", *cols])).items()
    else:
        yield run_id, pq.read_table(path, columns=cols)


def _time_span(files) -> tuple[float, float]:
    """Smallest start and largest end time, from the parquet column statistics."""
    import pyarrow.parquet as pq

    lo, hi = math.inf, -math.inf
    for _, f in files:
        md = pq.ParquetFile(f).metadata
        j = md.schema.to_arrow_schema().get_field_index("time")
        if j < 0:
            continue
        for g in range(md.num_row_groups):
            s = md.row_group(g).column(j).statistics
            if s is not None and s.has_min_max:
                lo, hi = min(lo, float(s.min)), max(hi, float(s.max))
    return lo, hi


def bin_reduce(t, y, edges):
    """Per bin of ``edges``: (max, min, value at the centre) of the curve (t, y).

    The curve counts inside its own span only (NaN elsewhere).

    Parameters
    ----------
    t : ndarray, shape (n,)
        Ascending time [s].
    y : ndarray, shape (n,)
    edges : ndarray, shape (m + 1,)

    Returns
    -------
    ymax, ymin, ymid : ndarray, shape (m,)
    """
    m = edges.size - 1
    ymax = np.full(m, -np.inf)
    ymin = np.full(m, np.inf)
    b = np.searchsorted(edges, t, side="right") - 1
    b[t == edges[-1]] = m - 1
    inside = (b >= 0) & (b < m)
    np.maximum.at(ymax, b[inside], y[inside])
    np.minimum.at(ymin, b[inside], y[inside])
    in_span = (edges >= t[0]) & (edges <= t[-1])
    ye = np.interp(edges, t, y)
    left, right = in_span[:-1], in_span[1:]
    ymax = np.where(left, np.maximum(ymax, ye[:-1]), ymax)
    ymax = np.where(right, np.maximum(ymax, ye[1:]), ymax)
    ymin = np.where(left, np.minimum(ymin, ye[:-1]), ymin)
    ymin = np.where(right, np.minimum(ymin, ye[1:]), ymin)
    centers = 0.5 * (edges[:-1] + edges[1:])
    covered = (edges[1:] >= t[0]) & (edges[:-1] <= t[-1])
    ymid = np.where((centers >= t[0]) & (centers <= t[-1]), np.interp(centers, t, y), np.nan)
    ymax = np.where(covered & np.isfinite(ymax), ymax, np.nan)
    ymin = np.where(covered & np.isfinite(ymin), ymin, np.nan)
    return ymax, ymin, ymid


def tension_envelope(
    outdir,
    lines: list[str],
    n_bins: int = 1500,
    block: int = 250,
    run_peaks: dict | None = None,
    run_ids=None,
):
    """Envelope of ``<line>.tension`` over every trajectory of the campaign in ``outdir``
    (or over the runs ``run_ids`` only: the report passes the runs its statistics use,
    so that a failed run's trajectory, e.g. a numerical blow-up, is not drawn as a load).

    ``run_peaks[run_id][line] = (peak, time)`` (from ``samples.parquet``) are added to
    the bins of the runs that have a trajectory.

    Returns ``(centers, {line: {"max", "p99", "p50", "p1", "min": (n_bins,)}}, run_ids,
    peaks)`` where ``peaks[line]`` is ``(value, run_id, time)`` of the largest tension
    seen, or ``(None, {}, [], {})`` without trajectories.  ``p50`` is the median of the
    runs' values at the bin centres.
    """
    files = trajectory_files(outdir)
    if not files or not lines:
        return None, {}, [], {}
    t_lo, t_hi = _time_span(files)
    if not (math.isfinite(t_lo) and math.isfinite(t_hi)) or t_hi <= t_lo:
        return None, {}, [], {}
    edges = np.linspace(t_lo, t_hi, n_bins + 1)
    centers = 0.5 * (edges[:-1] + edges[1:])
    from posttraj.io.campaign import trajectory_run_ids

    keep = None if run_ids is None else {int(i) for i in run_ids}
    n = len([i for i in trajectory_run_ids(outdir) if keep is None or int(i) in keep])
    env: dict = {}
    peaks: dict = {ln: (-math.inf, None, math.nan) for ln in lines}
    used: list[int] = []
    with tempfile.TemporaryDirectory(prefix="posttraj-envelope-") as tmp:
        paths = {
            (ln, kind): Path(tmp) / f"{k}_{kind}.npy"
            for k, ln in enumerate(lines)
            for kind in ("max", "min", "mid")
        }
        arrays = {
            key: np.lib.format.open_memmap(path, mode="w+", dtype=np.float64, shape=(n, n_bins))
            for key, path in paths.items()
        }
        row = 0

        def runs():
            for first, f in files:
                try:
                    yield from list(_runs_of(first, f, lines))
                except Exception:  # noqa: BLE001 - an unreadable trajectory file is left out
                    continue

        for run_id, t in runs():
            if keep is not None and int(run_id) not in keep:
                continue
            if row >= n:
                break
            time = t["time"].to_numpy()
            if time.size < 2:
                continue
            for ln in lines:
                if f"{ln}.tension" not in t.column_names:
                    for kind in ("max", "min", "mid"):
                        arrays[(ln, kind)][row] = np.nan
                    continue
                y = t[f"{ln}.tension"].to_numpy()
                hi, lo, mid = bin_reduce(time, y, edges)
                extra = (run_peaks or {}).get(run_id, {}).get(ln)
                true_peak = extra is not None and np.isfinite(extra[0]) and np.isfinite(extra[1])
                if true_peak:
                    # the stored rows are float32: rounding may lift a sample a few ulp
                    # above the run's true peak, which bounds every one of its samples
                    hi = np.minimum(hi, extra[0])
                    k = int(
                        np.clip(np.searchsorted(edges, extra[1], side="right") - 1, 0, n_bins - 1)
                    )
                    hi[k] = extra[0] if np.isnan(hi[k]) else max(hi[k], extra[0])
                    if extra[0] > peaks[ln][0]:
                        peaks[ln] = (float(extra[0]), run_id, float(extra[1]))
                arrays[(ln, "max")][row] = hi
                arrays[(ln, "min")][row] = lo
                arrays[(ln, "mid")][row] = mid
                i = int(np.nanargmax(y)) if np.isfinite(y).any() and not true_peak else None
                if i is not None and y[i] > peaks[ln][0]:
                    peaks[ln] = (float(y[i]), run_id, float(time[i]))
            used.append(run_id)
            row += 1
            if row % REMAP_RUNS == 0:  # unmap the pages written so far (module docstring)
                for a in arrays.values():
                    a.flush()
                arrays = {key: np.lib.format.open_memmap(p, mode="r+") for key, p in paths.items()}
        for a in arrays.values():
            a.flush()
        del arrays

        def read_block(key, sl):  # through a mapping of its own, unmapped when read
            a = np.lib.format.open_memmap(paths[key], mode="r")
            out = np.array(a[:row, sl])
            del a
            return out

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN bins stay NaN
            for ln in lines:
                out = {k: np.full(n_bins, np.nan) for k in ("max", "p99", "p50", "p1", "min")}
                for s in range(0, n_bins, block):
                    sl = slice(s, min(n_bins, s + block))
                    hi = read_block((ln, "max"), sl)
                    lo = read_block((ln, "min"), sl)
                    mid = read_block((ln, "mid"), sl)
                    out["max"][sl] = np.nanmax(hi, axis=0)
                    out["p99"][sl] = np.nanpercentile(hi, 99, axis=0)
                    out["p50"][sl] = np.nanpercentile(mid, 50, axis=0)
                    out["p1"][sl] = np.nanpercentile(lo, 1, axis=0)
                    out["min"][sl] = np.nanmin(lo, axis=0)
                env[ln] = out
    peaks = {ln: p for ln, p in peaks.items() if p[1] is not None}
    return centers, env, used, peaks
