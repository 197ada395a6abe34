"""Monte Carlo campaigns: a ``Campaign`` folder, run in batches by a ``Scheduler``.

The parent samples nothing and computes nothing per run: it sends tasks of a few run
ids to an executor (``posttraj.montecarlo.scheduler``); a worker
(``posttraj.montecarlo.worker``) draws each run's inputs from the run's own random
stream, simulates it, and returns its row and its files as bytes.  The parent is the
single writer (``posttraj.io.campaign``): each run's files, then the task's rows as a
part file, all atomic; ``finish`` merges the parts into ``samples.parquet``.

Batch API (for ``run_campaign``, ``posttraj mc`` and stopping rules such as ``--until``)::

    camp = Campaign.prepare(deck, n=1000, seed=7, outdir="out")   # reads the deck only
    with camp.open() as c, Scheduler(workers=2) as s:   # lock, manifest, verify the folder
        c.run(range(0, 100), s)          # runs the ids of 0..99 that are not done
        table = c.rows()                 # every row so far, sorted by run_id
        c.run(range(100, 200), s)
        result = c.finish()              # samples.parquet, worst-K full trajectories

Run ``i``'s inputs depend only on (seed, i) (and N for Latin hypercube designs), so a
rule that looks at the rows of ids ``0..k-1`` after each block of fixed size sees the
same rows, in the same order, whatever the batch size, worker count or interruptions.

Resume
    A run is finished when it has a row *and* the files that row records are intact
    (size and sha256 recorded in the row).  Reopening the folder (the default) skips
    exactly those runs; a run whose file is missing or damaged, and the runs of a
    damaged part file, are run again.  A campaign killed with SIGKILL loses only the
    runs in flight.

Faults
    Any exception while sampling, building or simulating one run is that run's row
    (status ``exception``); physical failures keep the engine's status.  Dead workers:
    see ``posttraj.montecarlo.scheduler``.
"""

from __future__ import annotations

import hashlib
import math
import os
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, cast

from posttraj import __version__
from posttraj.deck.spec import MAX_RUNS, DeckSpec, DispersionSpec, MonteCarloSpec
from posttraj.montecarlo import dispersions as mcd
from posttraj.montecarlo.scheduler import Scheduler

if TYPE_CHECKING:
    from posttraj.io.campaign import CampaignLock
from posttraj.montecarlo.worker import (  # noqa: F401  (re-exported)
    OutputPolicy,
    Plan,
    run_batch,
    run_one,
    status_name,
    summary_row,
    warm,
)

MANIFEST_FORMAT = 2
MAX_SEED = 2**63 - 1  # samples.parquet's seed column is int64
LEADING = ["run_id", "seed", "status", "reason"]

SI_UNITS = {
    "time": "s",
    "length": "m",
    "speed": "m/s",
    "mass": "kg",
    "area": "m^2",
    "angle": "rad",
    "rate": "rad/s",
    "inertia": "kg m^2",
    "stiffness": "N/m",
    "damping": "N s/m",
    "density": "kg/m^3",
    "force": "N",
    "pressure": "Pa",
    "temperature": "K",
    "gm": "m^3/s^2",
}


class CampaignError(ValueError):
    """The campaign cannot start (a folder of another campaign, a bad N, a lock, ...)."""


@dataclass
class CampaignResult:
    outdir: Path
    n: int
    seed: int
    counts: dict[str, int]
    ran: int  # runs executed by this call (not skipped by resume)
    skipped: int
    retried: list[int] = field(default_factory=list)
    warmup_s: float = 0.0
    wall_s: float = 0.0
    pools_started: int = 0
    repaired: dict[int, str] = field(default_factory=dict)  # run id -> why it was rerun

    @property
    def n_ok(self) -> int:
        return self.counts.get("ok", 0)


# ----------------------------------------------------------------------------- records
def dispersion_record(d: DispersionSpec) -> dict:
    rec = asdict(d)
    rec.pop("loc", None)
    rec["choices"] = list(d.choices)
    rec["weights"] = list(d.weights)
    return rec


def dispersion_from_record(rec: dict) -> DispersionSpec:
    rec = dict(rec)
    rec["choices"] = tuple(rec.get("choices", ()))
    rec["weights"] = tuple(rec.get("weights", ()))
    return DispersionSpec(**rec)


