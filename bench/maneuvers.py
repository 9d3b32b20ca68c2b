"""The dynamic maneuvers of issue 19 at full size: solve time, iterations and the checks, one table.

Every maneuver starts from the trivial warm start (x0 everywhere; quasi-static torques with contacts,
zero torques in free fall) and is solved by FDDP, through its continuation stages if it has any
(iterations and times summed over the stages). Columns: converged, iterations, time, peak torque (N m)
and / effort limit, minimum friction margin (μ f_z − ‖f_t‖) / m g, landing or footstep error, box
clearance, unwrapped turn and orientation error, angular momentum drift in flight (the plan, and the
plan's torques re-simulated by RK4 at dt / 50), and how far that re-simulated flight ends from the plan.
Strides: peak normal force and knee torque, arms free vs locked.
The astronaut is also built in Crocoddyl (zero gravity too; without its angular-momentum term, which
Crocoddyl's free dynamics can't evaluate): same cost at the same trajectory, time per iteration.
--momentum-study: the flips' and box jumps' plan L drift under other flight discretizations.

--simulate: also execute the contact maneuvers in MuJoCo (maneuvers.simulate) under each of --controllers
(default riccati,riccati-stance).

Usage: python bench/maneuvers.py [--only name,name] [--no-crocoddyl] [--simulate [--controllers a,b]]
       [--out FILE.json]
"""
import argparse
import datetime
import json
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# one OpenMP thread: Crocoddyl's threads, oversubscribed on a loaded machine, made its FDDP iterations
# 10-20x slower (2.9 s per iteration instead of 0.18 s); the comparison is 1 thread against 1
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from common import best_time, machine  # noqa: E402

import locomo  # noqa: E402
from locomo.scenarios import maneuvers as M  # noqa: E402
from locomo.sim import controllers as sim_controllers  # noqa: E402
from locomo.sim import run as sim_run  # noqa: E402


def maneuvers():
    return {
        "anymal_jump_obstacle": lambda: M.jump_obstacle("anymal", **M.ANYMAL_JUMP_OBSTACLE),
        "talos_legs_jump_obstacle": lambda: M.jump_obstacle("talos_legs", **M.TALOS_LEGS_JUMP_OBSTACLE),
        "talos_astronaut": lambda: M.astronaut("talos", **M.TALOS_ASTRONAUT),
        **{f"talos_stride_{cm}{suffix}": (lambda cm=cm, arms=arms: M.stride(cm / 100, arms, **M.TALOS_STRIDE))
           for cm in (80, 90, 100) for arms, suffix in (("free", ""), ("locked", "_arms_locked"))},
        "solo12_backflip": lambda: M.flip("solo12", **M.SOLO12_BACKFLIP),
        "biped_front_flip": lambda: M.flip("talos_legs", **M.TALOS_LEGS_FRONT_FLIP),
    }


def run(name, build):
    maneuver = build()
    t0 = time.perf_counter()
    solver, log = M.solve_maneuver(maneuver)
    wall = time.perf_counter() - t0
    row = {"name": name, "nodes": maneuver.problem.T, "stages": [list(s) for s in log],
           "iterations_total": sum(s[1] for s in log), "time_s": wall}
    row.update(M.metrics(maneuver, solver))
    if name.startswith("talos_stride"):
        row["peak_knee_torque"] = M.knee_torques(maneuver, solver)
    return row, maneuver, solver


def fmt(v, spec=".3g"):
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return format(v, spec)


