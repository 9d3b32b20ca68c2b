"""Every legged gait scenario with and without hard constraints: FDDP on the plain problem, SolverCSQP on
the constrained one (torque limits, exact friction cones on forces and touchdown impulses, CoP in the
sole, joint limits). Reported: convergence, iterations, solve time, KKT residual and violation, and the
plans' limit ratios (max |τ| / effort limit, max ‖f_t‖ / μ f_n, max CoP offset / sole half size).

Usage: python bench/constrained.py [--problems a,b,...] [--threads N] [--max-iter N]
"""
import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from common import machine  # noqa: E402

import locomo  # noqa: E402
from locomo import scenarios  # noqa: E402
from locomo.scenarios import legged  # noqa: E402


def run(name, constrained, threads, max_iter):
    sc = scenarios.build(name, constrained=constrained)
    sc.problem.nthreads = threads
    solver = (locomo.SolverCSQP if constrained else locomo.SolverFDDP)(sc.problem)
    t0 = time.perf_counter()
    converged = solver.solve(sc.init_xs, sc.init_us, max_iter)
    wall = time.perf_counter() - t0
    row = {"converged": converged, "status": solver.status, "iterations": solver.iter, "time_s": wall,
           "ms_per_iteration": 1e3 * wall / max(solver.iter, 1), "cost": solver.cost}
    if constrained:
        row.update(kkt=solver.kkt, violation=solver.constraint_violation, qp_iterations=solver.qp_iterations_total)
    row.update(sc.summary(solver))
    return row


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--problems", default=",".join(legged.SCENARIOS))
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--max-iter", type=int, default=300)
    args = p.parse_args()
    print(machine())
    print("| scenario | FDDP it | FDDP s | τ ratio | friction ratio | CoP ratio | CSQP | it | s | ms/it (×FDDP) | KKT | "
          "violation | τ ratio | friction ratio | CoP ratio |")
    print("|---|" + "---|" * 15)
    for name in args.problems.split(","):
        free = run(name, False, args.threads, args.max_iter)
        hard = run(name, True, args.threads, args.max_iter)
        print(f"| {name} | {free['iterations']} | {free['time_s']:.2f} | {free['max_torque_ratio']:.3g} | "
              f"{free['max_friction_ratio']:.3g} | {free['max_cop_ratio']:.3g} | {hard['status']} | {hard['iterations']} | "
              f"{hard['time_s']:.2f} | {hard['ms_per_iteration']:.1f} ({hard['ms_per_iteration'] / free['ms_per_iteration']:.2f}) | "
              f"{hard['kkt']:.1e} | {hard['violation']:.1e} | {hard['max_torque_ratio']:.4g} | "
              f"{hard['max_friction_ratio']:.4g} | {hard['max_cop_ratio']:.4g} |", flush=True)


if __name__ == "__main__":
    main()
