"""`locomo admm SCENARIO`: ADMM between the centroidal plan and the whole body (locomo.admm,
docs/admm.md). Prints one line per iteration, writes OUT/admm_SCENARIO.npz (both levels in the viewer's
schema, kind `admm`: `locomo view` / `locomo plot` show them) and .json (key `residual_history`) and the
figures OUT/admm_SCENARIO_residuals.png, OUT/admm_SCENARIO_com_xy.png. --constrained: the final
whole-body motion under the hard constraints (SolverCSQP), its limit ratios and gaps in the JSON."""
import numpy as np

MAX_ITERATIONS = 1000


def add_arguments(p):
    p.add_argument("scenario", help="talos_jump_forward, talos_legs_walk_40cm, anymal_jump or talos_stairs")
    p.add_argument("--iterations", type=int, default=10, help="ADMM iterations after the one-way pipeline (default 10)")
    p.add_argument("--rho-c", type=float, default=1.0, help="CoM penalty ρ_c (default 1)")
    p.add_argument("--rho-m", type=float, default=1e-2, help="momentum penalty ρ_m (default 1e-2)")
    p.add_argument("--rho-f", type=float, default=1e-4, help="force penalty ρ_λ (default 1e-4)")
    p.add_argument("--scale", type=float, default=1e3, help="tracking weights = scale · ρ (default 1e3)")
    p.add_argument("--dual-init", default="difference", choices=("difference", "centroidal"),
                   help="Φ_d¹ ← Φ_c − Φ_l (default) or Φ_c")
    p.add_argument("--adaptive", action="store_true", help="adaptive ρ by residual balancing")
    p.add_argument("--no-feasibility", action="store_true",
                   help="the first centroidal plan without the feasibility term")
    p.add_argument("--whole-body-iter", type=int, default=100, help="FDDP iterations per whole-body solve")
    p.add_argument("--whole-body-stop", type=float, default=None,
                   help="whole-body FDDP stopping threshold (default 1e-9; e.g. 1e-4: cheaper, inexact)")
    p.add_argument("--no-defect-correction", action="store_true",
                   help="the plain centroidal model, without the whole body's discretization defects")
    p.add_argument("--constrained", action="store_true",
                   help="the final whole-body solve under torque limits, friction cones, CoP and joint limits "
                        "(SolverCSQP)")
    p.add_argument("--constrained-iter", type=int, default=200,
                   help="SolverCSQP iterations per constrained whole-body solve (default 200)")
    p.add_argument("--constrained-iterations", type=int, default=3,
                   help="ADMM iterations with the constrained whole body after the others (default 3)")
    p.add_argument("--no-plots", action="store_true", help="no PNG figures")
    p.add_argument("--out", default="results", help="output folder (default: results)")


