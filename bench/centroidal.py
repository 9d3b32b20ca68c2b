"""Centroidal stairs plan (issue 17): Talos climbs six 10-cm stairs, 25 s at dt = 0.05 s (500 nodes),
solved by locomo's FDDP on one thread, and the same problem by IPOPT through CasADi as a reference
(the CasADi problem is read from the C++ nodes' costs: same dynamics, same terms, same weights).

    python bench/centroidal.py [--no-feasibility] [--repeats 5] [--json results/bench_centroidal.json]
"""
import argparse
import json
import os
import sys
import time

# before numpy loads: its idle OpenBLAS threads would spin on the cores the solver uses
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
import locomo  # noqa: E402
from common import machine  # noqa: E402
from locomo import centroidal  # noqa: E402
from locomo.scenarios import centroidal as scenarios  # noqa: E402


def fddp(plan, repeats, th_stop, max_iter=200):
    """(solver of the last run, wall times of every run from the same warm start)."""
    xs, us = plan.warm_start()
    times = []
    for _ in range(repeats):
        solver = locomo.SolverFDDP(plan.problem)
        solver.th_stop = th_stop
        t0 = time.perf_counter()
        solver.solve(xs, us, max_iter)
        times.append(time.perf_counter() - t0)
    return solver, times


def casadi_term(ca, term, x, u, contacts):
    """The cost weight · a(r(x, u)) of one C++ cost term as a CasADi expression."""
    res, act, w = term.residual, term.activation, term.weight
    if isinstance(res, locomo.ResidualState):
        r = x - res.reference
    elif isinstance(res, locomo.ResidualControl):
        r = u - res.reference
    elif isinstance(res, locomo.ResidualCoMInContactFrame):
        c = contacts.contacts[contacts.frames.index(res.frame)]
        r = ca.mtimes(c.rotation.T, x[:3] - c.position)
    elif isinstance(res, locomo.ResidualContactForceLinear):
        o = contacts.offset(res.frame)
        r = ca.mtimes(res.A, u[o:o + res.A.shape[1]])
    else:
        raise TypeError(f"no CasADi translation of {type(res).__name__} (cost '{term.name}')")
    if isinstance(act, locomo.ActivationWeightedQuadratic):
        return w * 0.5 * ca.sum1(act.weights * r ** 2)
    if isinstance(act, locomo.ActivationQuadratic):
        return w * 0.5 * ca.sumsqr(r)
    if isinstance(act, locomo.ActivationQuadraticBarrier):
        lb, ub = act.lb, act.ub
        return w * 0.5 * (ca.sumsqr(ca.fmin(r - lb, 0)) + ca.sumsqr(ca.fmax(r - ub, 0)))
    if isinstance(act, locomo.ActivationGMMNegLogDensity):
        terms = []
        for wi, mi, S in zip(act.weights, act.means, act.covariances):
            P = np.linalg.inv(S)
            d = r - mi
            terms.append(np.log(wi) - 0.5 * (3 * np.log(2 * np.pi) + np.linalg.slogdet(S)[1])
                         - 0.5 * ca.mtimes(d.T, ca.mtimes(P, d)))
        return -w * ca.logsumexp(ca.vertcat(*terms))
    raise TypeError(f"no CasADi translation of {type(act).__name__} (cost '{term.name}')")


def node_cost(ca, model, x, u):
    costs = model.costs
    return sum(casadi_term(ca, costs[name], x, u, model.contacts) for name in costs.names if costs[name].active)


def dynamics(ca, model, x, u):
    """The symplectic Euler step of ActionModelCentroidal, as CasADi expressions."""
    c, cd, L = x[:3], x[3:6], x[6:]
    force, torque = ca.DM.zeros(3), ca.DM.zeros(3)
    for k in model.contacts.contacts:
        o = model.contacts.offset(k.frame)
        f = u[o:o + 3]
        force = force + f
        torque = torque + ca.cross(k.position - c, f)
        if k.dim == 6:
            torque = torque + u[o + 3:o + 6]
    cd_next = cd + model.dt * (force / model.mass + model.gravity)
    return ca.vertcat(c + model.dt * cd_next, cd_next, L + model.dt * torque)


