"""Stopping rule for a campaign: run blocks of runs until a percentile is known well enough.

``posttraj mc DECK -n N_MAX --until 'single_riser.peak_tension:p99.865:1%'`` runs ids
``0..step-1``, then checks the rule on their rows, then runs ``step..2*step-1`` and checks
again, and so on, stopping at the first check that is met or at ``N_MAX``.

Reproducible
    Run ``i``'s inputs depend only on (seed, i) (random sampling), each check reads the
    rows of ids ``0..n-1`` only, in run-id order, and the bootstrap's stream depends only
    on (seed, n) (``stats.boot_rng``).  So the checks, the stopping N and the rows are the
    same whatever the worker count, the batch size, the executor (local pool or Dask) or
    an interruption and resume: ``samples.parquet`` has the same bytes.

Met
    The percentile-bootstrap 95 % interval of the percentile has a half-width below the
    tolerance, *and* at least ``stats.MIN_TAIL_RUNS`` runs are expected beyond the
    percentile (with fewer, that interval is too narrow: see ``stats``).  For p99.865
    that means at least 7408 completed runs.  Only completed runs (status ``ok``/
    ``landed``) count.

A Latin hypercube design depends on N: a campaign with LHS dispersions cannot use a
stopping rule (it would change every run's inputs at every extension).
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict

import numpy as np

from posttraj.montecarlo import stats as st
from posttraj.montecarlo.analysis import GOOD_STATUSES

DEFAULT_STEP = 100


def rule_values(table, rule: st.UntilRule, n: int) -> np.ndarray:
    """The rule's metric over the completed runs with id < n, in run-id order."""
    ids = table["run_id"].to_numpy()
    status = table["status"].to_pylist()
    col = table[rule.metric].to_pylist() if rule.metric in table.column_names else []
    out = [
        math.nan if v is None else float(v)
        for i, s, v in zip(ids, status, col, strict=False)
        if i < n and s in GOOD_STATUSES
    ]
    return np.asarray(out, dtype=float)


def check_metric_name(rule: st.UntilRule, names: Sequence[str]) -> None:
    """Raise ``ValueError`` (with the closest names) if ``rule.metric`` is not a column."""
    if rule.metric in names:
        return
    close = difflib.get_close_matches(rule.metric, list(names), n=3, cutoff=0.5)
    hint = f"; did you mean {' or '.join(close)}?" if close else ""
    raise ValueError(f"--until {rule.text!r}: {rule.metric!r} is not a metric of this deck{hint}")


def check_rule_plan(camp, step: int) -> None:
    """Raise ``CampaignError`` if a stopping rule cannot run on ``camp`` (a prepared
    campaign, its folder not yet opened): a block of fewer than 2 runs, or a Latin
    hypercube design (it depends on N).  Called before anything is written."""
    from posttraj.montecarlo.campaign import CampaignError

    step = int(step)
    if step < 2:
        raise CampaignError(f"--until-step must be >= 2, not {step}")
    if camp.manifest.get("sampling") == "lhs":
        lhs = [d.target for d in camp.plan.dispersions if d.lhs]
        raise CampaignError(
            "--until needs random sampling: a Latin hypercube design depends on N, so "
            "extending the campaign would change every run's inputs (Latin hypercube: "
            f"dispersions: {', '.join(lhs)}; use $montecarlo sampling = 'random' without lhs = .true.)"
        )


