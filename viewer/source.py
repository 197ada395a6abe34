"""Find what an output folder holds: one run, or a Monte Carlo campaign (docs/FORMATS.md).

A folder with ``samples.parquet`` is a campaign whose runs live in
``runs/run_id=<i>/trajectory.parquet``; otherwise ``trajectory.parquet`` is one run.
Reading goes through :mod:`posttraj.io.parquet`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

WORST = "worst peak tension"
GOOD_STATUSES = ("ok", "landed")  # as posttraj.montecarlo.analysis (not imported: light)


@dataclass(frozen=True)
class OutputFolder:
    """An opened output folder. ``samples`` is None for a single run."""

    path: Path
    kind: str  # "run" or "montecarlo"
    samples: Any  # pandas.DataFrame, or None for a single run
    run_ids: tuple[int, ...]

    @property
    def is_montecarlo(self) -> bool:
        return self.kind == "montecarlo"

    def trajectory_path(self, run_id: int | None = None) -> Path | None:
        """The file of one run: a single run's trajectory.parquet, a campaign run's
        full-resolution full.parquet, or its older per-run trajectory.parquet; None for
        a campaign run whose only trajectory is the coarse one (see ``read_run``)."""
        if not self.is_montecarlo:
            return self.path / "trajectory.parquet"
        if run_id is None:
            run_id = self.worst_run_id()
        folder = self.path / "runs" / f"run_id={int(run_id)}"
        for name in ("full.parquet", "trajectory.parquet"):
            if (folder / name).exists():
                return folder / name
        return None

    def read_run(self, run_id: int | None = None, columns=None):
        """``(DataFrame, meta)`` of one run: its full trajectory if the campaign kept one,
        else its coarse one (``trajectories/part-*.parquet``, via posttraj.io.campaign)."""
        from posttraj.io.parquet import read_meta, read_trajectory

        path = self.trajectory_path(run_id)
        if path is not None:
            if columns is None:
                return read_trajectory(path)
            import pandas as pd

            return pd.read_parquet(path, columns=list(columns)), read_meta(path)
        from posttraj.io.campaign import part_files, read_trajectory_table

        rid = self.worst_run_id() if run_id is None else int(run_id)
        table = read_trajectory_table(self.path, rid, columns)
        parts = part_files(self.path, "trajectories")
        meta = {**(read_meta(parts[0]) if parts else {}), "run_id": rid}
        return table.to_pandas(), meta

    def iter_runs(self, columns, max_runs: int | None = None):
        """``(run_id, DataFrame)`` of many runs' coarse trajectories, one campaign file in
        memory at a time (the ensemble cloud)."""
        from posttraj.io.campaign import iter_trajectories, part_files

        if not part_files(self.path, "trajectories"):  # an older per-run layout
            for rid in self.run_ids[:max_runs]:
                yield rid, self.read_run(rid, columns)[0]
            return
        for k, (rid, table) in enumerate(iter_trajectories(self.path, columns)):
            if max_runs is not None and k >= max_runs:
                return
            yield rid, table.to_pandas()

    def worst_run_id(self) -> int:
        """Run with the largest peak tension of any line among the completed runs with a
        trajectory (status ok/landed: the runs the report's statistics use; every run
        with a trajectory if none completed).  A failed run's peak (a numerical blow-up
        of 1e7 N) is no load: 'worst' opened it as the campaign's worst case."""
        if not self.is_montecarlo:
            raise ValueError("not a Monte Carlo folder")
        s = self.samples
        s = s[s["run_id"].isin(self.run_ids)]
        if "status" in s.columns:
            done = s[s["status"].isin(GOOD_STATUSES)]
            s = done if len(done) else s
        cols = [c for c in s.columns if c.endswith(".peak_tension")]
        if not cols or len(s) == 0:
            return self.run_ids[0]
        peak = s[cols].to_numpy(np.float64)
        peak = np.where(np.isfinite(peak), peak, -np.inf).max(axis=1)
        return int(s["run_id"].to_numpy()[int(np.argmax(peak))])

    def peak_tension(self, run_id: int) -> float | None:
        if not self.is_montecarlo:
            return None
        row = self.samples[self.samples["run_id"] == run_id]
        cols = [c for c in row.columns if c.endswith(".peak_tension")]
        if len(row) == 0 or not cols:
            return None
        return float(np.nanmax(row[cols].to_numpy(np.float64)))

    def describe_run(self, run_id: int | None) -> str:
        """Which run a view or export shows, in words ('' for a single-run folder):
        'run 2 (ok, peak tension 5021.3 N)'."""
        if not self.is_montecarlo or run_id is None:
            return ""
        peak = self.peak_tension(int(run_id))
        peak_txt = f", peak tension {peak:.6g} N" if peak is not None and np.isfinite(peak) else ""
        return f"run {int(run_id)} ({self.status(int(run_id)) or '?'}{peak_txt})"

    def status(self, run_id: int) -> str:
        if not self.is_montecarlo or "status" not in self.samples.columns:
            return ""
        row = self.samples[self.samples["run_id"] == run_id]
        return str(row["status"].iloc[0]) if len(row) else ""

    def resolve_run(self, run: str | int | None) -> int | None:
        """Run id from a user choice: None or WORST -> the worst run; an id -> itself.
        A folder of one run has no ids: an id given for it is an error (it was ignored)."""
        if not self.is_montecarlo:
            if run is None or run == WORST:
                return None
            raise ValueError(
                f"{self.path} holds one run, not a Monte Carlo campaign: --run {run} does "
                "not apply (leave it out)"
            )
        if run is None or run == WORST:
            return self.worst_run_id()
        rid = int(run)
        if rid not in self.run_ids:
            raise ValueError(
                f"run {rid} has no trajectory in {self.path} (have {list(self.run_ids)})"
            )
        return rid


def open_folder(outdir) -> OutputFolder:
    """Open a run or Monte Carlo output folder; raise FileNotFoundError if it is neither."""
    path = Path(outdir)
    if (path / "samples.parquet").exists():
        import pandas as pd

        from posttraj.io.campaign import trajectory_run_ids

        samples = pd.read_parquet(path / "samples.parquet")
        ids = sorted(
            set(trajectory_run_ids(path))
            | {
                int(p.parent.name.split("=", 1)[1])
                for p in (path / "runs").glob("run_id=*/full.parquet")
            }
        )
        if not ids:
            raise FileNotFoundError(f"{path}: samples.parquet but no run trajectories")
        return OutputFolder(path, "montecarlo", samples, tuple(ids))
    if (path / "trajectory.parquet").exists():
        return OutputFolder(path, "run", None, ())
    raise FileNotFoundError(f"{path}: neither trajectory.parquet nor samples.parquet found")


def load_run(folder: OutputFolder, run_id: int | None = None):
    """``(DataFrame, meta)`` of one run of the folder (the worst one by default for a campaign)."""
    if folder.is_montecarlo:
        df, meta = folder.read_run(run_id)
    else:
        from posttraj.io.parquet import read_trajectory

        df, meta = read_trajectory(folder.trajectory_path(run_id))
    if len(df) == 0:  # the scene needs a row (the viewer raised a pandas IndexError)
        which = folder.path if run_id is None else f"run {run_id} of {folder.path}"
        why = f": {meta.get('status')}, {meta.get('reason')}" if meta.get("reason") else ""
        raise ValueError(
            f"{which} has no trajectory rows (the run ended before its first row{why})"
        )
    return df, meta
