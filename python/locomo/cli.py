"""Command line: `locomo list`, `locomo solve <scenario> …`, and the commands registered in COMMANDS.

Each command is a module with `add_arguments(parser)` and `run(args) -> exit code`; it raises
`CliError` for bad input (printed as one line, exit code 2). Command modules import their heavy
dependencies (MuJoCo, matplotlib, scikit-learn…) inside `run`, so `locomo --help` stays fast.
Ctrl-C ends any command with exit code 130, without writing partial results.
"""
import argparse
import importlib
import inspect
import sys
import time

import numpy as np

# name → (module, one-line help). `locomo.cli` itself provides list and solve.
COMMANDS = {
    "list": ("locomo.cli", "list the scenarios"),
    "solve": ("locomo.cli", "solve a scenario and save the result"),
    "simulate": ("locomo.sim.command", "execute a plan in MuJoCo (open-loop, PD, Riccati or MPC)"),
    "feasibility": ("locomo.feasibility.cli", "learn or show the CoM kinematic-feasibility models"),
    "view": ("locomo.viz.cli_view", "a result as a 3D animation in the browser (self-contained HTML)"),
    "plot": ("locomo.viz.cli_plot", "a result's figures as PNG files"),
    "admm": ("locomo.admm_cli", "ADMM between a centroidal plan and the whole body (thesis ch. 5)"),
}

SOLVER_NAMES = ("fddp", "ddp", "box-fddp", "box-ddp", "kkt", "box-kkt", "csqp")
MAX_THREADS = 256        # ShootingProblem.nthreads accepts no more
MAX_ITERATIONS = 100000  # an iteration budget beyond this is a typo, not a plan
MAX_NODES = 200000       # ~ tens of GB for a legged robot: refuse before allocating


class CliError(Exception):
    """Bad command-line input: printed as one line, exit code 2."""


def solver_class(name):
    import locomo
    return {"fddp": locomo.SolverFDDP, "ddp": locomo.SolverDDP, "box-fddp": locomo.SolverBoxFDDP,
            "box-ddp": locomo.SolverBoxDDP, "kkt": locomo.SolverKKT, "box-kkt": locomo.SolverBoxKKT,
            "csqp": locomo.SolverCSQP}[name]


def add_arguments(p, command):
    if command != "solve":
        return
    p.add_argument("scenario")
    p.add_argument("--solver", default=None, choices=SOLVER_NAMES,
                   help="default: fddp, or csqp with --constrained")
    p.add_argument("--constrained", action="store_true",
                   help="hard torque limits, friction cones (forces and impulses), CoP and joint limits")
    p.add_argument("--max-iter", type=int, default=None, help="iteration budget (default: the scenario's)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--dt", type=float, default=None, help="time step in seconds (scenario default if omitted)")
    p.add_argument("--knots", type=int, default=None, help="knots per phase (scenario default if omitted)")
    p.add_argument("--no-feasibility", action="store_true",
                   help="centroidal scenarios: without the learned kinematic-feasibility cost")
    p.add_argument("--whole-body", action="store_true",
                   help="centroidal scenarios: then the whole body (talos_legs) tracking the plan (thesis 6.3)")
    p.add_argument("--out", default="results", help="output folder (default: results)")
    p.add_argument("--quiet", action="store_true", help="no per-iteration table")


def parser():
    p = argparse.ArgumentParser(prog="locomo", description="Optimal control for legged locomotion.")
    sub = p.add_subparsers(dest="command", required=True)
    for name, (module, help_text) in COMMANDS.items():
        sp = sub.add_parser(name, help=help_text)
        if module == __name__:
            add_arguments(sp, name)
        else:
            importlib.import_module(module).add_arguments(sp)
    return p


def save_results(out, name, arrays, summary):
    """locomo.results.save (the npz + JSON pair, atomically), its errors as CliError; → the npz path."""
    from locomo import results

    try:
        return results.save(out, name, arrays, summary)[0]
    except results.ResultsError as e:
        raise CliError(str(e)) from e


def check_range(flag, value, low, high):
    if value is not None and not (low <= value <= high):
        raise CliError(f"{flag} must be in [{low}, {high}], got {value}")