def column_units(plan: Plan) -> dict:
    from posttraj.model.paths import path_dimension

    units: dict = {
        "run_id": {
            "description": "run index i; inputs drawn from SeedSequence(seed, spawn_key=(i,))"
        },
        "seed": {"description": "campaign root seed"},
        "t_final": {"unit": "s"},
    }
    for d in plan.dispersions:
        dim = path_dimension(plan.base, d.target)
        units[f"input.{d.target}"] = {
            "unit": SI_UNITS.get(dim, "") if dim else "",
            "description": f"{d.distribution}, read back from the built run",
        }
    for ln in plan.base.system.lines:
        for k in ("peak_tension", "final_tension"):
            units[f"{ln.name}.{k}"] = {"unit": "N"}
        units[f"{ln.name}.peak_tension_time"] = {"unit": "s"}
    for k, unit in (
        ("time", "s"),
        ("vertical_speed", "m/s"),
        ("horizontal_speed", "m/s"),
        ("tilt_deg", "deg"),
        ("latitude_deg", "deg"),
        ("longitude_deg", "deg"),
        ("altitude", "m"),
        ("drift_east", "m"),
        ("drift_north", "m"),
        ("drift", "m"),
    ):
        units[f"touchdown.{k}"] = {"unit": unit}
    for b in plan.base.system.bodies:
        units[f"{b.name}.final_altitude"] = {"unit": "m"}
        units[f"{b.name}.final_speed"] = {"unit": "m/s"}
        for k in ("final_latitude_deg", "final_longitude_deg", "max_swing_deg"):
            units[f"{b.name}.{k}"] = {"unit": "deg"}
        units[f"{b.name}.peak_acceleration"] = {"unit": "m/s^2"}
        units[f"{b.name}.peak_g_load"] = {"unit": "1", "description": "g0 = 9.80665 m/s^2"}
        units[f"{b.name}.peak_dynamic_pressure"] = {"unit": "Pa"}
        for k in ("peak_acceleration_time", "peak_dynamic_pressure_time"):
            units[f"{b.name}.{k}"] = {"unit": "s"}
        if b.dof == 6:
            units[f"{b.name}.max_alpha_total_deg"] = {"unit": "deg"}
            units[f"{b.name}.max_alpha_total_time"] = {"unit": "s"}
    return units


def load_campaign_deck(deck, overrides: Sequence[str] = ()) -> DeckSpec:
    if isinstance(deck, DeckSpec):
        if overrides:
            from posttraj.deck.load import loads_deck

            return loads_deck(deck.text, source=deck.source, overrides=overrides)
        return deck
    from posttraj.deck.load import load_deck

    return load_deck(deck, overrides=overrides)


def default_batch_size(n_todo: int, workers: int) -> int:
    """About 10 tasks per worker, 1 to 25 runs each (dask costs ~2 ms per task)."""
    return max(1, min(25, math.ceil(n_todo / max(1, workers * 10))))


def batches(ids: Sequence[int], size: int) -> list[list[int]]:
    ids = list(ids)
    return [ids[k : k + size] for k in range(0, len(ids), max(1, int(size)))]


def guided_batches(ids: Sequence[int], size: int, workers: int) -> list[list[int]]:
    """Batches of ``size`` ids while plenty remain, then shrinking to ~1/(4 workers) of
    what remains (down to 1), so the last tasks end close together: with equal batches a
    worker idled for up to one whole task at the end (1.5 s of a 30 s 1000-run campaign).
    The batching changes only which trajectory part holds a run, never a row's bytes."""
    ids = list(ids)
    size, share = max(1, int(size)), 4 * max(1, int(workers))
    out, k = [], 0
    while k < len(ids):
        n = max(1, min(size, math.ceil((len(ids) - k) / share)))
        out.append(ids[k : k + n])
        k += n
    return out