def table(rows):
    head = ("| maneuver | nodes | converged | iterations | time (s) | peak τ (N m) | τ / limit | v / limit "
            "| friction margin | landing err (mm) | clearance (cm) | turned (°) | orient. err (°) | L drift plan "
            "| L drift RK4 | Σ local orient. err (°) | open-loop orient. err (°) |")
    lines = [head, "|" + "---|" * 17]
    for r in rows:
        landing = r.get("landing_error", r.get("footstep_error"))
        lines.append("| " + " | ".join([
            r["name"], str(r["nodes"]), fmt(r["converged"] and all(s[0] == "converged" for s in r["stages"][-1:])),
            str(r["iterations_total"]) + (f" ({len(r['stages'])} stages)" if len(r["stages"]) > 1 else ""),
            fmt(r["time_s"]), fmt(r.get("peak_torque")), fmt(r.get("peak_torque_over_limit")),
            fmt(r.get("peak_joint_velocity_over_limit")), fmt(r.get("min_friction_margin")),
            fmt(None if landing is None else 1e3 * landing),
            fmt(None if "box_clearance" not in r else 100 * r["box_clearance"]), fmt(r.get("turned_deg"), ".1f"),
            fmt(r.get("rotation_error_deg")), fmt(r.get("flight_angular_momentum_plan_drift")),
            fmt(r.get("flight_angular_momentum_rollout_drift")), fmt(r.get("flight_local_orientation_error_deg")),
            fmt(r.get("flight_open_loop_orientation_error_deg"))]) +
            " |")
    strides = {r["name"]: r for r in rows if r["name"].startswith("talos_stride")}
    if strides:
        lines += ["", "| step | peak normal force, arms free (N) | arms locked (N) | peak knee torque, free (N m) "
                      "| locked (N m) |", "|---|---|---|---|---|"]
        for cm in (80, 90, 100):
            free, locked = strides.get(f"talos_stride_{cm}"), strides.get(f"talos_stride_{cm}_arms_locked")
            if free and locked:
                lines.append(f"| {cm} cm | {free['peak_normal_force']:.0f} | {locked['peak_normal_force']:.0f} | "
                             f"{free['peak_knee_torque']:.0f} | {locked['peak_knee_torque']:.0f} |")
    return "\n".join(lines)


# ------------------------------------------------------------------------------ Crocoddyl's astronaut
def crocoddyl_astronaut(maneuver, momentum_weight=M.TALOS_ASTRONAUT_WEIGHTS["momentum"]):
    """The astronaut's final problem built term by term in Crocoddyl (same robot files and rotor
    parameters through example-robot-data, same weights, bounds, references)."""
    import crocoddyl
    import example_robot_data

    rmodel = example_robot_data.load("talos").model
    rmodel.gravity.linear = np.asarray(maneuver.builder.robot.gravity, dtype=float)  # zero: the astronaut's
    state = crocoddyl.StateMultibody(rmodel)
    actuation = crocoddyl.ActuationModelFloatingBase(state)
    nu = actuation.nu
    ours = maneuver.problem
    lb, ub = locomo.state_limit_bounds(maneuver.builder.state)
    limit = np.asarray(maneuver.builder.robot.effort_limit)[6:]
    frame = rmodel.getFrameId(maneuver.base_frame)

    # the references of each node, from the same formulas as maneuvers.astronaut
    knots, dt = ours.T, maneuver.dt
    T = knots * dt
    total = maneuver.yaw_target
    angle = lambda t: total * (t / T - np.sin(2 * np.pi * t / T) / (2 * np.pi))
    rate = lambda t: total / T * (1 - np.cos(2 * np.pi * t / T))
    x0 = maneuver.init_xs[0]
    nq, nv = rmodel.nq, rmodel.nv
    weights = np.array([0.0] * 6 + [1.0] * (nv - 6) + [0.0] * 3 + [1.0] * 3 + [1.0] * (nv - 6))
    big = 1e10  # Crocoddyl's bounds take no infinities
    lb_c, ub_c = np.where(np.isfinite(lb), lb, -big), np.where(np.isfinite(ub), ub, big)

    def model(a, r, terminal):
        costs = crocoddyl.CostModelSum(state, nu)
        costs.addCost("baseRotation", crocoddyl.CostModelResidual(
            state, crocoddyl.ResidualModelFrameRotation(state, frame, M._rotation_z(a), nu)),
            M.TALOS_ASTRONAUT_WEIGHTS["rotation"] * (1e3 if terminal else 1.0))
        ref = x0.copy()
        ref[nq + 5] = r
        costs.addCost("stateReg", crocoddyl.CostModelResidual(
            state, crocoddyl.ActivationModelWeightedQuad(weights), crocoddyl.ResidualModelState(state, ref, nu)),
            1e-1 * (1e4 if terminal else 1.0))
        if momentum_weight > 0:  # (Crocoddyl's free dynamics don't compute h_g: this term reads 0 there)
            costs.addCost("angularMomentum", crocoddyl.CostModelResidual(
                state, crocoddyl.ActivationModelWeightedQuad(np.array([0.0, 0, 0, 1, 1, 1])),
                crocoddyl.ResidualModelCentroidalMomentum(state, np.zeros(6), nu)), momentum_weight)
        costs.addCost("stateBounds", crocoddyl.CostModelResidual(
            state, crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(lb_c, ub_c)),
            crocoddyl.ResidualModelState(state, state.zero(), nu)), 1e3)
        if not terminal:
            costs.addCost("ctrlReg", crocoddyl.CostModelResidual(state, crocoddyl.ResidualModelControl(state, nu)),
                          1e-3)
            costs.addCost("torqueLimit", crocoddyl.CostModelResidual(
                state, crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(-limit, limit)),
                crocoddyl.ResidualModelControl(state, nu)), M.TALOS_ASTRONAUT_WEIGHTS["torque"])
        dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(state, actuation, costs)
        return crocoddyl.IntegratedActionModelEuler(dam, dt)

    running = [model(angle(k * dt), rate(k * dt), False) for k in range(knots)]
    problem = crocoddyl.ShootingProblem(x0, running, model(total, 0.0, True))
    return crocoddyl, problem


