"""Every legged scenario × every controller executed in MuJoCo (`locomo.sim`): the README's table.

Each scenario is solved with FDDP as `locomo solve` does, then simulated for the plan + 1 s under
open-loop torques, u* + joint PD, the Riccati policy and MPC; and solved with its hard constraints
(`locomo solve --constrained`: SolverCSQP), simulated under MPC (CSQP on the same constraints). Writes
results/sim_table.{npz,json} and prints the markdown table. `make sim-table` runs it (~15 min).
"""
import argparse
import sys

import numpy as np

from locomo import results
from locomo.scenarios import legged
from locomo.sim import plan as sim_plan, run as sim_run

CONTROLLERS = ("open-loop", "pd", "riccati", "mpc")


def cell(s):
    if s["fell"]:
        return f"fell at {s['fell_time_s']:.2f} s ({s['fell_reason']})"
    return f"stands, {100 * s['final_base_error_m']:.1f} cm"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", nargs="*", default=sorted(legged.SCENARIOS))
    p.add_argument("--after", type=float, default=1.0, help="seconds simulated after the plan")
    p.add_argument("--out", default="results")
    p.add_argument("--no-constrained", action="store_true", help="skip the constrained plans (CSQP, CSQP MPC)")
    args = p.parse_args(argv)
    rows, table_rows = [], []
    for name in args.scenarios:
        cells = {}
        for constrained in (False,) if args.no_constrained else (False, True):
            plan = sim_plan.solve_scenario(name, constrained=constrained)
            for controller in (("mpc",) if constrained else CONTROLLERS):
                _, s = sim_run.simulate(plan, controller, plan.duration + args.after)
                s["plan_status"] = plan.solver.status
                s["constrained"] = constrained
                rows.append(s)
                cells[(controller, constrained)] = s
                print(f"{name:16s} {controller:9s} {'csqp' if constrained else 'fddp'} {cell(s):34s} "
                      f"max {100 * s['max_base_error_m']:6.1f} cm  slip {100 * s['max_slip_m']:5.1f} cm  "
                      f"|τ|/lim {s['max_torque_ratio']:6.2f} sat {s['saturated_fraction']:.2f}  "
                      + (f"tick cpu {s['mpc_cpu_ms_median']:.1f} / {s['mpc_cpu_ms_max']:.1f} ms, wall "
                         f"{s['mpc_solve_ms_median']:.1f}, build {s['mpc_build_ms_median']:.1f}"
                         if "mpc_solve_ms_median" in s else "")
                      + (f", policy |τ|/lim before saturation {s['mpc_policy_max_torque_ratio']:.2f}, plan "
                         f"{plan.solver.status}" if constrained else ""), flush=True)
        m = cells[("mpc", False)]
        b = cells.get(("mpc", True))
        na = {"max_torque_ratio": float("nan"), "max_slip_m": float("nan"), "mpc_cpu_ms_median": float("nan"),
              "mpc_cpu_ms_max": float("nan")}
        b_ = b or na
        table_rows.append(
            f"| {name} | " + " | ".join(cell(cells[(c, False)]) for c in CONTROLLERS) +
            f" | {cell(b) if b else 'not run'} | "
            f"{m['mpc_cpu_ms_median']:.1f} / {m['mpc_cpu_ms_max']:.1f} | "
            f"{b_['mpc_cpu_ms_median']:.1f} / {b_['mpc_cpu_ms_max']:.1f} | "
            f"{m['max_torque_ratio']:.2f} / {b_['max_torque_ratio']:.2f} | "
            f"{100 * m['max_slip_m']:.1f} / {100 * b_['max_slip_m']:.1f} |")
    header = ("| scenario | open-loop | u* + joint PD | Riccati policy | MPC | constrained plan, constrained MPC "
              "| MPC tick CPU ms (median / max) | constrained MPC tick CPU ms | MPC max \\|τ\\|/limit "
              "(plan / constrained) | MPC max slip cm (plan / constrained) |")
    table = "\n".join([header, "|---|---|---|---|---|---|---:|---:|---:|---:|"] + table_rows)
    print()
    print(table)
    keys = ("final_base_error_m", "max_base_error_m", "max_slip_m", "max_torque_ratio", "max_friction_ratio")
    arrays = {"xs": np.zeros((0,)), **{k: np.array([s[k] for s in rows]) for k in keys},
              "fell": np.array([s["fell"] for s in rows])}
    results.save(args.out, "sim_table", arrays, {"rows": rows, "table": table})
    return 0


if __name__ == "__main__":
    sys.exit(main())
