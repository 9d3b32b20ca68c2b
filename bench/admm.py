"""ADMM between the centroidal plan and the whole body (docs/admm.md): per scenario,

1. the one-way pipeline (centroidal plan, then the whole body tracking it) with and without the
   feasibility term in the plan: max CoM error (m) and momentum error (over its peak);
2. 10 ADMM iterations with fixed ρ: the mismatches at every knot, the total time and each subproblem's
   share and iterations, first vs later iterations (warm starts); the same without the whole body's
   discretization defects in the centroidal model (`defect_correction=False`, the plain model);
3. the constrained final motion (the limit barriers in the 10 iterations, then 3 iterations with the
   whole body under the hard constraints, SolverCSQP): its status, time, gaps, limit ratios and
   mismatch, against the last FDDP solution's;
4. iterations to tolerance (CoM ≤ 5 mm, momentum ≤ 2 % of its peak) for fixed ρ, the dual
   initialization Φ_d¹ ← Φ_c¹ and adaptive ρ (residual balancing), at most --max-iterations.

    python bench/admm.py [--scenarios talos_jump_forward talos_legs_walk_40cm] [--max-iterations 30] [--out F.json]
        [--skip-plain] [--skip-constrained] [--skip-tolerance]
"""
import argparse
import json
import time

import numpy as np

from locomo import admm, tracking

TOLERANCE = (5e-3, 2e-2, np.inf)


def levels(name, feasibility=True):
    seq, robot, dt, height = tracking.scenario(name)
    return tracking.build_levels(seq, robot, dt, feasibility, height, name=name)


def one_way(name):
    out = {}
    for feas in (True, False):
        lv = levels(name, feas)
        _, _, m, t = tracking.track(lv, tracking.Penalties(), 100, 100)
        out["with_feasibility" if feas else "without_feasibility"] = {
            "com_m": m["com"], "momentum_rel": m["momentum"], "force_N": m["force"],
            "whole_body_time_s": t["whole_body"]["time"], "whole_body_iterations": t["whole_body"]["iterations"]}
    return out


def ten_iterations(name, **options):
    r = admm.solve(levels(name), iterations=10, **options)
    h = r.residual_history
    tc = sum(e["centroidal_time"] for e in h)
    tw = sum(e["whole_body_time"] for e in h)
    return {
        "one_way": {"com_m": r.one_way["com"], "momentum_rel": r.one_way["momentum"],
                    "com_per_knot_m": r.one_way["com_per_knot"].tolist(),
                    "momentum_per_knot_rel": r.one_way["momentum_per_knot"].tolist()},
        "final": {"com_m": r.final["com"], "momentum_rel": r.final["momentum"], "force_N": r.final["force"],
                  "com_per_knot_m": r.final["com_per_knot"].tolist(),
                  "momentum_per_knot_rel": r.final["momentum_per_knot"].tolist(),
                  "momentum_peak": r.final["momentum_peak"]},
        "total_time_s": r.total_time, "centroidal_time_s": tc, "whole_body_time_s": tw,
        "one_way_time_s": r.one_way_timings["centroidal"]["time"] + r.one_way_timings["whole_body"]["time"],
        "one_way_whole_body_iterations": r.one_way_timings["whole_body"]["iterations"],
        "centroidal_iterations": [e["centroidal_iterations"] for e in h],
        "whole_body_iterations": [e["whole_body_iterations"] for e in h],
        "whole_body_times_s": [e["whole_body_time"] for e in h],
        "residual_history": h,
        "constrained": r.constrained,
        "unconstrained": None if r.unconstrained is None else {
            "com_m": r.unconstrained["com"], "momentum_rel": r.unconstrained["momentum"], **r.unconstrained["limits"]},
    }


