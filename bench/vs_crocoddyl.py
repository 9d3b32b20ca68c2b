"""Head-to-head with Crocoddyl on its own standard gait problems.

Each problem is built in both libraries with the same parameters (Crocoddyl's side by its own
`crocoddyl.utils` gait builders, locomo's by `locomo.gaits`), both start from the same warm start
(x0 everywhere, Crocoddyl's quasi-static torques), and both are solved with FDDP. Reported: nodes,
iterations, final costs and their relative difference, solve time and ms/iteration of each, and the
ratio locomo/Crocoddyl, at 1 and 2 threads; best of several repeats, the two libraries alternating.

Usage: python bench/vs_crocoddyl.py [--repeats N (10)] [--problems a,b,...] [--threads 1,2]
Needs crocoddyl==3.2.1 beside pin==4.0.0 (installed on demand).
"""
import argparse
import datetime
import importlib
import os
import subprocess
import sys
import time

# before numpy loads: its idle OpenBLAS threads would spin on the cores the solvers' OpenMP uses
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from common import machine  # noqa: E402

import locomo  # noqa: E402
from locomo.scenarios import legged  # noqa: E402

CROCODDYL = "crocoddyl==3.2.1"


def import_crocoddyl():
    try:
        return importlib.import_module("crocoddyl")
    except ImportError:
        subprocess.check_call([sys.executable, "-m", "pip", "install", "-q", CROCODDYL, "pin==4.0.0"])
        return importlib.import_module("crocoddyl")


def crocoddyl_problem(crocoddyl, name):
    """The same scenario built by Crocoddyl's own example builders."""
    import example_robot_data
    from crocoddyl.utils.biped import SimpleBipedGaitProblem
    from crocoddyl.utils.quadruped import SimpleQuadrupedalGaitProblem

    robot_name, gait, p = legged.SCENARIOS[name]
    info = locomo.robots.info(robot_name)
    robot = example_robot_data.load(robot_name)
    q0 = robot.model.referenceConfigurations[info.reference].copy()
    x0 = np.concatenate([q0, np.zeros(robot.model.nv)])
    if info.kind == "biped":
        right = [f for f in info.feet if "right" in f or f.startswith("r_")][0]
        left = [f for f in info.feet if f != right][0]
        builder = SimpleBipedGaitProblem(robot.model, right, left)
    else:
        builder = SimpleQuadrupedalGaitProblem(robot.model, *info.feet)
    if gait == "jumping":
        problem = builder.createJumpingProblem(x0, p["jump_height"], list(p["jump_length"]), p["dt"],
                                               p["ground_knots"], p["flying_knots"])
    else:
        create = getattr(builder, "create" + {"walking": "Walking", "trotting": "Trotting", "pacing": "Pacing",
                                              "bounding": "Bounding"}[gait] + "Problem")
        problem = create(x0, p["step_length"], p["step_height"], p["dt"], p["step_knots"], p["support_knots"])
    return problem, x0


def timed_solves(make_solvers, xs, us, max_iter, repeats):
    """Best wall time of each library over repeats of a fresh solve from the same warm start; the two
    alternate within every repeat, so a busy spell of the shared machine hits both alike."""
    best = [float("inf")] * len(make_solvers)
    solvers = [None] * len(make_solvers)
    for _ in range(repeats):
        for i, make in enumerate(make_solvers):
            solvers[i] = make()
            t0 = time.perf_counter()
            solvers[i].solve(xs, us, max_iter, False)
            best[i] = min(best[i], time.perf_counter() - t0)
    return best, solvers


def compare(crocoddyl, name, threads, repeats, max_iter=100):
    c_problem, x0 = crocoddyl_problem(crocoddyl, name)
    l_problem = legged.build_legged(name).problem
    if c_problem.T != l_problem.T:
        raise RuntimeError(f"{name}: Crocoddyl has {c_problem.T} nodes, locomo {l_problem.T}")
    xs = [x0] * (c_problem.T + 1)
    us = list(c_problem.quasiStatic([x0] * c_problem.T))  # the same warm start for both
    c_problem.nthreads = threads
    l_problem.nthreads = threads
    (tc, tl), (cs, ls) = timed_solves([lambda: crocoddyl.SolverFDDP(c_problem), lambda: locomo.SolverFDDP(l_problem)],
                                      xs, us, max_iter, repeats)
    c_it, l_it = max(cs.iter, 1), max(ls.iter, 1)
    return {
        "problem": name, "threads": threads, "nodes": c_problem.T,
        "croc_iter": cs.iter, "locomo_iter": ls.iter,
        "croc_cost": cs.cost, "locomo_cost": ls.cost,
        "rel_cost_diff": abs(ls.cost - cs.cost) / max(abs(cs.cost), 1e-12),
        "croc_s": tc, "locomo_s": tl,
        "croc_ms_it": 1e3 * tc / c_it, "locomo_ms_it": 1e3 * tl / l_it,
        "locomo_converged": ls.status == "converged",
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--problems", default=",".join(legged.SCENARIOS))
    ap.add_argument("--threads", default="1,2")
    args = ap.parse_args()
    crocoddyl = import_crocoddyl()
    rows = []
    for threads in [int(t) for t in args.threads.split(",")]:
        for name in args.problems.split(","):
            rows.append(compare(crocoddyl, name, threads, args.repeats))
            r = rows[-1]
            print(f"  {name} ({threads} thr): ratio {r['locomo_ms_it'] / r['croc_ms_it']:.2f}, "
                  f"rel. cost diff {r['rel_cost_diff']:.1e}", file=sys.stderr, flush=True)
    print(f"FDDP, locomo vs Crocoddyl 3.2.1 — {datetime.date.today()}, {machine()}; best of {args.repeats}\n")
    print("| problem | threads | nodes | iters (croc / locomo) | cost croc | cost locomo | rel. diff | "
          "solve s (croc / locomo) | ms/iter croc | ms/iter locomo | ratio |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['problem']} | {r['threads']} | {r['nodes']} | {r['croc_iter']} / {r['locomo_iter']} | "
              f"{r['croc_cost']:.6f} | {r['locomo_cost']:.6f} | {r['rel_cost_diff']:.1e} | "
              f"{r['croc_s']:.3f} / {r['locomo_s']:.3f} | {r['croc_ms_it']:.2f} | {r['locomo_ms_it']:.2f} | "
              f"{r['locomo_ms_it'] / r['croc_ms_it']:.2f} |")
    worst = max(r["locomo_ms_it"] / r["croc_ms_it"] for r in rows)
    print(f"\nworst ratio locomo/Crocoddyl ms per iteration: {worst:.2f} (target ≤ 0.5)")


if __name__ == "__main__":
    main()
