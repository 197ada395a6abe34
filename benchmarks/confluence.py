"""Equilibrium point (dt = 0.01 s) vs point-mass confluence (dt = 1e-4 s), paper case 2.

Both run 60 s of simulated time in this one process, side by side, after a
warm-up of each (compile / cache load), with the allocator as campaign workers run
(``posttraj.allocator.keep_freed_memory``); the equilibrium point is also timed first
with glibc's default allocator, and its best run split into the compiled loop and the
rest (setup, output columns).  Prints JSON with ``--json``: the best wall
time of each and every repeat (the spread), and the process CPU time of the same
runs (on a loaded machine the CPU time is the closer estimate of a quiet machine's
wall time; the ratio of the two is then that of their CPU times), with the load
average before and after.

    python benchmarks/confluence.py --json
"""

from __future__ import annotations

import argparse
import json
import os
import time

from posttraj.allocator import keep_freed_memory
from posttraj.cases import paper_run
from posttraj.core import integrate as ci
from posttraj.executive.run import simulate

_LOOP_S = [0.0]  # time inside the compiled phase loop of the current simulate call


def _timed_run_phase(*args):
    t0 = time.perf_counter()
    try:
        return _run_phase(*args)
    finally:
        _LOOP_S[0] += time.perf_counter() - t0


_run_phase = ci.run_phase
ci.run_phase = _timed_run_phase  # the executive calls it through the module


def _best_of(run, repeats):
    """(best wall [s], every wall [s], best CPU [s], the last trajectory, the compiled
    loop's share of the best run [s])."""
    walls, cpus, loops, traj = [], [], [], None
    for _ in range(repeats):
        _LOOP_S[0] = 0.0
        t0, c0 = time.perf_counter(), time.process_time()
        traj = simulate(run)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        loops.append(_LOOP_S[0])
    best = walls.index(min(walls))
    return min(walls), walls, min(cpus), traj, loops[best]


def _rhs_eval_us(model, t_end=5.0, calls=20000, repeats=5):
    """Median time [us] of one right-hand-side evaluation (``core.rhs.rhs_into``) of case 2
    with the confluence ``model`` at the state where a ``t_end`` [s] run ends (the lines
    taut), in a compiled loop:
    what an integration step costs per stage, without the loop's own work per step."""
    import numpy as np
    from numba import njit

    from posttraj.core.rhs import rhs_into, rhs_work_size

    seen = []

    def spy(*args):
        seen.append(args)
        return _run_phase(*args)

    ci.run_phase = spy
    try:
        simulate(paper_run(2, model, t_end=t_end))
    finally:
        ci.run_phase = _timed_run_phase
    P, y, t, _, mem = seen[-1][:5]

    @njit
    def evaluate(t, y, P, mem, work, n):
        acc = 0.0
        for k in range(n):
            acc += rhs_into(t + 1e-9 * (k & 7), y, P, mem, work).y_dot[0]
        return acc

    work = np.empty(rhs_work_size(P))
    evaluate(t + 1e-3, y, P, mem, work, 10)  # compile
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        evaluate(t + 1e-3, y, P, mem, work, calls)
        times.append((time.perf_counter() - t0) / calls * 1e6)
    return sorted(times)[len(times) // 2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--t-end", type=float, default=60.0)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    ep_run = paper_run(2, "equilibrium", t_end=args.t_end)
    pm_run = paper_run(2, "point_mass", t_end=args.t_end)
    simulate(paper_run(2, "equilibrium", t_end=1.0))  # warm-up
    simulate(paper_run(2, "point_mass", t_end=0.1))
    load_start = list(os.getloadavg())
    # glibc's default allocator first (each run then touches ~11 MB of fresh pages),
    # then as campaign workers run (posttraj.allocator.keep_freed_memory)
    ep_s_default, ep_all_default, _, _, _ = _best_of(ep_run, args.repeats)
    tuned = keep_freed_memory()
    ep_s, ep_all, ep_cpu, ep, ep_loop = _best_of(ep_run, args.repeats)
    pm_s, pm_all, pm_cpu, pm, pm_loop = _best_of(pm_run, max(1, args.repeats // 2))
    rhs_ep = _rhs_eval_us("equilibrium")
    rhs_pm = _rhs_eval_us("point_mass")
    out = {
        "case": "paper case 2, 60 s",
        "equilibrium_s": ep_s,
        "point_mass_s": pm_s,
        "ratio": pm_s / ep_s,
        "equilibrium_loop_s": ep_loop,
        "equilibrium_post_s": ep_s - ep_loop,
        "equilibrium_s_default_allocator": ep_s_default,
        "equilibrium_s_default_allocator_all": [round(w, 5) for w in ep_all_default],
        "allocator_kept": tuned,
        "equilibrium_s_all": [round(w, 5) for w in ep_all],
        "point_mass_s_all": [round(w, 4) for w in pm_all],
        "equilibrium_cpu_s": ep_cpu,
        "point_mass_cpu_s": pm_cpu,
        "ratio_cpu": pm_cpu / ep_cpu,
        "steps_per_s": ep.stats["steps"] / ep_s,
        "equilibrium_steps": ep.stats["steps"],
        "point_mass_steps": pm.stats["steps"],
        "point_mass_steps_per_s": pm.stats["steps"] / pm_s,
        "equilibrium_rhs_evals": ep.stats["rhs_evals"],
        "ep_iterations_per_step": ep.stats["ep_iterations"] / ep.stats["steps"],
        # the cost model of the ratio: steps x (cost per step), the equilibrium point
        # taking 100x fewer steps; a ratio of 100 needs a step no dearer than a point
        # mass's (its loop time per step, every stage and the per-step work included)
        "equilibrium_loop_us_per_step": ep_loop / ep.stats["steps"] * 1e6,
        "point_mass_loop_us_per_step": pm_loop / pm.stats["steps"] * 1e6,
        "rhs_eval_us_equilibrium": rhs_ep,
        "rhs_eval_us_point_mass": rhs_pm,
        "final_tension_equilibrium_N": float(ep["single_riser.tension"][-1]),
        "final_tension_point_mass_N": float(pm["single_riser.tension"][-1]),
        "load_average_start": load_start,
        "load_average_end": list(os.getloadavg()),
        "cpus": os.cpu_count(),
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for k, v in out.items():
            print(f"{k:32s} {v}")


if __name__ == "__main__":
    main()