def build_scenario(args):
    """The scenario named by args.scenario with --dt / --knots, or CliError."""
    from locomo import scenarios

    options = {k: v for k, v in (("dt", args.dt), ("knots", args.knots)) if v is not None}
    if getattr(args, "constrained", False):
        options["constrained"] = True
    if getattr(args, "no_feasibility", False):
        entry = scenarios.REGISTRY.get(args.scenario)
        if entry is not None and "feasibility" not in inspect.signature(entry.build).parameters:
            raise CliError(f"scenario '{args.scenario}' has no feasibility cost: --no-feasibility does not apply")
        options["feasibility"] = False
    try:
        sc = scenarios.build(args.scenario, **options)
    except (ValueError, TypeError, OverflowError, MemoryError) as e:
        raise CliError(str(e).splitlines()[0] if str(e) else type(e).__name__) from e
    if sc.problem.T > MAX_NODES:
        raise CliError(f"the problem has {sc.problem.T} nodes, more than the {MAX_NODES} allowed")
    for name, seq in (("warm-start state", sc.init_xs), ("warm-start control", sc.init_us)):
        for i, v in enumerate(seq):
            if not np.all(np.isfinite(v)):
                raise CliError(f"the {name} {i} is not finite (is --dt {args.dt} sensible?)")
    if sc.dt is None and args.dt is not None:
        raise CliError(f"scenario '{sc.name}' has no time step: --dt does not apply")
    return sc


def list_scenarios():
    from locomo import scenarios

    width = max(len(n) for n in scenarios.names())
    for name in scenarios.names():
        print(f"{name:<{width}}  {scenarios.REGISTRY[name].description}")
    return 0