# ----------------------------------------------------------------------------- the campaign
class Campaign:
    """One campaign folder: its plan, its manifest, its rows.

    ``Campaign.prepare`` reads the deck and decides everything (no files touched);
    ``open`` takes the folder's lock, checks it holds this campaign (or nothing),
    writes the manifest and the base deck, and verifies the runs already there;
    ``run(ids, scheduler)`` runs the ids that are not done; ``finish`` merges.
    """

    def __init__(self, spec: DeckSpec, plan: Plan, outdir: Path, manifest: dict, base_text: str):
        self.spec = spec
        self.plan = plan
        self.outdir = outdir
        self.manifest = manifest
        self.base_text = base_text
        self.lock: CampaignLock | None = None
        self.done: set[int] = set()
        self.repaired: dict[int, str] = {}
        self.damaged_files: list[str] = []
        self.counts: Counter = Counter()
        self.ran = 0
        self.skipped = 0
        self.warmup_s = 0.0
        self.call = 0
        self._t0 = time.perf_counter()
        self._schedulers: list[Scheduler] = []
        self._nominal: tuple | None = None  # (trajectory, summary, exception), simulated once

    # ---------------------------------------------------------------- preparing
    @classmethod
    def prepare(
        cls,
        deck,
        n: int | None = None,
        seed: int | None = None,
        outdir=None,
        *,
        overrides: Sequence[str] = (),
        outputs: OutputPolicy | None = None,
    ) -> Campaign:
        from posttraj.deck.writer import runspec_to_deck

        spec = load_campaign_deck(deck, overrides)
        mc = spec.montecarlo or MonteCarloSpec()
        n = int(n if n is not None else mc.n)
        if not 1 <= n <= MAX_RUNS:
            raise CampaignError(
                f"n must be within 1..{MAX_RUNS:,}, not {n:,}: a campaign lists every run id "
                "in memory (and 1e7 runs of paper case 3 write ~1.4 TB of trajectories)"
            )
        if seed is None:
            seed = mc.seed if mc.seed is not None else spec.seed
        if seed is None:
            import numpy as np

            seed = int(cast(int, np.random.SeedSequence().entropy) % 2**63)
        seed = int(seed)
        if not 0 <= seed <= MAX_SEED:  # SeedSequence needs >= 0; the seed column is int64
            raise CampaignError(f"seed must be a whole number in 0..{MAX_SEED}, not {seed}")
        if outdir is None:
            stem = (
                Path(spec.source).stem
                if spec.source and not spec.source.startswith("<")
                else "campaign"
            )
            outdir = Path("outputs") / f"{stem}-mc"
        outputs = outputs or OutputPolicy()
        disp = tuple(spec.dispersions)
        base_text = runspec_to_deck(
            spec.run,
            disp,
            None,  # n and seed live in manifest.json
            header=f"base run of a posttraj Monte Carlo campaign (deck {spec.source}, "
            f"sha256 {spec.sha256})",
        )
        plan = Plan(spec.run, disp, n, seed, spec.sha256, outputs)
        manifest = {
            "format": MANIFEST_FORMAT,
            "kind": "posttraj-montecarlo",
            "posttraj_version": __version__,
            "deck": spec.source,
            "deck_sha256": spec.sha256,
            "base_deck_sha256": hashlib.sha256(base_text.encode()).hexdigest(),
            "overrides": list(overrides),
            "n": n,
            "seed": seed,
            "sampling": "lhs" if any(d.lhs for d in disp) else "random",
            "seed_scheme": "run i: numpy.random.default_rng(SeedSequence(seed, spawn_key=(i,)))",
            "lhs_spawn_key": list(mcd.LHS_SPAWN_KEY),
            "dispersions": [dispersion_record(d) for d in disp],
            "outputs": outputs.describe(),
            "state": "running",
            "calls": 0,
        }
        return cls(spec, plan, Path(outdir), manifest, base_text)

    @property
    def n(self) -> int:
        return self.plan.n

    @property
    def seed(self) -> int:
        return self.plan.seed

    # ---------------------------------------------------------------- opening
    def open(self, resume: bool = True, command: str = "") -> Campaign:
        """Lock the folder and bring it to a known state (see the class docstring)."""
        from posttraj.io import campaign as fio

        outdir = self.outdir
        try:
            old = fio.read_manifest(outdir)
        except fio.CampaignFileError:
            old = None  # a damaged manifest: the part files still say what was done
            if not resume:
                raise CampaignError(f"{outdir}/manifest.json is damaged") from None
        if old is None and outdir.exists() and any(outdir.iterdir()):
            if not resume or not (outdir / "samples").is_dir():
                raise CampaignError(f"{outdir} is not empty and holds no campaign")
        self.lock = fio.CampaignLock(outdir, command)
        try:
            self.lock.acquire()
        except fio.CampaignLocked as exc:
            self.lock = None
            raise CampaignError(str(exc)) from None
        try:
            if old is not None:
                self._check_manifest(old, resume)
                self.manifest["calls"] = int(old.get("calls", 0))
            fio.remove_stray_temps(outdir)
            # before anything is written: a refusal here (rows beyond N) must leave the
            # folder's manifest as it was (it was rewritten with the refused N, 'running')
            self._load_done()
            self.call = self.manifest["calls"] = self.manifest["calls"] + 1
            fio.write_text(outdir / "base.deck", self.base_text)
            if self.spec.text:
                fio.write_text(outdir / "deck.deck", self.spec.text)
            self.manifest["state"] = "running"
            fio.write_manifest(outdir, self.manifest)
        except BaseException:
            self.close()
            raise
        return self

    def _check_manifest(self, old: dict, resume: bool) -> None:
        new, outdir = self.manifest, self.outdir
        if old.get("kind") != "posttraj-montecarlo":
            raise CampaignError(f"{outdir}/manifest.json is not a Monte Carlo manifest")
        if not resume:
            raise CampaignError(
                f"{outdir} already holds a campaign; resume it (the default) or choose another folder"
            )
        for key in ("base_deck_sha256", "seed", "dispersions", "sampling"):
            if old.get(key) != new.get(key):
                raise CampaignError(
                    f"{outdir} holds a different campaign ({key} differs: "
                    f"{old.get(key)!r} there, {new.get(key)!r} now); choose another folder"
                )
        if old.get("n") != new.get("n") and new["sampling"] == "lhs":
            raise CampaignError(
                f"{outdir}: a Latin hypercube design depends on N ({old.get('n')} there, "
                f"{new.get('n')} now); choose another folder"
            )
        o_old, o_new = old.get("outputs") or {}, new["outputs"]
        for key in ("coarse", "coarse_dt"):
            if key in o_old and o_old[key] != o_new[key]:
                raise CampaignError(
                    f"{outdir} was run with {key} = {o_old[key]!r} (now {o_new[key]!r}); "
                    "its trajectory files would be mixed; choose another folder"
                )

    def _load_done(self) -> None:
        """Runs whose task files are intact are done; the rest will be (re)run.

        Each samples part is one task: it is kept only if it reads, and its trajectories
        part and full files match the row counts and sha256 its rows record; otherwise
        both parts are set aside (``damaged-...``, kept for inspection) and the task's
        runs run again.  ``samples.parquet`` only supplies rows no part holds (older
        folders); it is rebuilt from the parts at the end.
        """
        from posttraj.io import campaign as fio

        self.done, self.counts = set(), Counter()

        def set_aside(part: Path, why: str, ids) -> None:
            for kind in ("samples", "trajectories"):
                p = self.outdir / kind / part.name
                if p.exists():
                    os.replace(p, p.with_name(f"damaged-{p.name}"))
            self.damaged_files.append(f"{part.name}: {why}")
            for rid in ids:
                self.repaired[int(rid)] = why

        rows: dict[int, str] = {}  # run id -> status (not the rows: flat memory)
        for part in fio.part_files(self.outdir):
            try:
                batch = fio.read_part(part).to_pylist()
            except fio.CampaignFileError as exc:
                set_aside(part, str(exc), [])
                continue
            problems = fio.verify_batch(self.outdir, part, batch)
            if problems:
                set_aside(part, "; ".join(problems), [r["run_id"] for r in batch])
                continue
            for r in batch:
                rows[int(r["run_id"])] = r["status"]
        merged = self.outdir / "samples.parquet"
        if merged.exists():
            try:
                old = fio.read_part(merged)  # every column reads, or the file is damaged
            except fio.CampaignFileError as exc:
                os.replace(merged, merged.with_name("damaged-samples.parquet"))
                self.damaged_files.append(f"samples.parquet: {exc}")
                old = None
            cols = (
                [[], [], []]
                if old is None
                else [
                    old[c].to_pylist() if c in old.column_names else [None] * old.num_rows
                    for c in ("run_id", "status", "trajectory.sha256")
                ]
            )
            del old
            for rid, st, s in zip(*cols, strict=True):
                # an older folder's rows (per-run files are not checked)
                if int(rid) not in rows and not s:
                    rows[int(rid)] = st
        for rid in rows:
            self.repaired.pop(rid, None)
        extra = [i for i in rows if i >= self.n]
        if extra:
            raise CampaignError(
                f"{self.outdir} has rows for run ids up to {max(extra)}, more than n = {self.n}"
            )
        for rid, st in rows.items():
            self.done.add(rid)
            self.counts[st] += 1

    def extend(self, n: int) -> None:
        """Raise N (random sampling only: a Latin hypercube design depends on N)."""
        from posttraj.io import campaign as fio

        n = int(n)
        if n == self.n:
            return
        if n < self.n and any(i >= n for i in self.done):
            raise CampaignError(f"cannot shrink to n = {n}: runs beyond it are done")
        if self.manifest["sampling"] == "lhs":
            raise CampaignError("a Latin hypercube design depends on N: it cannot be extended")
        from dataclasses import replace

        self.plan = replace(self.plan, n=n)
        self.manifest["n"] = n
        fio.write_manifest(self.outdir, self.manifest)

    # ---------------------------------------------------------------- running
    def todo(self, ids: Iterable[int] | None = None) -> list[int]:
        ids = range(self.n) if ids is None else ids
        return [int(i) for i in ids if int(i) not in self.done]

    def rows(self):
        """Every row so far (pyarrow Table sorted by run_id, the newest record per id)."""
        from posttraj.io import campaign as fio

        return fio.read_rows(self.outdir)

    def record(self, batch: dict) -> None:
        """Write one finished task: its runs' full files and its trajectories part, then
        its samples part (the commit: a task without it is not done)."""
        from posttraj.io import campaign as fio

        runs = batch["runs"]
        if not runs:
            return
        first = int(batch["first_id"])
        for res in runs:
            for name, data in res["files"].items():
                fio.write_run_file(self.outdir, res["run_id"], name, data)
        if batch.get("trajectories") is not None:
            fio.write_trajectory_part(self.outdir, self.call, first, batch["trajectories"])
        rows = [{**res["row"], **res["timing"]} for res in runs]
        fio.write_part(self.outdir, self.call, first, rows)
        for r in rows:
            self.done.add(int(r["run_id"]))
            self.counts[r["status"]] += 1
        self.ran += len(rows)

    def run(
        self,
        ids: Iterable[int] | None,
        scheduler: Scheduler,
        *,
        batch_size: int | None = None,
        progress: Callable[[int, int, dict], None] | None = None,
    ) -> list[int]:
        """Run the ids (default all) that are not done, in batches; returns the ids run.

        Returns when every one of them has a row.  ``progress(done, n, counts)`` after
        every finished task.
        """
        ids = list(range(self.n) if ids is None else ids)
        bad = [i for i in ids if not 0 <= i < self.n]
        if bad:
            raise CampaignError(f"run ids {bad[:5]} are outside 0..{self.n - 1}")
        todo = self.todo(ids)
        self.skipped += len(ids) - len(todo)
        if scheduler not in self._schedulers:
            self._schedulers.append(scheduler)
        if progress:
            progress(len(self.done), self.n, dict(self.counts))
        if not todo:
            return []

        def on_results(batch):
            self.record(batch)
            if progress:
                progress(len(self.done), self.n, dict(self.counts))

        if batch_size:
            plan_batches = batches(todo, int(batch_size))
        else:
            bs = default_batch_size(len(todo), scheduler.workers)
            plan_batches = guided_batches(todo, bs, scheduler.workers)
        scheduler.run(self.plan, plan_batches, on_results)
        return todo

    def _simulate_nominal(self) -> tuple:
        """The undispersed run's ``(trajectory, summary, None)``, or ``(None, None,
        exception)`` if it failed; simulated once (it also warms the compile cache)."""
        from posttraj.executive.run import simulate
        from posttraj.io.results import summarize

        if self._nominal is None:
            t0 = time.perf_counter()
            try:
                traj = simulate(self.spec.run)
                self._nominal = (traj, summarize(traj), None)
            except Exception as exc:  # noqa: BLE001 - the nominal run is only for the report
                self._nominal = (None, None, exc)
            self.warmup_s += time.perf_counter() - t0
        return self._nominal

    def check_metric_names(self, rule=None) -> None:
        """Refuse a ``worst:K:METRIC``, or a stopping rule (``stats.UntilRule``) whose
        metric no run's row will hold, before the folder is touched (a misspelt metric was
        refused after the lock, manifest and nominal run were written).  The names are the
        nominal run's: it is simulated here, and written by :meth:`run_nominal`.
        Raises ``CampaignError``."""
        _, summary, _ = self._simulate_nominal()
        if summary is None:
            return  # the nominal run failed: the names are checked against the runs' rows
        self.check_worst_metric(summary)
        if rule is not None:
            from posttraj.montecarlo.until import check_metric_name

            try:
                check_metric_name(rule, list(summary_row(summary)))
            except ValueError as exc:
                raise CampaignError(str(exc)) from None

    def run_nominal(self) -> float:
        """Write the undispersed run, simulated in the parent (report overlay; warms the
        cache), into ``nominal/``: its trajectory and summary, or ``error.txt``."""
        from posttraj.io import campaign as fio
        from posttraj.io.results import write_summary, write_trajectory

        traj, summary, exc = self._simulate_nominal()
        t0 = time.perf_counter()
        nom = self.outdir / "nominal"
        try:
            if exc is not None:
                raise exc
            write_trajectory(
                nom / "trajectory.parquet", traj, self.spec.sha256, None, {"nominal": True}
            )
            write_summary(nom / "summary.json", summary)
        except Exception as err:  # noqa: BLE001 - the nominal run is only for the report
            fio.write_text(nom / "error.txt", f"{type(err).__name__}: {err}\n")
            summary = None
        self.warmup_s += time.perf_counter() - t0
        if summary is not None:
            self.check_worst_metric(summary)
        return self.warmup_s

    def check_worst_metric(self, summary: dict) -> None:
        """Refuse a ``worst:K:METRIC`` that no run's row will hold, before the runs (it was
        found only after the whole campaign).  The row's columns are the nominal run's
        summary metrics (the same for every run of the model) plus the inputs; the
        ``event_time.*`` columns depend on the events each run has, so they pass."""
        import difflib

        metric = self.plan.outputs.worst_metric
        if self.plan.outputs.full != "worst" or not metric or metric.startswith("event_time."):
            return
        names = [*summary_row(summary), *(f"input.{d.target}" for d in self.plan.dispersions)]
        names.append("trajectory.rows")
        if metric in names:
            return
        close = difflib.get_close_matches(metric, names, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise CampaignError(
            f"--trajectories worst:{self.plan.outputs.worst_k}:{metric}: the runs' rows have no "
            f"column {metric!r}{hint} (numeric samples.parquet columns: {', '.join(names[:6])}, ...)"
        )

    # ---------------------------------------------------------------- ending
    @staticmethod
    def worst_ids(table, k: int, metric: str = "") -> list[int]:
        """The ``k`` run ids with the largest ``metric`` (default: the largest peak tension
        of any line); ties broken by the lower id.  Completed runs (status ok/landed, the
        runs the report's statistics use) come first, failed ones only after every
        completed run: a numerically unstable run's 1e7 N blow-up is no load, and it
        took the full trajectory of the worst real case."""
        import numpy as np

        if table is None or k <= 0:
            return []
        if metric:
            if metric not in table.column_names:
                raise CampaignError(f"--trajectories worst: no samples column {metric!r}")
            cols = [metric]
        else:
            cols = [c for c in table.column_names if c.endswith(".peak_tension")]
        if not cols:
            return []
        vals = np.column_stack(
            [np.asarray(table[c].to_numpy(zero_copy_only=False), dtype=float) for c in cols]
        )
        score = np.where(np.isfinite(vals), vals, -np.inf).max(axis=1)
        ids = table["run_id"].to_numpy()
        if "status" in table.column_names:
            from posttraj.montecarlo.analysis import GOOD_STATUSES

            failed = np.array([s not in GOOD_STATUSES for s in table["status"].to_pylist()])
        else:
            failed = np.zeros(len(ids), dtype=bool)
        order = np.lexsort((ids, -score, failed))
        return [int(ids[j]) for j in order[:k] if np.isfinite(score[j])]

    def ids_beyond(self) -> list[int]:
        """The ``--trajectories ids:`` ids this campaign has no run of (>= N): no full
        trajectory is kept for them (an extended campaign, -n above them, keeps them)."""
        pol = self.plan.outputs
        return sorted(i for i in pol.full_ids if i >= self.n) if pol.full == "ids" else []

    def _missing_full_ids(self, index) -> list[int]:
        """Runs the policy (``all`` or ``ids``) keeps a full trajectory of whose rows record
        none: runs done by an earlier call with another ``--trajectories`` (a resume does
        not rerun a finished run for it)."""
        import numpy as np

        pol = self.plan.outputs
        if pol.full not in ("all", "ids"):
            return []
        table = index.table(["run_id", "status", "full.sha256"])
        ids = table["run_id"].to_numpy()
        status = table["status"].to_pylist()
        has = (
            table["full.sha256"].is_valid().to_numpy(zero_copy_only=False)
            if "full.sha256" in table.column_names
            else np.zeros(len(ids), dtype=bool)
        )
        return [
            int(i)
            for i, st, h in zip(ids, status, has, strict=True)
            if not h and st not in ("exception", "worker_died") and pol.full_during_run(int(i))
        ]

    def _write_worst(self, index) -> list[int]:
        """Full-resolution files for the worst K runs (and for the runs ``all``/``ids``
        keeps whose rows have none), by replaying them (bit for bit); recorded in the
        manifest's ``full_files``."""
        from posttraj.io import campaign as fio

        pol = self.plan.outputs
        if pol.full == "worst":
            names = index.schema.names
            metrics = (
                [pol.worst_metric]
                if pol.worst_metric
                else [c for c in names if c.endswith(".peak_tension")]
            )
            table = index.table(["run_id", "status", *metrics])  # a few columns, not the rows
            ids = self.worst_ids(table, pol.worst_k, pol.worst_metric)
        else:
            ids = self._missing_full_ids(index)
            if not ids:
                return []
        records = dict(self.manifest.get("full_files", {}))
        for rid in ids:
            key = str(rid)
            rec = records.get(key)
            path = fio.full_path(self.outdir, rid)
            if rec and path.exists():
                data = path.read_bytes()
                if hashlib.sha256(data).hexdigest() == rec["sha256"]:
                    continue
            res = run_one(self.plan, rid, full=True)
            data = res["files"].get("full.parquet")
            if data is None:
                continue
            fio.write_run_file(self.outdir, rid, "full.parquet", data)
            records[key] = {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}
        self.manifest["full_files"] = records
        return ids

    def finish(self) -> CampaignResult:
        """Merge the rows into ``samples.parquet``; the manifest says complete."""
        from posttraj.io import campaign as fio

        missing = self.todo()
        if missing:
            raise CampaignError(f"{len(missing)} runs are not done (first {missing[0]})")
        leading = LEADING + [f"input.{d.target}" for d in self.plan.dispersions]
        index = fio.RowIndex(self.outdir)  # where each row is; the merge streams them
        units = {
            **column_units(self.plan),
            **{c: {"unit": "s"} for c in index.schema.names if c.startswith("event_time.")},
        }
        meta = {
            "posttraj_version": __version__,
            "deck_sha256": self.spec.sha256,
            "seed": self.seed,
            "n": self.n,
        }
        self._write_worst(index)
        counts = fio.status_counts(index.table(["status"]))
        n_rows = fio.consolidate(self.outdir, leading, units, meta, index)  # index used up
        if n_rows != self.n:  # a bug, never expected
            raise RuntimeError(f"campaign ended with {n_rows} rows, not {self.n}")
        wall = time.perf_counter() - self._t0
        retried = sorted({i for s in self._schedulers for i in s.retried})
        self.manifest.update(
            state="complete",
            counts=dict(sorted(counts.items())),
            rows=n_rows,
            last_call={
                "ran": self.ran,
                "skipped": self.skipped,
                "retried": retried,
                "repaired": {str(k): v for k, v in sorted(self.repaired.items())},
                "damaged_files": list(self.damaged_files),
                "wall_s": round(wall, 3),
                "warmup_s": round(self.warmup_s, 3),
                "executor": ", ".join(s.description for s in self._schedulers),
                "workers": max((s.workers for s in self._schedulers), default=0),
            },
        )
        fio.write_manifest(self.outdir, self.manifest)
        return CampaignResult(
            self.outdir,
            self.n,
            self.seed,
            dict(counts),
            self.ran,
            self.skipped,
            retried,
            self.warmup_s,
            wall,
            sum(s.pools_started for s in self._schedulers),
            dict(self.repaired),
        )

    def mark_interrupted(self) -> int:
        """The manifest says interrupted; returns the number of runs safely done."""
        from posttraj.io import campaign as fio

        self.manifest.update(
            state="interrupted",
            counts=dict(sorted(self.counts.items())),
            rows=len(self.done),
        )
        fio.write_manifest(self.outdir, self.manifest)
        return len(self.done)

    def close(self) -> None:
        if self.lock is not None:
            self.lock.release()
            self.lock = None

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        try:
            if isinstance(exc, KeyboardInterrupt) and self.lock is not None:
                self.mark_interrupted()
        finally:
            self.close()
        return False


def run_campaign(
    deck,
    n: int | None = None,
    seed: int | None = None,
    outdir=None,
    *,
    executor=None,
    workers: int | None = None,
    batch_size: int | None = None,
    write_trajectories: bool = True,
    outputs: OutputPolicy | None = None,
    resume: bool = True,
    progress: Callable[[int, int, dict], None] | None = None,
    overrides: Sequence[str] = (),
    nominal: bool = True,
    max_inflight: int | None = None,
    runner=None,
    command: str = "",
) -> CampaignResult:
    """Run (or finish) a Monte Carlo campaign into ``outdir``.

    Parameters
    ----------
    deck : path or DeckSpec
        The deck; ``overrides`` (``'path=value'``) apply before anything else.
    n, seed : int, optional
        Number of runs and root seed (default: the deck's ``$montecarlo``; a seed is
        drawn from OS entropy, and recorded, if the deck gives none).
    outdir : path, optional
        Default ``outputs/<deck stem>-mc``.
    executor : concurrent.futures.Executor, optional
        Default: a spawn ``ProcessPoolExecutor`` of ``workers`` processes (default: the
        cores).  For a cluster pass ``dask.distributed.Client(addr).get_executor(pure=False)``
        (and ``workers`` = its thread count, for the number of tasks kept in flight).
    outputs : OutputPolicy, optional
        What each run stores (default: coarse trajectories, no full ones);
        ``write_trajectories=False`` stores none.
    progress : callable, optional
        ``progress(done, n, counts)`` after every finished task (counts: status -> runs).
    nominal : bool
        Simulate the undispersed run in the parent first (warms the compile cache
        before workers start; written to ``nominal/`` for the report overlay).
    runner : callable, optional
        The task run by the workers (default ``worker.run_batch``; tests inject theirs).
    """
    if outputs is None:
        outputs = OutputPolicy() if write_trajectories else OutputPolicy(coarse=False)
    camp = Campaign.prepare(deck, n, seed, outdir, overrides=overrides, outputs=outputs)
    if nominal and outputs.worst_metric:
        camp.check_metric_names()  # before the folder is touched
    with (
        camp.open(resume=resume, command=command),
        Scheduler(runner, executor, workers, max_inflight) as sched,
    ):
        todo = bool(camp.todo())
        if todo:
            sched.prestart(camp.plan)  # the workers load the engine during the nominal run
        if nominal and (todo or not (camp.outdir / "nominal" / "trajectory.parquet").exists()):
            camp.run_nominal()
        camp.run(None, sched, batch_size=batch_size, progress=progress)
        sched.close()  # the workers exit before the merge
        return camp.finish()