def run(args):
    from locomo import admm, tracking
    from locomo.cli import CliError, save_results

    if args.scenario not in tracking.SCENARIOS:
        raise CliError(f"unknown scenario '{args.scenario}' (admm knows: {', '.join(tracking.SCENARIOS)})")
    if not 1 <= args.iterations <= MAX_ITERATIONS:
        raise CliError(f"--iterations must be in [1, {MAX_ITERATIONS}], got {args.iterations}")
    if not 1 <= args.whole_body_iter <= 100000:
        raise CliError(f"--whole-body-iter must be in [1, 100000], got {args.whole_body_iter}")
    for flag, v in (("--rho-c", args.rho_c), ("--rho-m", args.rho_m), ("--rho-f", args.rho_f), ("--scale", args.scale)):
        if not (np.isfinite(v) and v > 0):
            raise CliError(f"{flag} must be > 0 and finite, got {v}")
    if not 1 <= args.constrained_iter <= 100000:
        raise CliError(f"--constrained-iter must be in [1, 100000], got {args.constrained_iter}")
    if not 1 <= args.constrained_iterations <= MAX_ITERATIONS:
        raise CliError(f"--constrained-iterations must be in [1, {MAX_ITERATIONS}], got {args.constrained_iterations}")
    if args.whole_body_stop is not None and not (np.isfinite(args.whole_body_stop) and args.whole_body_stop > 0):
        raise CliError(f"--whole-body-stop must be > 0 and finite, got {args.whole_body_stop}")
    rho = tracking.Penalties(args.rho_c, args.rho_m, args.rho_f, args.scale)
    seq, robot, dt, height = tracking.scenario(args.scenario)
    levels = tracking.build_levels(seq, robot, dt, not args.no_feasibility, height, name=args.scenario)
    print(f"locomo admm {args.scenario}: {levels.centroidal.T} knots of {dt} s, {robot}, {args.iterations} "
          f"iterations, ρ = ({args.rho_c:g}, {args.rho_m:g}, {args.rho_f:g}) × {args.scale:g}"
          f"{', adaptive' if args.adaptive else ''}, dual init {args.dual_init}"
          f"{', plain centroidal model' if args.no_defect_correction else ''}"
          f"{', constrained final motion' if args.constrained else ''}", flush=True)
    header = admm.summary_table([]).splitlines()[0]
    printed = [False]

    def show(entry):
        if not printed[0]:
            print(header)
            printed[0] = True
        print(admm.summary_table([entry]).splitlines()[1], flush=True)

    result = admm.solve(levels, args.iterations, rho, args.dual_init, args.adaptive,
                        whole_body_iter=args.whole_body_iter, callback=show, whole_body_stop=args.whole_body_stop,
                        constrained=args.constrained, constrained_iter=args.constrained_iter,
                        constrained_iterations=args.constrained_iterations,
                        defect_correction=not args.no_defect_correction)
    one, fin = result.one_way, result.final
    summary = {
        "scenario": args.scenario, "robot": robot, "dt": dt, "knots": levels.centroidal.T,
        "iterations": result.iterations, "rho": [args.rho_c, args.rho_m, args.rho_f], "scale": args.scale,
        "adaptive": bool(args.adaptive), "dual_init": args.dual_init, "feasibility": not args.no_feasibility,
        "defect_correction": not args.no_defect_correction,
        "total_time_s": result.total_time,
        "one_way": {"com_m": one["com"], "momentum_rel": one["momentum"], "force_N": one["force"]},
        "final": {"com_m": fin["com"], "momentum_rel": fin["momentum"], "force_N": fin["force"]},
        "residual_history": result.residual_history,
    }
    if result.constrained is not None:
        un = result.unconstrained
        summary["constrained"] = result.constrained
        summary["unconstrained_final"] = {"com_m": un["com"], "momentum_rel": un["momentum"], "force_N": un["force"],
                                          **un["limits"]}
    _, us_c = result.centroidal
    from locomo.scenarios import centroidal as centroidal_scenarios
    boxes = centroidal_scenarios.SEQUENCES[args.scenario][3] if args.scenario in centroidal_scenarios.SEQUENCES else None
    arrays = tracking.result_arrays(levels, boxes)   # both levels, viewer kind `admm` (docs/viewer.md)
    h = result.residual_history
    arrays.update({
        "centroidal_us": list(us_c),
        "com_centroidal": result.phi_c.com, "com_whole_body": result.phi_l.com,
        "momentum_centroidal": result.phi_c.momentum, "momentum_whole_body": result.phi_l.momentum,
        "com_error_per_knot": fin["com_per_knot"], "momentum_error_per_knot": fin["momentum_per_knot"],
        "one_way_com_error_per_knot": one["com_per_knot"],
        "one_way_momentum_error_per_knot": one["momentum_per_knot"],
        "history_com": np.array([e["com"] for e in h]),
        "history_momentum": np.array([e["momentum"] for e in h]),
        "history_dual": np.array([e["dual"] for e in h]),
        # the viewer's convergence plot (admm_*: one value per iteration)
        "admm_com_residual": np.array([e["com"] for e in h]),
        "admm_momentum_residual": np.array([e["momentum"] for e in h]),
        "admm_primal_residual": np.array([np.linalg.norm(e["primal"]) for e in h]),
        "admm_dual_residual": np.array([e["dual"] for e in h]),
    })
    name = f"admm_{args.scenario}"
    npz = save_results(args.out, name, arrays, summary)
    print(f"one way: CoM {1e3 * one['com']:.1f} mm, momentum {1e2 * one['momentum']:.2f} %; after "
          f"{result.iterations} iterations: CoM {1e3 * fin['com']:.1f} mm, momentum {1e2 * fin['momentum']:.2f} % "
          f"({result.total_time:.1f} s)")
    if result.constrained is not None:
        c = result.constrained
        print(f"constrained final motion (SolverCSQP {c['status']}, {c['iterations']} iterations, {c['time']:.1f} s): "
              f"gaps {c['gaps']:.1e}, max |τ|/limit {c['max_torque_ratio']:.4f}, friction excess "
              f"{c['max_friction_excess']:.1e} N, CoP ratio {c['max_cop_ratio']:.3f}")
    if not args.no_plots:
        for p in admm.plot(result, args.out, name):
            print(f"wrote {p}")
    print(f"wrote {npz[:-4]}.npz and .json")
    return 0