def to_tolerance(name, max_iterations):
    out = {}
    for label, kw in (("fixed", {}), ("dual_init_centroidal", {"dual_init": "centroidal"}),
                      ("adaptive", {"adaptive": True})):
        t0 = time.perf_counter()
        r = admm.solve(levels(name), iterations=max_iterations, tolerance=TOLERANCE, **kw)
        out[label] = {"converged": r.converged, "iterations": r.iterations, "time_s": time.perf_counter() - t0,
                      "com_m": r.final["com"], "momentum_rel": r.final["momentum"],
                      "best_com_m": min(e["com"] for e in r.residual_history),
                      "best_momentum_rel": min(e["momentum"] for e in r.residual_history)}
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", nargs="+", default=list(tracking.SCENARIOS))
    p.add_argument("--max-iterations", type=int, default=30)
    p.add_argument("--out", default=None)
    p.add_argument("--skip-plain", action="store_true", help="no run without the defect correction")
    p.add_argument("--skip-constrained", action="store_true", help="no constrained final motion")
    p.add_argument("--skip-tolerance", action="store_true", help="no iterations-to-tolerance runs")
    args = p.parse_args()
    report = {}
    for name in args.scenarios:
        report[name] = {"one_way": one_way(name), "ten": ten_iterations(name)}
        r = report[name]
        if not args.skip_plain:
            r["ten_plain"] = ten_iterations(name, defect_correction=False)
        if not args.skip_constrained:
            r["ten_constrained"] = ten_iterations(name, constrained=True)
        if not args.skip_tolerance:
            r["to_tolerance"] = to_tolerance(name, args.max_iterations)
        print(f"== {name}")
        for k, v in r["one_way"].items():
            print(f"one way {k}: CoM {1e3 * v['com_m']:.1f} mm, momentum {1e2 * v['momentum_rel']:.1f} %")
        for key, label in (("ten", "10 iterations"), ("ten_plain", "10 iterations, plain centroidal model")):
            if key not in r:
                continue
            t = r[key]
            print(f"{label}: CoM {1e3 * t['final']['com_m']:.2f} mm, "
                  f"momentum {1e2 * t['final']['momentum_rel']:.2f} %"
                  f" (one way {1e3 * t['one_way']['com_m']:.1f} mm, {1e2 * t['one_way']['momentum_rel']:.1f} %); "
                  f"{t['total_time_s']:.1f} s: centroidal {t['centroidal_time_s']:.2f} s, whole body "
                  f"{t['whole_body_time_s']:.2f} s; whole-body iterations {t['whole_body_iterations']}")
            print(admm.summary_table(t["residual_history"]))
        if "ten_constrained" in r:
            t = r["ten_constrained"]
            c, u = t["constrained"], t["unconstrained"]
            print(f"constrained final motion: {c['status']}, {c['iterations']} iterations, {c['time']:.1f} s, gaps "
                  f"{c['gaps']:.1e}; |τ|/limit {c['max_torque_ratio']:.4f} (FDDP {u['max_torque_ratio']:.4f}), "
                  f"friction excess {c['max_friction_excess']:.1e} N (FDDP {u['max_friction_excess']:.1e}), CoP "
                  f"{c['max_cop_ratio']:.3f} (FDDP {u['max_cop_ratio']:.3f}); CoM {1e3 * t['final']['com_m']:.2f} mm, "
                  f"momentum {1e2 * t['final']['momentum_rel']:.2f} % (FDDP {1e3 * u['com_m']:.2f} mm, "
                  f"{1e2 * u['momentum_rel']:.2f} %)")
        for k, v in r.get("to_tolerance", {}).items():
            print(f"to tolerance, {k}: {'converged' if v['converged'] else 'NOT converged'} in {v['iterations']} "
                  f"iterations ({v['time_s']:.1f} s), CoM {1e3 * v['com_m']:.1f} mm, momentum "
                  f"{1e2 * v['momentum_rel']:.2f} %, best {1e3 * v['best_com_m']:.1f} mm / "
                  f"{1e2 * v['best_momentum_rel']:.2f} %")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(report, f, indent=1, default=float)


if __name__ == "__main__":
    main()