def compare_astronaut(maneuver, solver, iterations=5):
    """The astronaut's final problem without the angular-momentum term (Crocoddyl's free dynamics
    leave the centroidal momentum uncomputed: its residual reads 0 there), in both libraries: the cost
    at the solved trajectory, and the time per iteration of both FDDPs from the trivial warm start
    (x0, zero torques), the same number of iterations, one thread each."""
    crocoddyl, problem = crocoddyl_astronaut(maneuver, momentum_weight=0.0)
    problem.nthreads = 1  # (its OpenMP threads, oversubscribed on a loaded machine, made iterations 10× slower)
    ours_problem = M.astronaut("talos", **M.TALOS_ASTRONAUT, momentum_weight=0.0).problem
    ours_problem.nthreads = 1
    xs, us = [np.asarray(x) for x in solver.xs], [np.asarray(u) for u in solver.us]
    ours_cost = ours_problem.calc(xs, us)
    theirs_cost = problem.calc(xs, us)
    def derivatives(problem):
        problem.calc(xs, us)
        problem.calcDiff(xs, us)

    t_derivatives = [best_time(lambda: derivatives(ours_problem), 3), best_time(lambda: derivatives(problem), 3)]
    x0s, u0s = list(maneuver.init_xs), list(maneuver.init_us)
    ours = locomo.SolverFDDP(ours_problem)
    t0 = time.perf_counter()
    ours.solve(x0s, u0s, iterations)
    t_ours = (time.perf_counter() - t0) / max(ours.iter, 1)
    theirs = crocoddyl.SolverFDDP(problem)
    t0 = time.perf_counter()
    theirs.solve(x0s, u0s, iterations, False)
    t_theirs = (time.perf_counter() - t0) / max(theirs.iter, 1)
    return {"cost_locomo": ours_cost, "cost_crocoddyl": theirs_cost,
            "cost_relative_difference": abs(ours_cost - theirs_cost) / abs(theirs_cost),
            "iterations": [ours.iter, theirs.iter], "ms_per_iteration_locomo": 1e3 * t_ours,
            "ms_per_iteration_crocoddyl": 1e3 * t_theirs, "ratio": t_ours / t_theirs,
            "cost_after_iterations": [ours.cost, theirs.cost],
            "ms_calc_and_calc_diff": [1e3 * t for t in t_derivatives]}


