"""Benchmark: Monte Carlo campaigns of decks/case3_montecarlo.deck with the default outputs.

    python benchmarks/montecarlo.py --json [-n 1000] [--workers 2] [--repeat 3]
        [--efficiency-n 300] [--rss-n 10000] [--report] [--set PATH=VALUE ...]

Prints (one JSON object with --json):
- the campaign of ``-n`` runs on ``--workers`` workers, ``--repeat`` times: wall time (best,
  median, max), runs/s, the warm-up (nominal run in the parent) apart;
- the per-run cost outside the engine: in the worker (run wall time minus ``simulate``),
  and end to end (W x campaign wall after warm-up / N minus the mean engine time: sampling,
  applying, summarising, encoding, pickling, the parent's writes, scheduling), and the
  parent's own CPU time per run (it shares the cores with the workers);
- parallel efficiency for W = 1, 2: runs/s on W workers / (W x runs/s on one), from
  campaigns of ``--efficiency-n`` runs;
- the folder size (total and per 1000 runs) and what makes it up;
- ``--rss-n`` runs through a Dask LocalCluster (2 worker processes, 1 thread each): the
  parent's RSS before, at its largest (the kernel's high-water mark, so the final merge
  counts), as each tenth of the runs is done, before the merge and at the end (0 skips it);
- ``--report``: the time and parent peak RSS of the report step (of the ``-n`` campaign,
  and of the Dask campaign's folder with ``--rss-n``);
- ``--stages K``: the per-run overhead outside the engine by stage, from K runs in this
  process (best of ``--repeat`` passes; the stages of ``worker.run_one``/``run_batch``:
  applying the draws, reading them back, the summary, the coarse selection, its sha256,
  the batch's parquet encoding, and the parent's samples part).

Not a timed test: run it on a quiet machine, several times.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def rss_mb(key: str = "VmRSS") -> float:
    """The parent's resident set (``VmHWM``: its peak since the last reset), MB."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def reset_peak_rss() -> bool:
    """Set the kernel's peak-RSS mark (VmHWM) to the current RSS (Linux >= 4.0)."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


class RssSampler:
    """The parent's RSS every ``period`` seconds while running, and its exact peak: the
    kernel's high-water mark, reset on entry, so a spike between samples (the final
    merge) counts too."""

    def __init__(self, period: float = 0.2):
        self.period = period
        self.samples: list[float] = []
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.is_set():
            self.samples.append(rss_mb())
            self._stop.wait(self.period)

    def __enter__(self):
        self.hwm_reset = reset_peak_rss()
        self.start = rss_mb()
        self._t.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()
        self.end = rss_mb()
        self.hwm = rss_mb("VmHWM") if self.hwm_reset else float("nan")
        return False

    @property
    def peak(self) -> float:
        """The largest RSS while running (the high-water mark where the kernel has one)."""
        sampled = max(self.samples + [self.end])
        return max(sampled, self.hwm) if self.hwm_reset else sampled


def folder_bytes(out: Path) -> dict:
    sizes: dict[str, int] = {}
    for p in out.rglob("*"):
        if p.is_file():
            top = p.relative_to(out).parts[0]
            key = top if top in ("samples", "trajectories", "runs", "nominal", "plots") else p.name
            sizes[key] = sizes.get(key, 0) + p.stat().st_size
    return dict(sorted(sizes.items(), key=lambda kv: -kv[1]))


PARENT_CPU_S = float("nan")  # CPU time of the parent in the last campaign() [s]


def campaign(deck, n, workers, out, batch_size, overrides, executor=None, progress=None):
    from posttraj.montecarlo.campaign import run_campaign

    if out.exists():
        shutil.rmtree(out)
    global PARENT_CPU_S
    cpu0 = time.process_time()
    t0 = time.perf_counter()
    res = run_campaign(
        deck,
        n,
        7,
        out,
        workers=workers,
        batch_size=batch_size,
        overrides=overrides,
        executor=executor,
        progress=progress,
    )
    wall = time.perf_counter() - t0
    PARENT_CPU_S = time.process_time() - cpu0  # the parent's own CPU (its threads), not workers'
    return res, wall


def timings(out: Path) -> dict:
    import numpy as np
    import pyarrow.parquet as pq

    t = pq.read_table(out / "timings.parquet")
    wall = t["wall_time_s"].to_numpy()
    eng = t["engine_time_s"].to_numpy()
    ok = np.isfinite(wall) & np.isfinite(eng)
    return {
        "run_wall_mean_s": float(wall[ok].mean()),
        "engine_mean_s": float(eng[ok].mean()),
        "in_worker_overhead_mean_ms": float((wall[ok] - eng[ok]).mean() * 1e3),
        "in_worker_overhead_p50_ms": float(np.median(wall[ok] - eng[ok]) * 1e3),
    }


def stages(deck: str, overrides, k: int, repeat: int) -> dict:
    """Milliseconds per run of each stage outside the engine (see the module docstring)."""
    import warnings

    from posttraj.executive.run import simulate
    from posttraj.io.campaign import rows_to_columns
    from posttraj.io.parquet import encode_table
    from posttraj.io.results import file_meta, summarize
    from posttraj.montecarlo import dispersions as mcd
    from posttraj.montecarlo import worker
    from posttraj.montecarlo.campaign import Campaign

    plan = Campaign.prepare(deck, 1000, 7, "unused", overrides=overrides).plan
    targets = [d.target for d in plan.dispersions]
    worker.run_batch(plan, [k, k + 1])  # first-call costs (imports) apart
    best: dict[str, float] = {}
    for rep in range(max(1, repeat)):
        acc: dict[str, float] = {}

        def tick(name, t0, acc=acc):
            t1 = time.perf_counter()
            acc[name] = acc.get(name, 0.0) + (t1 - t0)
            return t1

        ids = list(range(rep * k, rep * k + k))
        t = time.perf_counter()
        draws = mcd.sample_inputs(plan.dispersions, plan.n, plan.seed, ids=ids)
        t = tick("sample", t)
        runs, rows = [], []
        for i, d in zip(ids, draws, strict=True):
            run = mcd.apply(plan.base, d)
            t = tick("apply", t)
            row = {f"input.{x}": v for x, v in mcd.applied_values(run, targets, d).items()}
            t = tick("read back", t)
            traj = simulate(run, keep_rows=worker._rows_kept(plan.outputs, False, i))
            t = tick("ENGINE (simulate)", t)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                row.update(worker.summary_row(summarize(traj)))
            t = tick("summary", t)
            coarse = worker.coarse_columns(traj.columns, plan.outputs.coarse_dt)
            t = tick("coarse selection", t)
            row["trajectory.sha256"] = worker.columns_sha256(coarse)
            t = tick("coarse sha256", t)
            meta = file_meta(traj, plan.deck_sha256, plan.seed)
            runs.append({"run_id": i, "coarse": coarse, "units": traj.units, "meta": meta})
            rows.append(row)
            del traj
            t = tick("file meta, freeing", t)
        worker.encode_coarse_batch(plan, runs)
        t = tick("batch parquet encoding", t)
        encode_table(rows_to_columns(rows))
        t = tick("samples part (parent)", t)
        for name, v in acc.items():
            best[name] = min(best.get(name, float("inf")), v * 1e3 / k)
    out = {name: round(v, 3) for name, v in best.items()}
    out["total outside the engine"] = round(
        sum(v for n, v in best.items() if not n.startswith("ENGINE")), 3
    )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--batch-size", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=3, help="campaigns of -n runs (best, spread)")
    ap.add_argument("--efficiency-n", type=int, default=300, help="runs for W = 1, 2 (0: skip)")
    ap.add_argument("--rss-n", type=int, default=10000, help="Dask LocalCluster runs (0: skip)")
    ap.add_argument("--deck", default=str(ROOT / "decks" / "case3_montecarlo.deck"))
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE")
    ap.add_argument("--report", action="store_true", help="also time the report step")
    ap.add_argument("--stages", type=int, default=0, metavar="K", help="per-stage ms of K runs")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()

    # compile cache: a separate process, so the campaign's own warm-up is the warm-cache cost
    t0 = time.perf_counter()
    subprocess.run(
        [
            sys.executable,
            "-c",
            "from posttraj.cases import paper_run; from posttraj.executive.run "
            "import simulate; simulate(paper_run(case=3, t_end=0.05))",
        ],
        check=True,
    )
    cache_warm_s = time.perf_counter() - t0
    tmp = Path(tempfile.mkdtemp(prefix="posttraj-bench-"))
    result: dict = {
        "deck": Path(args.deck).name,
        "overrides": args.overrides,
        "cpus": os.cpu_count(),
        "load_average_start": list(os.getloadavg()),
        "cold_process_engine_load_s": round(cache_warm_s, 3),
    }
    if args.stages:
        result["stages_runs"] = args.stages
        result["stages_ms_per_run"] = stages(args.deck, args.overrides, args.stages, args.repeat)
    try:
        walls, after, parent_cpu, last = [], [], [], None
        for _ in range(args.repeat):
            res, wall = campaign(
                args.deck, args.n, args.workers, tmp / "main", args.batch_size, args.overrides
            )
            parent_cpu.append(PARENT_CPU_S)
            walls.append(wall)
            after.append(wall - res.warmup_s)
            last = res
        out = tmp / "main"
        tm = timings(out)
        best_after = min(after)
        e2e = args.workers * best_after / args.n - tm["engine_mean_s"]
        size = folder_bytes(out)
        total = sum(size.values())
        result.update(
            runs=args.n,
            workers=args.workers,
            repeat=args.repeat,
            wall_s_best=round(min(walls), 3),
            wall_s_median=round(statistics.median(walls), 3),
            wall_s_max=round(max(walls), 3),
            wall_s_all=[round(w, 3) for w in walls],
            warmup_s_last=round(last.warmup_s, 3),
            campaign_s_after_warmup_best=round(best_after, 3),
            runs_per_s_best=round(args.n / min(walls), 2),
            engine_mean_ms=round(tm["engine_mean_s"] * 1e3, 2),
            run_wall_mean_ms=round(tm["run_wall_mean_s"] * 1e3, 2),
            overhead_in_worker_mean_ms=round(tm["in_worker_overhead_mean_ms"], 3),
            overhead_in_worker_p50_ms=round(tm["in_worker_overhead_p50_ms"], 3),
            overhead_end_to_end_ms=round(e2e * 1e3, 3),
            # the parent's CPU per run (nominal run, scheduling, writing parts, the merge):
            # on 2 cores it competes with the workers
            parent_cpu_ms_per_run=round(min(parent_cpu) * 1e3 / args.n, 3),
            counts=last.counts,
            folder_bytes=total,
            folder_mb_per_1000_runs=round(total / 1e6 * 1000 / args.n, 2),
            folder_bytes_by_part=size,
        )
        if args.report:
            from posttraj.montecarlo.report import write_report

            with RssSampler() as s:
                t1 = time.perf_counter()
                write_report(out)
                result["report_s"] = round(time.perf_counter() - t1, 3)
            result["report_parent_rss_growth_mb"] = round(s.peak - s.start, 1)
        if args.efficiency_n:
            rate = {}
            for w in (1, 2):
                res, wall = campaign(
                    args.deck, args.efficiency_n, w, tmp / f"eff{w}", None, args.overrides
                )
                rate[w] = args.efficiency_n / (wall - res.warmup_s)
                shutil.rmtree(tmp / f"eff{w}")
            result["efficiency_runs"] = args.efficiency_n
            result["runs_per_s_by_workers"] = {str(w): round(r, 2) for w, r in rate.items()}
            result["parallel_efficiency"] = {
                str(w): round(rate[w] / (w * rate[1]), 3) for w in rate
            }
        if args.rss_n:
            from dask.distributed import Client, LocalCluster

            with (
                LocalCluster(
                    processes=True,
                    n_workers=2,
                    threads_per_worker=1,
                    host="127.0.0.1",
                    dashboard_address="127.0.0.1:0",
                ) as cluster,
                Client(cluster) as client,
            ):
                ex = client.get_executor(pure=False)
                marks: dict[int, float] = {}  # RSS as each tenth of the runs is done

                def progress(done, n, counts):
                    marks[done * 10 // n] = rss_mb()

                with RssSampler() as s:
                    res, wall = campaign(
                        args.deck, args.rss_n, 2, tmp / "dask", None, args.overrides, ex, progress
                    )
            peak = s.peak
            result["dask_runs"] = args.rss_n
            result["dask_wall_s"] = round(wall, 2)
            result["dask_counts"] = res.counts
            result["dask_parent_rss_start_mb"] = round(s.start, 1)
            result["dask_parent_rss_peak_mb"] = round(peak, 1)
            result["dask_parent_rss_end_mb"] = round(s.end, 1)
            result["dask_parent_rss_growth_mb"] = round(peak - s.start, 1)
            result["dask_parent_rss_peak_exact"] = s.hwm_reset  # the kernel's high-water mark
            result["dask_parent_rss_by_tenth_mb"] = [round(marks[k], 1) for k in sorted(marks)]
            result["dask_parent_rss_before_merge_mb"] = round(marks[max(marks)], 1)
            result["dask_folder_mb"] = round(sum(folder_bytes(tmp / "dask").values()) / 1e6, 1)
            if args.report:  # out of core: one trajectory part in memory at a time
                from posttraj.montecarlo.report import write_report

                with RssSampler() as s:
                    t1 = time.perf_counter()
                    write_report(tmp / "dask")
                    result["dask_report_s"] = round(time.perf_counter() - t1, 3)
                result["dask_report_parent_rss_growth_mb"] = round(s.peak - s.start, 1)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    result.update(
        load_average_end=list(os.getloadavg()),
        python=platform.python_version(),
        machine=platform.machine(),
    )
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:32s} {v}")


if __name__ == "__main__":
    main()