def solve(args):
    import locomo

    check_range("--threads", args.threads, 1, MAX_THREADS)
    check_range("--max-iter", args.max_iter, 0, MAX_ITERATIONS)
    if args.dt is not None and not (np.isfinite(args.dt) and args.dt > 0):
        raise CliError(f"dt must be > 0 and finite, got {args.dt}")
    if args.knots is not None and args.knots <= 0:
        raise CliError(f"knots must be > 0, got {args.knots}")
    check_range("--knots", args.knots, 1, MAX_NODES)
    check_range("--dt", args.dt, 0.0, 10.0)
    if args.whole_body:
        return solve_whole_body(args)
    if args.solver is None:
        args.solver = "csqp" if args.constrained else "fddp"
    sc = build_scenario(args)
    problem = sc.problem
    problem.nthreads = args.threads
    solver = solver_class(args.solver)(problem)
    logger = locomo.CallbackLogger()
    solver.set_callbacks([logger] if args.quiet else [locomo.CallbackVerbose(), logger])
    max_iter = sc.max_iter if args.max_iter is None else args.max_iter
    print(f"locomo solve {sc.name}: {problem.T} nodes, solver {args.solver}, max {max_iter} iterations, "
          f"{args.threads} thread(s)", flush=True)
    t0 = time.perf_counter()
    converged = solver.solve(sc.init_xs, sc.init_us, max_iter)
    wall = time.perf_counter() - t0
    iters = max(solver.iter, 1)
    timings = dict(solver.timings)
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
        "dt": sc.dt,
        "threads": args.threads,
        "wall_time_s": wall,
        "ms_per_iteration": 1e3 * wall / iters,
        "phase_times_s": timings,
        "constrained": bool(sc.constrained),
    }
    if args.solver == "csqp":
        summary.update({"kkt": solver.kkt, "constraint_violation": solver.constraint_violation,
                        "qp_iterations": solver.qp_iterations_total})
    arrays = {
        "xs": np.array(solver.xs),
        "us": list(solver.us),
        "history_cost": np.array(logger.costs),
        "history_stop": np.array(logger.stops),
        "history_gaps": np.array(logger.gaps),
        "history_step": np.array(logger.steps),
        "wall_time_s": np.array(wall),
    }
    arrays.update({f"timing_{k}": np.array(v) for k, v in timings.items()})
    if sc.extras is not None:
        arrays.update(sc.extras(solver))
    measures = sc.summary(solver) if sc.summary is not None else {}
    summary.update(measures)
    npz = save_results(args.out, sc.name, arrays, summary)
    print(f"\n{'converged' if converged else 'NOT converged'} ({solver.status}: {solver.status_message})")
    print(f"iterations {solver.iter}, cost {solver.cost:.8g}, gaps {solver.gap_norm:.2e}, "
          f"wall {wall:.3f} s, {summary['ms_per_iteration']:.2f} ms/iteration")
    print("per iteration: " + ", ".join(f"{phase} {1e3 * timings[phase] / iters:.2f} ms"
                                        for phase in ("calc", "calc_diff", "backward", "forward")) +
          f" ({timings['forward_passes']} forward passes in all)")
    if measures:
        print(", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in measures.items()))
    print(f"wrote {npz[:-4]}.npz and .json")
    return 0 if converged else 1


def solve_whole_body(args):
    """`locomo solve NAME --whole-body`: the centroidal plan of NAME's contact sequence, then the whole
    body tracking its CoM, momentum and forces on the same knots (`locomo.tracking.track`); saves both
    levels (viewer kind `admm`) and the tracking errors."""
    from locomo import tracking
    from locomo.scenarios import centroidal as centroidal_scenarios

    if args.scenario == "talos_stairs_handrail":
        raise CliError("talos_stairs_handrail: the whole-body level (talos_legs) has no hand for the handrail")
    if args.scenario not in tracking.SCENARIOS or args.scenario not in centroidal_scenarios.SEQUENCES:
        raise CliError(f"--whole-body applies to the centroidal scenarios "
                       f"{', '.join(n for n in tracking.SCENARIOS if n in centroidal_scenarios.SEQUENCES)}, "
                       f"not to '{args.scenario}'")
    for flag, value in (("--knots", args.knots), ("--solver", args.solver)):
        if value is not None:
            raise CliError(f"{flag} does not apply with --whole-body (both levels are solved by FDDP)")
    if args.constrained:
        raise CliError("--constrained does not apply with --whole-body")
    sequence, robot, dt, height = tracking.scenario(args.scenario)
    dt = dt if args.dt is None else args.dt
    feasibility = not args.no_feasibility
    name = f"{args.scenario}_whole_body" + ("" if feasibility else "_no_feasibility")
    try:
        levels = tracking.build_levels(sequence, robot, dt, feasibility, height, name=name)
    except (ValueError, MemoryError) as e:
        raise CliError(str(e).splitlines()[0]) from e
    if levels.whole_body.problem.T > MAX_NODES:
        raise CliError(f"the problem has {levels.whole_body.problem.T} nodes, more than the {MAX_NODES} allowed")
    max_iter = 500 if args.max_iter is None else args.max_iter  # talos_stairs: 5 + 207
    print(f"locomo solve {args.scenario} --whole-body: {levels.centroidal.T} knots of {dt} s, centroidal plan"
          f"{'' if feasibility else ' without the feasibility cost'}, then {robot} tracking it "
          f"({levels.whole_body.problem.T} nodes), FDDP, max {max_iter} iterations each", flush=True)
    levels.whole_body.problem.nthreads = args.threads
    _, _, errors, timings = tracking.track(levels, centroidal_iter=max_iter, whole_body_iter=max_iter)
    wb = levels.whole_body.solver
    converged = timings["centroidal"]["converged"] and timings["whole_body"]["converged"]
    summary = {
        "scenario": name, "robot": robot, "dt": dt, "knots": levels.centroidal.T, "nodes": levels.whole_body.problem.T,
        "feasibility_term": feasibility, "converged": converged,
        "centroidal": timings["centroidal"], "whole_body": dict(timings["whole_body"], stop=wb.stop, gaps=wb.gap_norm),
        "tracking_com_error_m": errors["com"], "tracking_momentum_error_rel": errors["momentum"],
        "tracking_force_error_N": errors["force"],
    }
    arrays = tracking.result_arrays(levels, centroidal_scenarios.SEQUENCES[args.scenario][3])
    arrays.update(com_error_per_knot=errors["com_per_knot"], momentum_error_per_knot=errors["momentum_per_knot"])
    npz = save_results(args.out, name, arrays, summary)
    print(f"centroidal: {timings['centroidal']['iterations']} iterations, {timings['centroidal']['time']:.3f} s; "
          f"whole body: {timings['whole_body']['iterations']} iterations, {timings['whole_body']['time']:.2f} s "
          f"(stop {wb.stop:.2e}, gaps {wb.gap_norm:.2e})")
    print(f"tracking errors (max over the knots): CoM {1e3 * errors['com']:.1f} mm, momentum "
          f"{1e2 * errors['momentum']:.1f} % of its peak, force {errors['force']:.1f} N")
    print(f"{'converged' if converged else 'NOT converged'}; wrote {npz[:-4]}.npz and .json")
    return 0 if converged else 1


def run(args):
    return list_scenarios() if args.command == "list" else solve(args)


def main(argv=None):
    try:
        p = parser()
        try:
            args = p.parse_args(argv)
        except SystemExit as e:  # argparse already printed its one-line usage error
            return int(e.code or 0)
        module = COMMANDS[args.command][0]
        mod = sys.modules[__name__] if module == __name__ else importlib.import_module(module)
        return mod.run(args)
    except CliError as e:
        print(f"locomo: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("locomo: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
