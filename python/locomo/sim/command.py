"""`locomo simulate NAME|RESULTS.npz [--controller open-loop|pd|riccati|mpc] [--duration S] [--out DIR]`:
executes a plan in MuJoCo and writes DIR/<scenario>_sim_<controller>.{npz,json} (+ plots, optional GIF)."""
import os

CONTROLLER_NAMES = ("open-loop", "pd", "riccati", "mpc")
MAX_DURATION_S = 60.0


def add_arguments(p):
    p.add_argument("target", metavar="NAME|RESULTS.npz", help="a legged scenario, or a `locomo solve` results file")
    p.add_argument("--controller", default="mpc", choices=CONTROLLER_NAMES)
    p.add_argument("--duration", type=float, default=None, help="seconds to simulate (default: the plan + 1 s)")
    p.add_argument("--torque-limits", action="store_true",
                   help="plan (and MPC) with the effort limits as control bounds (Box-FDDP)")
    p.add_argument("--constrained", action="store_true",
                   help="plan with hard torque limits, friction cones, CoP and joint limits (SolverCSQP); "
                        "MPC by SolverCSQP with them on each window's first 5 nodes")
    p.add_argument("--out", default="results", help="output folder (default: results)")
    p.add_argument("--no-plots", action="store_true", help="no PNG plots")
    p.add_argument("--gif", action="store_true", help="also render a GIF (needs off-screen OpenGL: EGL)")


def load_plan(target, torque_limits=False, constrained=False):
    """A Plan from a scenario name or a results file (its xs, us and, when stored, gains K)."""
    import numpy as np

    from locomo import results
    from locomo.cli import CliError

    from . import plan as sim_plan

    is_file = target.endswith((".npz", ".json")) or os.sep in target
    try:
        if not is_file:
            return sim_plan.solve_scenario(target, torque_limits=torque_limits, constrained=constrained)
        arrays, summary = results.load(target)
        if summary.get("kind") == "simulated":
            raise CliError(f"'{target}' is a simulation's result, not a plan: give the `locomo solve` "
                           "results file or the scenario's name")
        name = summary.get("scenario")
        if not name:
            raise CliError(f"'{target}' names no scenario (its JSON summary is missing)")
        plan = sim_plan.solve_scenario(name, dt=summary.get("dt"), xs=arrays["xs"], us=arrays["us"],
                                       torque_limits=torque_limits,
                                       constrained=constrained or bool(summary.get("constrained", False)))
        plan.xs = [np.asarray(x) for x in arrays["xs"]]
        plan.us = [np.asarray(u) for u in arrays["us"]]
        if "K" in arrays:
            plan.gains = [np.asarray(k) for k in arrays["K"]]
        return plan
    except results.ResultsError as e:
        raise CliError(str(e)) from e
    except ValueError as e:
        raise CliError(str(e).splitlines()[0]) from e


def run(args):
    import numpy as np

    from locomo.cli import CliError, save_results

    from . import run as sim_run

    if args.duration is not None and not (np.isfinite(args.duration) and 0 < args.duration <= MAX_DURATION_S):
        raise CliError(f"--duration must be in (0, {MAX_DURATION_S:g}] s, got {args.duration}")
    plan = load_plan(args.target, args.torque_limits, args.constrained)
    print(f"locomo simulate {plan.name}: plan {plan.duration:.2f} s, controller {args.controller}", flush=True)
    try:
        arrays, summary = sim_run.simulate(plan, args.controller, args.duration)
    except ValueError as e:
        raise CliError(str(e).splitlines()[0]) from e
    # the plan's own flags: a results file of `locomo solve --constrained` is a constrained plan
    stem = f"{plan.name}_sim_{args.controller}" + ("_constrained" if plan.constrained else
                                                   "_torque_limited" if plan.torque_limits else "")
    npz = save_results(args.out, stem, arrays, summary)
    if not args.no_plots:
        from .report import plot

        plot(arrays, summary, os.path.join(args.out, f"{stem}.png"))
    if args.gif:
        from .report import render_gif

        try:
            render_gif(plan, arrays, os.path.join(args.out, f"{stem}.gif"))
        except RuntimeError as e:
            raise CliError(str(e).splitlines()[0]) from e
    status = f"FELL ({summary['fell_reason']} at {summary['fell_time_s']:.3f} s)" if summary["fell"] else "stayed up"
    print(f"{status}; final base error {summary['final_base_error_m'] * 100:.1f} cm, "
          f"max {summary['max_base_error_m'] * 100:.1f} cm, slip {summary['max_slip_m'] * 100:.1f} cm, "
          f"max |τ|/limit {summary['max_torque_ratio']:.2f}, real-time factor {summary['real_time_factor']:.2f}")
    if "mpc_solve_ms_median" in summary:
        print(f"MPC: {summary['mpc_ticks']} ticks, {summary['mpc_solve_ms_median']:.1f} ms median, "
              f"{summary['mpc_solve_ms_max']:.1f} ms max")
    print(f"wrote {npz[:-4]}.npz and .json")
    return 1 if summary["fell"] else 0
