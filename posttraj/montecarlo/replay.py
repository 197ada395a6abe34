"""Replay one run of a campaign alone and compare it with what the campaign stored.

``replay(outdir, i)`` rebuilds the campaign's Plan from ``base.deck`` and
``manifest.json``, reruns run ``i`` (same draws, same RunSpec, same engine) and returns
its row, trajectory and RunSpec.  ``compare(outdir, i, row, traj)`` lists every
difference from the stored row and files, and says plainly when a stored file is
missing or damaged (a damaged file is never reported as "identical").
"""

from __future__ import annotations

import hashlib
import struct
from dataclasses import dataclass, field
from pathlib import Path

from posttraj.executive.result import Trajectory
from posttraj.model.spec import RunSpec
from posttraj.montecarlo.campaign import CampaignError, dispersion_from_record
from posttraj.montecarlo.worker import OutputPolicy, Plan, coarse_columns, run_one


def load_plan(outdir) -> Plan:
    """The campaign's Plan, rebuilt from ``base.deck`` and ``manifest.json``."""
    from posttraj.deck.load import loads_deck
    from posttraj.io.campaign import CampaignFileError, read_manifest

    outdir = Path(outdir)
    try:
        manifest = read_manifest(outdir)
    except CampaignFileError as exc:
        raise CampaignError(str(exc)) from None
    if manifest is None or manifest.get("kind") != "posttraj-montecarlo":
        raise CampaignError(f"{outdir}: no Monte Carlo manifest.json")
    try:
        text = (outdir / "base.deck").read_text()
    except OSError as exc:
        raise CampaignError(f"{outdir}/base.deck: {exc.strerror or exc}") from None
    if hashlib.sha256(text.encode()).hexdigest() != manifest["base_deck_sha256"]:
        raise CampaignError(f"{outdir}/base.deck does not match manifest.json (edited?)")
    base = loads_deck(text, source=str(outdir / "base.deck")).run
    disp = tuple(dispersion_from_record(r) for r in manifest["dispersions"])
    if "outputs" in manifest:
        outputs = OutputPolicy.from_record(manifest["outputs"])
    else:  # format 1: full trajectories in trajectory.parquet, or none
        outputs = OutputPolicy(coarse=bool(manifest.get("write_trajectories", True)), coarse_dt=0.0)
    return Plan(
        base, disp, int(manifest["n"]), int(manifest["seed"]), manifest["deck_sha256"], outputs
    )


def replay(outdir, run_id: int) -> tuple[dict, Trajectory | None, RunSpec]:
    """Rerun ``run_id`` of a campaign alone: ``(row, trajectory or None, RunSpec)``."""
    plan = load_plan(outdir)
    if not 0 <= run_id < plan.n:
        raise CampaignError(f"run id {run_id} is outside the campaign's 0..{plan.n - 1}")
    res = run_one(plan, run_id, keep=True)
    row = {**res["row"]}
    return row, res["traj"], res["run"]


def row_differences(row: dict, stored: dict) -> list[str]:
    """Columns where a replayed row differs from the stored one (None = absent; exact bits)."""
    diffs = []
    for k in sorted(set(row) | set(stored)):
        a, b = row.get(k), stored.get(k)
        if (
            isinstance(a, int)
            and isinstance(b, float)
            or isinstance(a, float)
            and isinstance(b, int)
        ):
            a, b = float(a), float(b)
        if isinstance(a, float) and isinstance(b, float):
            if struct.pack("<d", a) != struct.pack("<d", b) and not (a != a and b != b):
                diffs.append(f"{k}: {a!r} now, {b!r} in the campaign")
        elif a != b:
            diffs.append(f"{k}: {a!r} now, {b!r} in the campaign")
    return diffs


def table_differences(columns: dict, table) -> list[str]:
    """Columns of ``columns`` (name -> array) that differ (bitwise) from a pyarrow table."""
    import numpy as np

    diffs = []
    if set(table.column_names) != set(columns):
        diffs.append(f"columns differ: {sorted(set(table.column_names) ^ set(columns))}")
    for name, values in columns.items():
        if name not in table.column_names:
            continue
        a = np.asarray(values)
        b = table[name].to_numpy(zero_copy_only=False)
        if a.dtype.kind in "fc":
            b = np.asarray(b, dtype=a.dtype)
            same = a.shape == b.shape and np.array_equal(
                a.view(f"u{a.dtype.itemsize}"), b.view(f"u{a.dtype.itemsize}")
            )
        else:
            same = a.shape == b.shape and np.array_equal(
                a.astype(str) if a.dtype.kind == "U" else a,
                b.astype(str) if a.dtype.kind == "U" else b,
            )
        if not same:
            diffs.append(name)
    return diffs


def trajectory_differences(traj, stored, coarse_dt: float | None = None) -> list[str]:
    """Columns of ``traj`` that differ (bitwise) from ``stored``: a trajectory file's path
    or a pyarrow Table (``coarse_dt``: compare the coarse selection, as stored)."""
    import pyarrow.parquet as pq

    cols = traj.columns if coarse_dt is None else coarse_columns(traj.columns, coarse_dt)
    table = pq.read_table(stored) if isinstance(stored, str | Path) else stored
    return table_differences(cols, table)


@dataclass
class Comparison:
    """What ``compare`` found: differences, problems with stored files, what matched."""

    differences: list[str] = field(default_factory=list)
    file_problems: list[str] = field(default_factory=list)
    matched: list[str] = field(default_factory=list)
    has_row: bool = True

    @property
    def identical(self) -> bool:
        return self.has_row and not self.differences and not self.file_problems


def compare(outdir, run_id: int, row: dict, traj, plan: Plan | None = None) -> Comparison:
    """Compare a replayed run with the campaign's stored row and files."""
    from posttraj.io import campaign as fio

    outdir = Path(outdir)
    plan = plan or load_plan(outdir)
    out = Comparison()
    try:
        stored = fio.campaign_row(outdir, run_id)
    except fio.CampaignFileError as exc:
        out.file_problems.append(str(exc))
        stored = None
    if stored is None:
        out.has_row = False
        return out
    mine = {k: v for k, v in row.items() if not k.startswith("full.") or k in stored}
    out.differences += row_differences(mine, stored)
    out.matched.append("row")
    out.file_problems += fio.verify_run_files(outdir, stored)
    checks: list[tuple[str, float | None, str]] = []
    if stored.get("trajectory.sha256") or (
        plan.outputs.coarse and stored.get("status") != "exception"
    ):
        checks.append(("coarse", plan.outputs.coarse_dt, "trajectory"))
    if stored.get("full.sha256") or fio.full_path(outdir, run_id).exists():
        checks.append(("full.parquet", None, "full trajectory"))
    for name, dt, label in checks:
        if traj is None:
            out.differences.append(f"{label}: the campaign has one, the replay produced none")
            continue
        try:
            if name == "coarse":
                table = fio.read_trajectory_table(outdir, run_id)
            else:
                table = fio.read_run_file(outdir, run_id, name)
        except fio.CampaignFileError as exc:
            out.file_problems.append(str(exc))
            continue
        if name == "coarse" and stored.get("trajectory.sha256"):
            if fio.table_sha256(table) != stored["trajectory.sha256"]:
                out.file_problems.append(
                    f"the stored coarse trajectory of run {run_id} does not match its record"
                )
        cols = traj.columns if dt is None else coarse_columns(traj.columns, dt)
        diffs = table_differences(cols, table)
        out.differences += [f"{label} column {c}" for c in diffs]
        if not diffs:
            out.matched.append(label)
    return out
