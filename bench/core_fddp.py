"""FDDP cost per node and iteration on an LQR (horizon 50…1600) and the cart-pole: flat µs/node
means the total cost is linear in the horizon."""
import datetime
import os
import sys

# before numpy loads: its idle OpenBLAS threads would spin on the cores the solvers' OpenMP uses
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import locomo  # noqa: E402
from common import best_time, machine  # noqa: E402


def lqr(T, nx=12, nu=6):
    m = locomo.ActionModelLQR.random(nx, nu, seed=0)
    return locomo.ShootingProblem(np.ones(nx), [m] * T, m)


def cartpole(T):
    target = np.array([0.0, np.pi, 0.0, 0.0])
    r = locomo.IntegratedActionModelEuler(locomo.DifferentialActionModelCartpole.with_default_costs(target, False), 0.03)
    t = locomo.IntegratedActionModelEuler(locomo.DifferentialActionModelCartpole.with_default_costs(target, True), 0.03)
    return locomo.ShootingProblem(np.zeros(4), [r] * T, t)


def per_iteration(problem, max_iter, repeats):
    """µs per node per iteration; an iteration = calc + calcDiff + backward + forward pass."""
    solver = locomo.SolverFDDP(problem)
    solver.solve(max_iter=max_iter)
    iters = solver.iter + 1  # the final evaluation + backward pass that proves convergence
    t = best_time(lambda: solver.solve(max_iter=max_iter), repeats)
    return 1e6 * t / (iters * problem.T), solver.iter


def main():
    rows = []
    for T in (50, 100, 200, 400, 800, 1600):
        us, it = per_iteration(lqr(T), 10, 7)
        rows.append(("LQR nx=12 nu=6", T, it, us))
    for T in (100, 400, 1600):
        us, it = per_iteration(cartpole(T), 20, 3)
        rows.append(("cart-pole (20 iterations)", T, it, us))
    print(f"FDDP per node-iteration, 1 thread — {datetime.date.today()}, {machine()}\n")
    print("| problem | horizon | iterations | µs / node / iteration |")
    print("|---|---:|---:|---:|")
    for name, T, it, us in rows:
        print(f"| {name} | {T} | {it} | {us:.2f} |")
    lqr_us = [r[3] for r in rows if r[0].startswith("LQR")]
    print(f"\nLQR µs/node spread over horizons 50…1600: max/min = {max(lqr_us) / min(lqr_us):.2f}")


if __name__ == "__main__":
    main()
