"""Every legged scenario × every controller executed in MuJoCo (`locomo.sim`): the README's table.

Each scenario is solved with FDDP as `locomo solve` does, then simulated for the plan + 1 s under
open-loop torques, u* + joint PD, the Riccati policy and MPC. Writes results/sim_table.{npz,json} and
prints the markdown table. `make sim-table` runs it (a few minutes on one core).
"""
import argparse
import os
import sys

import numpy as np

from locomo import results
from locomo.scenarios import legged
from locomo.sim import plan as sim_plan, run as sim_run

CONTROLLERS = ("open-loop", "pd", "riccati", "mpc")


def cell(s):
    if s["fell"]:
        return f"fell ({s['fell_reason']}, {s['fell_time_s']:.2f} s)"
    return "stands"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", nargs="*", default=sorted(legged.SCENARIOS))
    p.add_argument("--controllers", nargs="*", default=list(CONTROLLERS))
    p.add_argument("--after", type=float, default=1.0, help="seconds simulated after the plan")
    p.add_argument("--out", default="results")
    args = p.parse_args(argv)
    rows = []
    for name in args.scenarios:
        plan = sim_plan.solve_scenario(name)
        for controller in args.controllers:
            _, s = sim_run.simulate(plan, controller, plan.duration + args.after)
            s["plan_status"] = plan.solver.status
            rows.append(s)
            print(f"{name:16s} {controller:9s} {cell(s):28s} final {100 * s['final_base_error_m']:6.1f} cm  "
                  f"max {100 * s['max_base_error_m']:6.1f} cm  slip {100 * s['max_slip_m']:5.1f} cm  "
                  f"|τ|/lim {s['max_torque_ratio']:5.2f}  "
                  + (f"tick {s['mpc_solve_ms_median']:.1f} / {s['mpc_solve_ms_max']:.1f} ms"
                     if "mpc_solve_ms_median" in s else ""), flush=True)
    header = ("| scenario | controller | result (plan + 1 s) | final base error (cm) | max base error (cm) "
              "| max slip (cm) | max |τ|/limit | max friction ratio | MPC tick ms (median / max) | real-time factor |")
    lines = [header, "|---|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for s in rows:
        tick = (f"{s['mpc_solve_ms_median']:.1f} / {s['mpc_solve_ms_max']:.1f}"
                if "mpc_solve_ms_median" in s else "")
        lines.append(f"| {s['scenario']} | {s['controller']} | {cell(s)} | {100 * s['final_base_error_m']:.1f} | "
                     f"{100 * s['max_base_error_m']:.1f} | {100 * s['max_slip_m']:.1f} | "
                     f"{s['max_torque_ratio']:.2f} | {s['max_friction_ratio']:.2f} | {tick} | "
                     f"{s['real_time_factor']:.2f} |")
    table = "\n".join(lines)
    print()
    print(table)
    keys = ("final_base_error_m", "max_base_error_m", "max_slip_m", "max_torque_ratio", "max_friction_ratio")
    arrays = {"xs": np.zeros((0,)), **{k: np.array([s[k] for s in rows]) for k in keys},
              "fell": np.array([s["fell"] for s in rows])}
    results.save(args.out, "sim_table", arrays, {"rows": rows, "table": table})
    return 0


if __name__ == "__main__":
    sys.exit(main())
