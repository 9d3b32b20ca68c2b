"""Command line: `locomo list`, `locomo solve <scenario> [--solver ...] [--max-iter N] [--threads N] [--out DIR]`."""
import argparse
import json
import os
import sys
import time

import numpy as np

import locomo
from locomo import scenarios

SOLVERS = {
    "fddp": locomo.SolverFDDP,
    "ddp": locomo.SolverDDP,
    "box-fddp": locomo.SolverBoxFDDP,
    "box-ddp": locomo.SolverBoxDDP,
    "kkt": locomo.SolverKKT,
}


class CliError(Exception):
    """Bad command-line input: printed as one line, exit code 2."""


def parser():
    p = argparse.ArgumentParser(prog="locomo", description="Optimal control for legged locomotion.")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list the scenarios")
    s = sub.add_parser("solve", help="solve a scenario and save the result")
    s.add_argument("scenario")
    s.add_argument("--solver", default="fddp", choices=sorted(SOLVERS))
    s.add_argument("--max-iter", type=int, default=None, help="iteration budget (default: the scenario's)")
    s.add_argument("--threads", type=int, default=1)
    s.add_argument("--dt", type=float, default=None, help="time step in seconds (scenario default if omitted)")
    s.add_argument("--knots", type=int, default=None, help="knots per phase (scenario default if omitted)")
    s.add_argument("--out", default="results", help="output folder (default: results)")
    s.add_argument("--quiet", action="store_true", help="no per-iteration table")
    return p


def solve(args):
    options = {k: v for k, v in (("dt", args.dt), ("knots", args.knots)) if v is not None}
    if args.threads < 1:
        raise CliError(f"--threads must be ≥ 1, got {args.threads}")
    if args.max_iter is not None and args.max_iter < 0:
        raise CliError(f"--max-iter must be ≥ 0, got {args.max_iter}")
    try:
        sc = scenarios.build(args.scenario, **options)
    except (ValueError, TypeError) as e:
        raise CliError(str(e)) from e
    problem = sc.problem
    problem.nthreads = args.threads
    solver = SOLVERS[args.solver](problem)
    logger = locomo.CallbackLogger()
    callbacks = [logger] if args.quiet else [locomo.CallbackVerbose(), logger]
    solver.set_callbacks(callbacks)
    max_iter = sc.max_iter if args.max_iter is None else args.max_iter
    print(f"locomo solve {sc.name}: {problem.T} nodes, solver {args.solver}, max {max_iter} iterations, "
          f"{args.threads} thread(s)", flush=True)
    t0 = time.perf_counter()
    converged = solver.solve(sc.init_xs, sc.init_us, max_iter)
    wall = time.perf_counter() - t0
    iters = max(solver.iter, 1)
    summary = {
        "scenario": sc.name,
        "solver": args.solver,
        "converged": bool(converged),
        "status": solver.status,
        "status_message": solver.status_message,
        "iterations": solver.iter,
        "cost": solver.cost,
        "stop": solver.stop,
        "gaps": solver.gap_norm,
        "nodes": problem.T,
        "threads": args.threads,
        "wall_time_s": wall,
        "ms_per_iteration": 1e3 * wall / iters,
        "phase_times_s": dict(solver.timings),
    }
    os.makedirs(args.out, exist_ok=True)
    arrays = {
        "xs": np.array(solver.xs),
        "us": np.array(solver.us, dtype=object) if len({len(u) for u in solver.us}) > 1 else np.array(solver.us),
        "history_cost": np.array(logger.costs),
        "history_stop": np.array(logger.stops),
        "history_gaps": np.array(logger.gaps),
        "history_step": np.array(logger.steps),
        "wall_time_s": np.array(wall),
    }
    if sc.extras is not None:
        arrays.update(sc.extras(solver))
    np.savez(os.path.join(args.out, f"{sc.name}.npz"), **arrays)
    with open(os.path.join(args.out, f"{sc.name}.json"), "w") as f:
        json.dump(summary, f, indent=2)
    print(f"\n{'converged' if converged else 'NOT converged'} ({solver.status}: {solver.status_message})")
    print(f"iterations {solver.iter}, cost {solver.cost:.8g}, gaps {solver.gap_norm:.2e}, "
          f"wall {wall:.3f} s, {summary['ms_per_iteration']:.2f} ms/iteration")
    t = solver.timings
    print("per iteration: " + ", ".join(f"{phase} {1e3 * t[phase] / iters:.2f} ms"
                                        for phase in ("calc", "calc_diff", "backward", "forward")) +
          f" ({t['forward_passes']} forward passes in all)")
    print(f"wrote {os.path.join(args.out, sc.name)}.npz and .json")
    return 0 if converged else 1


def main(argv=None):
    p = parser()
    try:
        args = p.parse_args(argv)
    except SystemExit as e:  # argparse already printed its one-line usage error
        return int(e.code or 0)
    try:
        if args.command == "list":
            width = max(len(n) for n in scenarios.names())
            for name in scenarios.names():
                print(f"{name:<{width}}  {scenarios.REGISTRY[name].description}")
            return 0
        return solve(args)
    except CliError as e:
        print(f"locomo: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