def until_loop(camp, sched, rule: st.UntilRule, step: int, *, batch_size=None,
               progress=None, on_check=None) -> list[st.UntilCheck]:  # fmt: skip
    """Run an open ``Campaign`` block by block until ``rule`` is met or its N is reached.

    ``camp.n`` on entry is N_max; the campaign's N is set to each block's end in turn
    (``Campaign.extend``), so ``finish`` ends it at the stopping N.  Records the rule,
    every check and the outcome in ``camp.manifest["until"]`` (written by ``finish``).
    """
    import json

    from posttraj.montecarlo.campaign import CampaignError, summary_row

    step = int(step)
    check_rule_plan(camp, step)
    nom = camp.outdir / "nominal" / "summary.json"
    if nom.exists():  # the nominal run's row names every metric: refuse a typo at once
        try:
            check_metric_name(rule, list(summary_row(json.loads(nom.read_text()))))
        except ValueError as exc:
            raise CampaignError(str(exc)) from None
    n_max = camp.n
    have = max(camp.done) + 1 if camp.done else 0  # a folder holding more runs keeps them
    checks: list[st.UntilCheck] = []
    k = min(step, n_max)
    k_run = 0  # runs below it are done (each block runs only its own ids: a run of an
    # earlier block is not "skipped" again, which counted a fresh 12-run campaign in
    # blocks of 4 as "ran 12, skipped 12")
    while True:
        camp.extend(max(k, min(have, n_max)))
        camp.run(range(k_run, k), sched, batch_size=batch_size, progress=progress)
        k_run = k
        table = camp.rows()
        if not checks and rule.metric not in table.column_names:
            try:
                check_metric_name(rule, table.column_names)
            except ValueError as exc:
                raise CampaignError(str(exc)) from None
        chk = st.check_until(rule, rule_values(table, rule, k), camp.seed, k)
        checks.append(chk)
        if on_check:
            on_check(chk)
        if chk.met or k >= n_max:
            break
        k = min(n_max, k + step)
    if camp.n > k:
        camp.run(range(camp.n), sched, batch_size=batch_size, progress=progress)
    camp.manifest["until"] = {
        "rule": rule.text,
        "metric": rule.metric,
        "percentile": rule.q,
        "tolerance": rule.tol,
        "relative": rule.relative,
        "step": step,
        "n_max": n_max,
        "met": bool(chk.met),
        "n": int(chk.n),
        "why": chk.why,
        "checks": [
            {
                key: (v if not isinstance(v, float) or math.isfinite(v) else None)
                for key, v in asdict(c).items()
            }
            for c in checks
        ],
    }
    return checks


def run_until(
    deck,
    rule: st.UntilRule | str,
    n_max: int | None = None,
    seed: int | None = None,
    outdir=None,
    *,
    step: int = DEFAULT_STEP,
    executor=None,
    workers: int | None = None,
    batch_size: int | None = None,
    outputs=None,
    write_trajectories: bool = True,
    resume: bool = True,
    progress: Callable[[int, int, dict], None] | None = None,
    on_check: Callable[[st.UntilCheck], None] | None = None,
    overrides: Sequence[str] = (),
    max_inflight: int | None = None,
    runner=None,
    command: str = "",
):
    """``run_campaign`` with a stopping rule (``until_loop``); ``n_max`` defaults to the
    deck's N.  Returns ``(CampaignResult, [UntilCheck, ...])``."""
    from posttraj.montecarlo.campaign import Campaign, OutputPolicy
    from posttraj.montecarlo.scheduler import Scheduler

    if isinstance(rule, str):
        rule = st.parse_until(rule)
    if outputs is None:
        outputs = OutputPolicy() if write_trajectories else OutputPolicy(coarse=False)
    camp = Campaign.prepare(deck, n_max, seed, outdir, overrides=overrides, outputs=outputs)
    check_rule_plan(camp, step)  # before the folder is touched
    camp.check_metric_names(rule)
    with camp.open(resume=resume, command=command):
        if camp.todo() or not (camp.outdir / "nominal" / "trajectory.parquet").exists():
            camp.run_nominal()
        with Scheduler(runner, executor, workers, max_inflight) as sched:
            checks = until_loop(
                camp, sched, rule, step, batch_size=batch_size, progress=progress,
                on_check=on_check,
            )  # fmt: skip
        return camp.finish(), checks


def describe_check(rule: st.UntilRule, chk: st.UntilCheck) -> str:
    """One line for the console."""
    lab = st.pct_label(rule.q)
    state = "met" if chk.met else "not met"
    if not math.isfinite(chk.estimate):
        return f"until N={chk.n}: {rule.metric} {lab}: {state} ({chk.why})"
    return (
        f"until N={chk.n}: {rule.metric} {lab} = {chk.estimate:.6g}, 95 % CI "
        f"[{chk.lo:.6g}, {chk.hi:.6g}], half-width {chk.half_width:.4g} "
        f"(limit {chk.limit:.4g}): {state} ({chk.why})"
    )