def mujoco_table(rows):
    lines = ["| maneuver | controller | executes | stopped (s of plan s) | flip-aware | landed | why not "
             "| max orient. err vs plan (°) | final foot err (cm) | max τ / limit asked |", "|" + "---|" * 10]
    for r in rows:
        for controller, s in r.get("mujoco", {}).items():
            if "error" in s:
                lines.append(f"| {r['name']} | {controller} | not simulated: {s['error']} |" + " |" * 7)
                continue
            stopped = (f"{s['fell_reason']} at {s['fell_time_s']:.2f}" if s["fell"] else "no") + \
                f" ({s['plan_duration_s']:.2f})"
            lines.append(f"| {r['name']} | {controller} | {fmt(s['executes'])} | {stopped} | "
                         f"{fmt(s['flip_aware'])} | {fmt(s['landed'])} | {s['landing_reason'] or '–'} | "
                         f"{s['max_orientation_error_deg']:.1f} | {100 * s['final_foot_error_m']:.1f} | "
                         f"{s['max_torque_ratio']:.2f} |")
    return "\n".join(lines)


_SOLO12_OLD = dict(free_touchdown_velocity=False, flight_edge_substeps=1, joint_velocity_limit=None)
MOMENTUM_STUDY = {  # the flight's discretization and costs: what they do to the plan's L drift
    "biped_front_flip": [dict(flight_substeps=n, flight_edge_substeps=1) for n in (1, 2, 4, 6)] +
                        [dict(flight_substeps=1, flight_edge_substeps=10), dict(flight_substeps=8),
                         dict(flight_substeps=4, flight_edge_substeps=5, flight_edge_nodes=4), {}],
    "solo12_backflip": [_SOLO12_OLD, dict(_SOLO12_OLD, flight_substeps=2), dict(_SOLO12_OLD, flight_substeps=4),
                        dict(_SOLO12_OLD, free_touchdown_velocity=True),
                        dict(_SOLO12_OLD, free_touchdown_velocity=True, flight_edge_substeps=10),
                        dict(_SOLO12_OLD, free_touchdown_velocity=True, flight_edge_substeps=10,
                             joint_velocity_limit=30.0),
                        {}],
    # the box jumps: changes of the former (Euler) parameter sets, the last one the scenario's
    "talos_legs_jump_obstacle": [{}, dict(flight_integrator="rk4")] +
                                [dict(flight_integrator="rk4", flight_substeps=n) for n in (4, 8)] +
                                [dict(flight_integrator="rk4", flight_substeps=8, free_touchdown_velocity=True),
                                 M.TALOS_LEGS_JUMP_OBSTACLE],
    "anymal_jump_obstacle": [{}, dict(flight_integrator="rk4"), dict(flight_integrator="rk4", flight_substeps=2),
                             dict(M.ANYMAL_JUMP_OBSTACLE, box_gap=0.03, jump_length=0.9), M.ANYMAL_JUMP_OBSTACLE],
}
MOMENTUM_STUDY_BUILDERS = {
    "biped_front_flip": lambda **kw: M.flip("talos_legs", **dict(M.TALOS_LEGS_FRONT_FLIP, **kw)),
    "solo12_backflip": lambda **kw: M.flip("solo12", **dict(M.SOLO12_BACKFLIP, **kw)),
    "talos_legs_jump_obstacle": lambda **kw: M.jump_obstacle("talos_legs",
                                                             **dict(M.TALOS_LEGS_JUMP_OBSTACLE_EULER, **kw)),
    "anymal_jump_obstacle": lambda **kw: M.jump_obstacle("anymal", **dict(M.ANYMAL_JUMP_OBSTACLE_EULER, **kw)),
}


