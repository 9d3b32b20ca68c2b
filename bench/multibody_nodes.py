"""Per-node calc + calcDiff of the contact dynamics (Euler-integrated, with the gait costs) for ANYmal
with 4 point contacts and Talos with 2 surface contacts, at 1 thread, next to Pinocchio's
computeABADerivatives for the same robot, measured in the same run (all called from Python in a loop,
so all carry the same small call overhead; they alternate within every repeat)."""
import datetime
import os
import sys
import time

# before numpy loads: its idle OpenBLAS threads would spin on the cores the solvers' OpenMP uses
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
import pinocchio

sys.path.insert(0, os.path.dirname(__file__))
import locomo  # noqa: E402
from common import machine  # noqa: E402
from locomo import gaits, robots  # noqa: E402


def best_per_call(fns, calls=2000, repeats=7):
    """Best time per call of each function; they alternate within every repeat, so a busy spell of the
    shared machine hits all of them alike."""
    best = [float("inf")] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            for _ in range(calls):
                fn()
            best[i] = min(best[i], (time.perf_counter() - t0) / calls)
    return best


def pinocchio_model(robot_name):
    """The same robot as a Python Pinocchio model, from example-robot-data's loader."""
    import example_robot_data

    return example_robot_data.load(robot_name).model


def row(robot_name, builder):
    x0 = builder.x_default
    node = builder.support_node(1e-2, builder.feet)  # all feet in contact, gait costs
    data = node.createData()
    x = x0.copy()
    u = node.quasi_static(data, x)
    # the same contact dynamics without any cost, Euler-integrated
    contacts = locomo.ContactSet(builder.state, builder.nu)
    for foot in builder.feet:
        contacts.add(foot, builder.contact(foot))
    bare = locomo.IntegratedActionModelEuler(
        locomo.DifferentialActionModelContactFwdDynamics(builder.state, builder.actuation, contacts), 1e-2)
    bare_data = bare.createData()
    model = pinocchio_model(robot_name)
    pdata = model.createData()
    q, v, tau = x0[: model.nq], np.zeros(model.nv), np.zeros(model.nv)
    node_time, bare_time, aba_time = best_per_call([
        lambda: (node.calc(data, x, u), node.calcDiff(data, x, u)),
        lambda: (bare.calc(bare_data, x, u), bare.calcDiff(bare_data, x, u)),
        lambda: pinocchio.computeABADerivatives(model, pdata, q, v, tau)])
    return robot_name, len(builder.feet), node_time, bare_time, aba_time


def main():
    rows = [row("anymal", gaits.QuadrupedGait(robots.load("anymal"))),
            row("talos", gaits.BipedGait(robots.load("talos")))]
    print(f"Node calc + calcDiff vs computeABADerivatives, 1 thread — {datetime.date.today()}, {machine()}\n")
    print("| robot | contacts | gait node (µs) | dynamics-only node (µs) | computeABADerivatives (µs) | "
          "ratio gait / ABA | ratio dynamics / ABA |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name, nc, t_node, t_bare, t_aba in rows:
        kind = "3D" if name == "anymal" else "6D"
        print(f"| {name} | {nc}×{kind} | {1e6 * t_node:.1f} | {1e6 * t_bare:.1f} | {1e6 * t_aba:.1f} | "
              f"{t_node / t_aba:.2f} | {t_bare / t_aba:.2f} |")
    print("\ngait node: contact dynamics + the gait's costs (friction cones, state/control regularization, state"
          " bounds), Euler; target: ratio ≤ 2")


if __name__ == "__main__":
    main()
