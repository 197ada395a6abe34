"""Equilibrium point (dt = 0.01 s) vs point-mass confluence (dt = 1e-4 s), paper case 2.

Both run 60 s of simulated time in this one process, side by side, after a
warm-up of each (compile / cache load).  Prints JSON with ``--json``.

    python benchmarks/confluence.py --json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from posttraj.cases import paper_run
from posttraj.executive.run import simulate


def _best_of(run, repeats):
    best, traj = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        traj = simulate(run)
        best = min(best, time.perf_counter() - t0)
    return best, traj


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
    ep_s, ep = _best_of(ep_run, args.repeats)
    pm_s, pm = _best_of(pm_run, max(1, args.repeats // 2))
    out = {
        "case": "paper case 2, 60 s",
        "equilibrium_s": ep_s,
        "point_mass_s": pm_s,
        "ratio": pm_s / ep_s,
        "steps_per_s": ep.stats["steps"] / ep_s,
        "equilibrium_steps": ep.stats["steps"],
        "point_mass_steps": pm.stats["steps"],
        "point_mass_steps_per_s": pm.stats["steps"] / pm_s,
        "equilibrium_rhs_evals": ep.stats["rhs_evals"],
        "ep_iterations_per_step": ep.stats["ep_iterations"] / ep.stats["steps"],
        "final_tension_equilibrium_N": float(ep["single_riser.tension"][-1]),
        "final_tension_point_mass_N": float(pm["single_riser.tension"][-1]),
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for k, v in out.items():
            print(f"{k:32s} {v}")


if __name__ == "__main__":
    main()