def momentum_study(names):
    lines = ["| maneuver | flight discretization | nodes | converged | iterations | time (s) | L drift plan "
             "| Σ local orient. err (°) | open-loop orient. err (°) | landing err (mm) | orient. err (°) "
             "| clearance (cm) |", "|" + "---|" * 12]
    for name in names:
        for kw in MOMENTUM_STUDY.get(name, []):
            row, maneuver, solver = run(name, lambda: MOMENTUM_STUDY_BUILDERS[name](**kw))
            what = ", ".join(f"{k.replace('flight_', '')} {v}" for k, v in kw.items()) or "the default"
            if kw is M.TALOS_LEGS_JUMP_OBSTACLE or kw is M.ANYMAL_JUMP_OBSTACLE:
                what = "the scenario's parameters"
            elif name.endswith("_jump_obstacle"):
                what = "former parameters" + (", " + what if kw else "")
            landing = row.get("landing_error", row.get("footstep_error"))
            lines.append(f"| {name} | {what} | {row['nodes']} | {fmt(row['converged'])} | {row['iterations_total']} | "
                         f"{row['time_s']:.1f} | {fmt(row.get('flight_angular_momentum_plan_drift'))} | "
                         f"{fmt(row.get('flight_local_orientation_error_deg'))} | "
                         f"{fmt(row.get('flight_open_loop_orientation_error_deg'))} | "
                         f"{fmt(None if landing is None else 1e3 * landing)} | {fmt(row.get('rotation_error_deg'))} | "
                         f"{fmt(None if 'box_clearance' not in row else 100 * row['box_clearance'])} |")
            print(lines[-1], flush=True)
            del maneuver, solver
    return "\n".join(lines)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", default="")
    p.add_argument("--no-crocoddyl", action="store_true")
    p.add_argument("--out", default="")
    p.add_argument("--simulate", action="store_true", help="also execute the contact maneuvers in MuJoCo")
    p.add_argument("--controllers", default="riccati,riccati-stance",
                   help="with --simulate: the controllers, comma-separated (locomo.sim's and MANEUVER_CONTROLLERS)")
    p.add_argument("--momentum-study", action="store_true",
                   help="only the flights' L drift at finer discretizations (flips, box jumps)")
    args = p.parse_args()
    todo = maneuvers()
    known = sim_run.CONTROLLER_NAMES + tuple(sim_controllers.MANEUVER_CONTROLLERS)
    controllers = [c for c in args.controllers.split(",") if c]
    if not controllers or any(c not in known for c in controllers):
        sys.exit(f"--controllers: {args.controllers!r}, known: {', '.join(known)}")
    if args.only:
        unknown = [n for n in args.only.split(",") if n not in todo]
        if unknown:
            sys.exit(f"unknown maneuvers: {', '.join(unknown)} (known: {', '.join(todo)})")
        todo = {n: todo[n] for n in args.only.split(",")}
    print(f"# maneuvers, {datetime.date.today()}, {machine()}, load {os.getloadavg()[0]:.1f}\n", flush=True)
    if args.momentum_study:
        print("\n" + momentum_study([n for n in todo if n in MOMENTUM_STUDY]))
        return
    rows, comparison = [], None
    for name, build in todo.items():
        row, maneuver, solver = run(name, build)
        rows.append(row)
        print(f"{name}: {row['stages']} {row['time_s']:.1f} s", flush=True)
        if name == "talos_astronaut" and not args.no_crocoddyl:
            comparison = compare_astronaut(maneuver, solver)
        if args.simulate and name != "talos_astronaut":
            row["mujoco"] = {}
            for controller in controllers:
                try:
                    row["mujoco"][controller] = M.simulate(maneuver, solver, controller)
                except ValueError as e:  # the arms-locked strides: a reduced model
                    row["mujoco"][controller] = {"error": str(e)}
                print(f"  MuJoCo ({controller}): {row['mujoco'][controller]}", flush=True)
        del maneuver, solver
    print()
    print(table(rows))
    if args.simulate:
        print("\n" + mujoco_table(rows))
    if comparison:
        c = comparison
        print(f"\nastronaut without the momentum term, vs Crocoddyl: cost at the same trajectory "
              f"{c['cost_locomo']:.10g} vs "
              f"{c['cost_crocoddyl']:.10g} (relative difference {c['cost_relative_difference']:.1e}); "
              f"FDDP from x0 and zero torques, {c['iterations']} iterations, 1 thread: "
              f"{c['ms_per_iteration_locomo']:.1f} vs {c['ms_per_iteration_crocoddyl']:.1f} ms/iteration "
              f"(ratio {c['ratio']:.2f}), costs then {c['cost_after_iterations'][0]:.10g} vs "
              f"{c['cost_after_iterations'][1]:.10g}; problem calc + calcDiff {c['ms_calc_and_calc_diff'][0]:.1f} vs "
              f"{c['ms_calc_and_calc_diff'][1]:.1f} ms")
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"rows": rows, "crocoddyl_astronaut": comparison}, f, indent=1, default=float)


if __name__ == "__main__":
    main()