def ipopt(plan, tol=1e-10):
    import casadi as ca

    p = plan.problem
    xs0, us0 = plan.warm_start()
    X = [ca.MX.sym(f"x{t}", 9) for t in range(p.T + 1)]
    U = [ca.MX.sym(f"u{t}", m.nu) for t, m in enumerate(p.running_models)]
    cost, g = 0, [X[0] - p.x0]
    for t, m in enumerate(p.running_models):
        cost = cost + m.dt * node_cost(ca, m, X[t], U[t])
        g.append(X[t + 1] - dynamics(ca, m, X[t], U[t]))
    cost = cost + node_cost(ca, p.terminal_model, X[-1], ca.DM.zeros(p.terminal_model.nu))
    z = ca.vertcat(*X, *U)
    nlp = {"x": z, "f": cost, "g": ca.vertcat(*g)}
    solver = ca.nlpsol("centroidal", "ipopt", nlp, {
        "ipopt.tol": tol, "ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": 3000})
    z0 = np.concatenate([np.asarray(x) for x in xs0] + [np.asarray(u) for u in us0])
    ng = 9 * (p.T + 1)
    t0 = time.perf_counter()
    sol = solver(x0=z0, lbg=np.zeros(ng), ubg=np.zeros(ng))
    wall = time.perf_counter() - t0
    zs = np.asarray(sol["x"]).ravel()
    xs = zs[:9 * (p.T + 1)].reshape(p.T + 1, 9)
    us, o = [], 9 * (p.T + 1)
    for m in p.running_models:
        us.append(zs[o:o + m.nu])
        o += m.nu
    stats = solver.stats()
    return {"cost": float(sol["f"]), "xs": xs, "us": us, "wall_s": wall, "iterations": int(stats["iter_count"]),
            "status": stats["return_status"], "success": bool(stats["success"])}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-feasibility", action="store_true")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--th-stop", type=float, default=1e-17,
                    help="FDDP's stopping threshold (default 1e-17: IPOPT's optimum to < 1e-5; 1e-9 is the "
                         "solver's default)")
    ap.add_argument("--no-ipopt", action="store_true")
    ap.add_argument("--json", default=None, help="write the measurements to this file")
    args = ap.parse_args(argv)

    plan = centroidal.build(scenarios.stairs_sequence(), scenarios.ROBOT, 0.05,
                            with_feasibility=not args.no_feasibility)
    plan.problem.nthreads = 1
    solver, times = fddp(plan, args.repeats, args.th_stop)
    xs, us = np.array(solver.xs), list(solver.us)
    out = {"machine": machine(), "nodes": plan.T, "duration_s": plan.T * plan.dt,
           "feasibility": not args.no_feasibility,
           "fddp": {"th_stop": args.th_stop, "status": solver.status, "iterations": solver.iter, "cost": solver.cost,
                    "best_s": min(times), "median_s": float(np.median(times)), "times_s": times,
                    "ms_per_iteration": 1e3 * min(times) / max(solver.iter, 1), "gaps": solver.gap_norm,
                    "phase_times_s": dict(solver.timings)},
           "max_friction_ratio": plan.max_friction_ratio(us), "min_log_density": plan.min_log_density(list(xs)),
           "dynamics_residual": plan.dynamics_residual(list(xs), us)}
    print(f"{plan.T} nodes ({plan.T * plan.dt:.1f} s), feasibility {'on' if out['feasibility'] else 'off'}: FDDP "
          f"{solver.status} in {solver.iter} iterations, cost {solver.cost:.10g}, best {min(times):.3f} s, "
          f"median {np.median(times):.3f} s ({out['fddp']['ms_per_iteration']:.2f} ms/iteration), "
          f"max friction ratio {out['max_friction_ratio']:.4f}, min log-density {out['min_log_density']:.3f}")
    if not args.no_ipopt:
        ref = ipopt(plan)
        scale_x = max(1.0, np.max(np.abs(ref["xs"])))
        out["ipopt"] = {k: ref[k] for k in ("cost", "wall_s", "iterations", "status", "success")}
        out["ipopt"]["cost_relative_difference"] = abs(solver.cost - ref["cost"]) / abs(ref["cost"])
        out["ipopt"]["max_state_difference"] = float(np.max(np.abs(xs - ref["xs"])))
        out["ipopt"]["max_state_relative_difference"] = out["ipopt"]["max_state_difference"] / scale_x
        out["ipopt"]["max_force_difference_N"] = float(max(np.max(np.abs(a - b)) for a, b in zip(us, ref["us"])
                                                          if a.size))
        out["ipopt"]["max_force_relative_difference"] = out["ipopt"]["max_force_difference_N"] / max(
            np.max(np.abs(u)) for u in ref["us"] if u.size)
        out["ipopt"]["time_ratio"] = ref["wall_s"] / min(times)
        print(f"IPOPT (CasADi) {ref['status']} in {ref['iterations']} iterations, cost {ref['cost']:.10g} "
              f"(relative difference {out['ipopt']['cost_relative_difference']:.2e}), "
              f"max |Δx| {out['ipopt']['max_state_difference']:.2e} "
              f"({out['ipopt']['max_state_relative_difference']:.1e} of max |x|), max |Δf| "
              f"{out['ipopt']['max_force_difference_N']:.2e} N ({out['ipopt']['max_force_relative_difference']:.1e} "
              f"of max |f|), {ref['wall_s']:.2f} s = "
              f"{out['ipopt']['time_ratio']:.1f}× FDDP")
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
