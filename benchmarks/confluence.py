"""Equilibrium point (dt = 0.01 s) vs point-mass confluence (dt = 1e-4 s), paper case 2.

Both run 60 s of simulated time in this one process, side by side, after a
warm-up of each (compile / cache load).  Prints JSON with ``--json``: the best wall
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

from posttraj.cases import paper_run
from posttraj.executive.run import simulate


def _best_of(run, repeats):
    """(best wall [s], every wall [s], best CPU [s], the last trajectory)."""
    walls, cpus, traj = [], [], None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        traj = simulate(run)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return min(walls), walls, min(cpus), traj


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
    ep_s, ep_all, ep_cpu, ep = _best_of(ep_run, args.repeats)
    pm_s, pm_all, pm_cpu, pm = _best_of(pm_run, max(1, args.repeats // 2))
    out = {
        "case": "paper case 2, 60 s",
        "equilibrium_s": ep_s,
        "point_mass_s": pm_s,
        "ratio": pm_s / ep_s,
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
