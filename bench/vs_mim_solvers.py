"""Constrained solvers head to head: locomo's SolverCSQP against mim-solvers' SolverCSQP (0.3.0).

Each gait problem is built in both libraries as in bench/vs_crocoddyl.py (Crocoddyl's side by its own
`crocoddyl.utils` builders, locomo's by `locomo.gaits` with constrained=False) and both get the same
box-type hard constraints, the only kind mim-solvers handles: on every contact-dynamics node, the torque
limits of the URDF as a box on the control (locomo: control bounds; Crocoddyl: `ResidualModelControl`
with lb/ub) and, on each support contact, the linearized friction cone (4 facets, outer approximation,
μ = 0.7) and, for 6D contacts (talos), the centre of pressure inside the sole. Impulse and terminal
nodes carry no constraint. Before solving, the script checks that the initial costs agree (≤ 1e-9
relative) and that the constraint rows of both sides agree term by term on two states.

Both solvers start from the same warm start (x0 everywhere, quasi-static torques) with the same
tolerances: KKT ≤ 1e-6 (termination_tolerance on both sides), ADMM ε_abs = 1e-7, ε_rel = 0 (locomo's
defaults; mim-solvers' defaults are 1e-4, too loose for a 1e-6 KKT), at most 1000 ADMM iterations per
QP. Reported per problem and thread count: SQP iterations, time to solution (best of the repeats, the
two alternating), final costs and their relative difference, each solution's largest constraint
violation and dynamics gap evaluated in locomo's problem, each solver's own KKT residual (mim-solvers'
is absolute and includes the L1 norm of the violation; locomo's stop is on its relative one, the residual
over the size of its terms, SolverCSQP.kkt / kkt_scale), and the time ratio locomo/mim. A solver that stops short of
KKT ≤ 1e-6 (mim-solvers always does here: its residual stalls at 1e-5–1e-3 while the iterate sits at
the optimum; hence only --mim-max-iter iterations for it) is timed to the optimum instead (marked "*"):
the fewest iterations whose iterate has the converged cost within 1e-6 relative with violation and
gaps ≤ 1e-6, found by doubling and bisection, then timed as a fresh solve stopped there. That time to
the optimum is also reported for both solvers, with its ratio.

A second table: locomo's SolverCSQP against its SolverFDDP per iteration on the problems without
constraints (CSQP's QP is then the LQR: one Riccati pass per iteration), target ≤ 1.5×.

Usage: python bench/vs_mim_solvers.py [--problems anymal_trot,anymal_jump,talos_legs_walk]
       [--threads 1,2] [--repeats N (5)] [--knots K] [--max-iter M (200)] [--mim-max-iter M (20)]
"""
import argparse
import contextlib
import datetime
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# idle OpenMP threads sleep instead of spinning (before any OpenMP runtime loads): on a machine shared
# with other jobs, spinning workers of mim-solvers' per-ADMM-iteration parallel regions made its
# 2-thread solves ~8× slower than its 1-thread ones
os.environ.setdefault("OMP_WAIT_POLICY", "passive")

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from common import machine  # noqa: E402
from vs_crocoddyl import crocoddyl_problem, import_crocoddyl, timed_solves  # noqa: E402

import locomo  # noqa: E402
from locomo.scenarios import legged  # noqa: E402

PROBLEMS = "anymal_trot,anymal_jump,talos_legs_walk"
TOL = 1e-6
ABSOLUTE_KKT = False


def import_mim_solvers():
    """None if mim-solvers is not installed (Crocoddyl must be imported first: its Boost libraries)."""
    import_crocoddyl()
    try:
        import mim_solvers
    except ImportError:
        return None
    return mim_solvers


# ------------------------------------------------------------------ the two problems
@contextlib.contextmanager
def scenario_knots(name, knots):
    """legged.SCENARIOS[name] with its knot parameter set to `knots` (for Crocoddyl's builder, which
    reads the table), restored afterwards."""
    robot_name, gait, params = legged.SCENARIOS[name]
    if knots is None:
        yield
        return
    changed = dict(params)
    changed[legged.KNOT_PARAMETER[gait]] = knots
    legged.SCENARIOS[name] = (robot_name, gait, changed)
    try:
        yield
    finally:
        legged.SCENARIOS[name] = (robot_name, gait, params)


class Limits:
    """The constraint data both sides share, from locomo's builder of the scenario's robot."""

    def __init__(self, name):
        robot_name = legged.SCENARIOS[name][0]
        self.builder = legged.builder_for(robot_name)
        self.biped = locomo.robots.info(robot_name).kind == "biped"
        self.torque = np.asarray(self.builder.torque_limit, dtype=float)
        self.mu = float(self.builder.mu)
        self.rotation = np.asarray(self.builder.surface_rotation, dtype=float)
        self.half_size = np.asarray(getattr(self.builder, "foot_half_size", np.zeros(2)), dtype=float)


def _strip(name, suffix):
    return name[: -len(suffix)] if name.endswith(suffix) else name


def locomo_problem(name, knots, limits):
    """locomo's unconstrained gait with the box constraints added (rows in name order, as Crocoddyl's
    ConstraintModelManager keeps them). Returns the scenario and the per-node term layout."""
    scen = legged.build_legged(name, knots=knots, constrained=False)
    problem = scen.problem
    state = limits.builder.state
    layout = []
    for model in problem.running_models:
        contacts = getattr(getattr(model, "differential", None), "contacts", None)
        if contacts is None:  # impulse node
            layout.append(None)
            continue
        nu = model.nu
        terms = {}
        for contact in contacts.active_names:
            foot = _strip(contact, "_contact")
            cone = locomo.FrictionCone(limits.rotation, limits.mu, 4, False)
            terms[f"{foot}_friction"] = (locomo.ResidualContactFrictionCone(state, contact, cone, nu),
                                         locomo.BoxSet(cone.lb, cone.ub))
            if limits.biped:
                support = locomo.CoPSupport(limits.rotation, limits.half_size)
                terms[f"{foot}_cop"] = (locomo.ResidualContactCoPPosition(state, contact, support, nu),
                                        locomo.BoxSet.negative_orthant(4))
        stack = locomo.ConstraintStack(state, nu)
        rows = {}
        for term in sorted(terms):
            residual, box = terms[term]
            start = sum(r[1] - r[0] for r in rows.values())
            rows[term] = (start, start + box.lb.size, box)
            stack.add(term, residual, box)
        model.constraints = stack
        model.set_control_bounds(-limits.torque, limits.torque)
        layout.append(rows)
    return scen, layout


def crocoddyl_constrained(crocoddyl, name, knots, limits):
    """Crocoddyl's gait problem with the same constraints on its contact-dynamics running nodes; the
    terminal node keeps its own (unconstrained) model object."""
    with scenario_knots(name, knots):
        base, x0 = crocoddyl_problem(crocoddyl, name)
    state = base.runningModels[0].state
    rmodel = state.pinocchio
    new = {}
    running = []
    for model in base.runningModels:
        if id(model) not in new:
            new[id(model)] = _constrain_crocoddyl(crocoddyl, model, state, rmodel, limits)
        running.append(new[id(model)])
    return crocoddyl.ShootingProblem(x0, running, base.terminalModel), x0


def _constrain_crocoddyl(crocoddyl, model, state, rmodel, limits):
    dam = getattr(model, "differential", None)
    if not isinstance(dam, crocoddyl.DifferentialActionModelContactFwdDynamics):
        return model  # impulse node
    nu = model.nu
    constraints = crocoddyl.ConstraintModelManager(state, nu)
    constraints.addConstraint("torque", crocoddyl.ConstraintModelResidual(
        state, crocoddyl.ResidualModelControl(state, nu), -limits.torque, limits.torque))
    active = set(dam.contacts.active_set)
    for contact_name, item in dam.contacts.contacts.todict().items():
        if contact_name not in active:
            continue
        frame = item.contact.id
        foot = rmodel.frames[frame].name
        cone = crocoddyl.FrictionCone(limits.rotation, limits.mu, 4, False)
        constraints.addConstraint(f"{foot}_friction", crocoddyl.ConstraintModelResidual(
            state, crocoddyl.ResidualModelContactFrictionCone(state, frame, cone, nu), cone.lb, cone.ub))
        if limits.biped:
            support = crocoddyl.CoPSupport(limits.rotation, 2 * limits.half_size)  # Crocoddyl: full sizes
            constraints.addConstraint(f"{foot}_cop", crocoddyl.ConstraintModelResidual(
                state, crocoddyl.ResidualModelContactCoPPosition(state, frame, support, nu),
                np.full(4, -np.inf), np.zeros(4)))
    dam2 = crocoddyl.DifferentialActionModelContactFwdDynamics(
        state, dam.actuation, dam.contacts, dam.costs, constraints, dam.JMinvJt_damping, True)
    return crocoddyl.IntegratedActionModelEuler(dam2, model.control, model.dt)


# ------------------------------------------------------------------ checks
def check_same_problem(l_problem, layout, c_problem, xs, us, limits, tol=1e-9):
    """Initial costs within tol (relative) and the constraint rows of every node term by term; on the
    warm start and on a perturbed trajectory. Returns (relative cost difference, max row difference)."""
    rng = np.random.default_rng(0)
    state = limits.builder.state
    worst_rows, rel_cost = 0.0, None
    for trial in range(2):
        if trial == 0:
            txs, tus = xs, us
        else:
            txs = []
            for x in xs:
                dx = np.zeros(state.ndx)
                dx[6:state.nv] = 0.05 * rng.standard_normal(state.nv - 6)
                dx[state.nv + 6:] = 0.2 * rng.standard_normal(state.nv - 6)
                txs.append(state.integrate(x, dx))
            tus = [u + 2.0 * rng.standard_normal(u.size) for u in us]
        lc = l_problem.calc(txs, tus)
        cc = c_problem.calc(txs, tus)
        if trial == 0:
            rel_cost = abs(lc - cc) / max(abs(cc), 1e-12)
            if rel_cost > tol:
                raise RuntimeError(f"initial costs differ: locomo {lc!r}, Crocoddyl {cc!r} ({rel_cost:.1e})")
        for t, rows in enumerate(layout):
            if rows is None:
                continue
            l_model, l_data = l_problem.running_models[t], l_problem.running_datas[t]
            l_model.calcConstraints(l_data, txs[t], tus[t])
            c_data = c_problem.runningDatas[t].differential.constraints.constraints.todict()
            names = set(c_data) - {"torque"}
            if names != set(rows):
                raise RuntimeError(f"node {t}: constraint terms differ: {sorted(names)} vs {sorted(rows)}")
            c_models = c_problem.runningModels[t].differential.constraints.constraints.todict()
            for term, (a, b, box) in rows.items():
                sign = _row_signs(box, c_models[term].constraint, f"node {t} {term}")
                c_rows = sign * np.asarray(c_data[term].residual.r)
                diff = np.abs(np.asarray(l_data.c)[a:b] - c_rows).max()
                worst_rows = max(worst_rows, diff / max(1.0, np.abs(c_rows).max()))
    if worst_rows > 1e-8:
        raise RuntimeError(f"constraint rows differ by {worst_rows:.1e} (relative)")
    return rel_cost, worst_rows


def _row_signs(box, constraint, where):
    """+1 for a row both sides bound alike, −1 for one bounded mirror-wise (locomo's unilateral friction
    row is −f_n ≤ 0, Crocoddyl's f_n ≥ 0): the same set either way."""
    llb, lub = np.asarray(box.lb), np.asarray(box.ub)
    clb, cub = np.asarray(constraint.lb), np.asarray(constraint.ub)
    same = (llb == clb) & (lub == cub)
    mirror = (llb == -cub) & (lub == -clb)
    if not np.all(same | mirror):
        raise RuntimeError(f"{where}: bounds differ: [{llb}, {lub}] vs [{clb}, {cub}]")
    return np.where(same, 1.0, -1.0)


def evaluate(l_problem, xs, us):
    """In locomo's problem: (cost, max constraint violation incl. control bounds, max dynamics gap)."""
    cost = l_problem.calc(list(xs), list(us))
    viol, gap = 0.0, 0.0
    state = l_problem.running_models[0].state
    for t, (model, data) in enumerate(zip(l_problem.running_models, l_problem.running_datas)):
        gap = max(gap, np.abs(state.diff(np.asarray(xs[t + 1]), np.asarray(data.xnext))).max())
        if model.constraints is not None and model.constraints.nc:
            model.calcConstraints(data, xs[t], us[t])
            viol = max(viol, model.constraints.violation(data.c))
        if model.has_control_bounds:
            u = np.asarray(us[t])
            viol = max(viol, float(np.max(np.maximum(u - model.u_ub, model.u_lb - u), initial=0.0)))
    gap = max(gap, np.abs(state.diff(np.asarray(xs[0]), l_problem.x0)).max())
    return cost, viol, gap


# ------------------------------------------------------------------ solvers
def make_locomo(problem):
    solver = locomo.SolverCSQP(problem)
    solver.termination_tolerance = TOL
    solver.th_primal = TOL
    if hasattr(solver, "relative_kkt"):  # KKT ≤ 1e-6 relative to the size of its terms (--absolute-kkt: absolute)
        solver.relative_kkt = not ABSOLUTE_KKT
    return solver


def make_mim(mim_solvers, problem):
    solver = mim_solvers.SolverCSQP(problem)
    solver.termination_tolerance = TOL
    solver.eps_abs = 1e-7
    solver.eps_rel = 0.0
    solver.max_qp_iters = 1000
    return solver


def alternating_solves(makers, xs, us, repeats):
    """Best wall time of each (make, max_iter) over repeats of a fresh solve from the same warm start,
    the solvers alternating (as vs_crocoddyl.timed_solves, with a maximum of iterations per solver)."""
    best, solvers = [float("inf")] * len(makers), [None] * len(makers)
    for _ in range(repeats):
        for i, (make, max_iter) in enumerate(makers):
            solvers[i] = make()
            t0 = time.perf_counter()
            solvers[i].solve(xs, us, max_iter, False)
            best[i] = min(best[i], time.perf_counter() - t0)
    return best, solvers


def time_to_cost(make, l_problem, xs, us, target, iterations, repeats):
    """Fewest iterations n ≤ `iterations` after which the solver's iterate has a cost within 1e-6
    (relative) of target, a violation and gaps ≤ 1e-6 in locomo's problem (found by doubling then
    bisection: once reached, the iterates stay there), and the best time of a fresh solve stopped at
    n; (None, nan) if none does."""
    def reached(n):
        solver = make()
        solver.solve(xs, us, n, False)
        cost, viol, gap = evaluate(l_problem, solver.xs, solver.us)
        return abs(cost - target) <= TOL * abs(target) and viol <= TOL and gap <= TOL

    lo, hi = 0, 1  # not reached at lo (0: the warm start), tried at hi
    while not reached(hi):
        if hi >= iterations:
            return None, float("nan")
        lo, hi = hi, min(2 * hi, iterations)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if reached(mid) else (mid, hi)
    best = float("inf")
    for _ in range(repeats):
        solver = make()
        t0 = time.perf_counter()
        solver.solve(xs, us, hi, False)
        best = min(best, time.perf_counter() - t0)
    return hi, best


def compare(crocoddyl, mim_solvers, name, threads, repeats, knots, max_iter, mim_max_iter=None):
    limits = Limits(name)
    scen, layout = locomo_problem(name, knots, limits)
    l_problem = scen.problem
    c_problem, x0 = crocoddyl_constrained(crocoddyl, name, knots, limits)
    if c_problem.T != l_problem.T:
        raise RuntimeError(f"{name}: Crocoddyl has {c_problem.T} nodes, locomo {l_problem.T}")
    xs = [x0] * (c_problem.T + 1)
    us = list(c_problem.quasiStatic([x0] * c_problem.T))  # the same warm start for both
    rel_cost0, rows_diff = check_same_problem(l_problem, layout, c_problem, xs, us, limits)
    l_problem.nthreads = threads
    c_problem.nthreads = threads
    make_l = lambda: make_locomo(l_problem)  # noqa: E731
    make_m = lambda: make_mim(mim_solvers, c_problem)  # noqa: E731
    (tl, tm), (ls, ms) = alternating_solves([(make_l, max_iter), (make_m, mim_max_iter or max_iter)], xs, us,
                                            repeats)
    l_cost, l_viol, l_gap = evaluate(l_problem, ls.xs, ls.us)
    m_cost, m_viol, m_gap = evaluate(l_problem, ms.xs, ms.us)
    l_converged = ls.status == "converged" and l_viol <= TOL and l_gap <= TOL
    m_converged = ms.KKT <= TOL and m_viol <= TOL and m_gap <= TOL
    # the optimum both are measured against: a converged solve's cost (locomo's if both)
    target = l_cost if l_converged or not m_converged else m_cost
    l_reach, l_reach_s = time_to_cost(make_l, l_problem, xs, us, target, ls.iter, repeats)
    m_reach, m_reach_s = time_to_cost(make_m, l_problem, xs, us, target, ms.iter, repeats)
    state = l_problem.running_models[0].state
    row = {
        "problem": name, "threads": threads, "nodes": l_problem.T,
        "rows": sum(m.constraints.nc + (m.nu if m.has_control_bounds else 0) for m in l_problem.running_models
                    if m.constraints is not None),
        "rel_cost0": rel_cost0, "rows_diff": rows_diff,
        "l_iter": ls.iter, "m_iter": ms.iter, "l_qp": ls.qp_iterations_total,
        "l_status": ls.status, "l_converged": l_converged, "m_converged": m_converged,
        "l_cost": l_cost, "m_cost": m_cost, "rel_cost": abs(l_cost - m_cost) / max(abs(m_cost), 1e-12),
        "l_viol": max(l_viol, l_gap), "m_viol": max(m_viol, m_gap),
        "l_kkt": ls.kkt, "l_kkt_rel": ls.kkt / getattr(ls, "kkt_scale", 1.0), "m_kkt": ms.KKT,
        "l_full_s": tl, "m_full_s": tm,
        "l_reach": l_reach, "l_reach_s": l_reach_s, "m_reach": m_reach, "m_reach_s": m_reach_s,
        "state_diff": max(np.abs(state.diff(np.asarray(a), np.asarray(b))).max() for a, b in zip(ls.xs, ms.xs)),
    }
    # time to solution: the converged solve, else the time to reach the optimum (marked *)
    row["l_s"], row["l_marked"] = (tl, False) if l_converged else (l_reach_s, True)
    row["m_s"], row["m_marked"] = (tm, False) if m_converged else (m_reach_s, True)
    row["ratio"] = row["l_s"] / row["m_s"]
    row["ratio_reach"] = l_reach_s / m_reach_s
    return row


def per_iteration_vs_fddp(name, threads, repeats, knots, max_iter):
    """locomo CSQP and FDDP on the problem without constraints: (ms/iter CSQP, ms/iter FDDP, iters)."""
    scen = legged.build_legged(name, knots=knots, constrained=False)
    problem = scen.problem
    problem.nthreads = threads

    def csqp():
        s = locomo.SolverCSQP(problem)
        s.termination_tolerance = TOL
        return s

    (tc, tf), (cs, fs) = timed_solves([csqp, lambda: locomo.SolverFDDP(problem)], scen.init_xs, scen.init_us,
                                      max_iter, repeats)
    return {"problem": name, "threads": threads, "csqp_iter": cs.iter, "fddp_iter": fs.iter,
            "csqp_ms": 1e3 * tc / max(cs.iter, 1), "fddp_ms": 1e3 * tf / max(fs.iter, 1),
            "csqp_cost": cs.cost, "fddp_cost": fs.cost}


def load():
    with open("/proc/loadavg") as f:
        return f.read().split()[0]


def fmt_time(seconds, marked=False):
    if seconds != seconds:
        return "—"
    return f"{seconds:.3f}" + ("*" if marked else "")


def fmt_reach(n, seconds):
    return "—" if n is None else f"{seconds:.3f} ({n})"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--problems", default=PROBLEMS)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--knots", type=int, default=None)
    ap.add_argument("--max-iter", type=int, default=200)
    ap.add_argument("--mim-max-iter", type=int, default=20,
                    help="mim-solvers reaches the optimum in ~10 iterations, then its KKT residual stalls")
    ap.add_argument("--skip-fddp", action="store_true")
    ap.add_argument("--absolute-kkt", action="store_true", help="locomo stops on its absolute KKT residual")
    args = ap.parse_args()
    global ABSOLUTE_KKT
    ABSOLUTE_KKT = args.absolute_kkt
    crocoddyl = import_crocoddyl()
    mim_solvers = import_mim_solvers()
    if mim_solvers is None:
        sys.exit("mim_solvers is not installed")
    rows, fddp_rows = [], []
    loads = [load()]
    for threads in [int(t) for t in args.threads.split(",")]:
        for name in args.problems.split(","):
            r = compare(crocoddyl, mim_solvers, name, threads, args.repeats, args.knots, args.max_iter,
                        args.mim_max_iter)
            rows.append(r)
            loads.append(load())
            print(f"  {name} ({threads} thr): locomo {r['l_iter']} it {r['l_full_s']:.3f} s ({r['l_status']}), "
                  f"mim {r['m_iter']} it {r['m_full_s']:.3f} s (KKT {r['m_kkt']:.1e}); to the optimum "
                  f"{fmt_reach(r['l_reach'], r['l_reach_s'])} / {fmt_reach(r['m_reach'], r['m_reach_s'])}; "
                  f"ratio {r['ratio']:.2f}, rel. cost diff {r['rel_cost']:.1e}, load {loads[-1]}",
                  file=sys.stderr, flush=True)
            if not args.skip_fddp:
                fddp_rows.append(per_iteration_vs_fddp(name, threads, args.repeats, args.knots, args.max_iter))
                loads.append(load())
    knots = "" if args.knots is None else f", knots {args.knots}"
    print(f"SolverCSQP, locomo vs mim-solvers 0.3.0 — {datetime.date.today()}, {machine()}; best of "
          f"{args.repeats}{knots}; load average (1 min) {min(loads)}–{max(loads)}\n")
    print("| problem | thr | nodes | rows | SQP iters (locomo / mim) | cost locomo | cost mim | rel. diff | "
          "max viol. (locomo / mim) | KKT (locomo abs., rel. / mim) | time to solution s (locomo / mim) | ratio | "
          "time to the optimum s (iters) (locomo / mim) | ratio |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['problem']} | {r['threads']} | {r['nodes']} | {r['rows']} | {r['l_iter']} / {r['m_iter']} | "
              f"{r['l_cost']:.6f} | {r['m_cost']:.6f} | {r['rel_cost']:.1e} | "
              f"{r['l_viol']:.1e} / {r['m_viol']:.1e} | {r['l_kkt']:.1e}, {r['l_kkt_rel']:.1e} / {r['m_kkt']:.1e} | "
              f"{fmt_time(r['l_s'], r['l_marked'])} / {fmt_time(r['m_s'], r['m_marked'])} | {r['ratio']:.2f} | "
              f"{fmt_reach(r['l_reach'], r['l_reach_s'])} / {fmt_reach(r['m_reach'], r['m_reach_s'])} | "
              f"{r['ratio_reach']:.2f} |")
    print("\nlocomo stops on its relative KKT residual (kkt / kkt_scale ≤ 1e-6: the residual against the size "
          "of its terms, OSQP's criterion); mim-solvers' KKT is absolute and includes the L1 violation.")
    print("\n* no convergence to KKT ≤ 1e-6 within the iterations: the time to the optimum instead (the fewest "
          "iterations whose iterate is within 1e-6 of the converged cost with violation and gaps ≤ 1e-6).")
    for r in rows:
        notes = []
        if not r["l_converged"]:
            notes.append(f"locomo: {r['l_status']} after {r['l_iter']} iterations (full solve {r['l_full_s']:.3f} s)")
        if not r["m_converged"]:
            notes.append(f"mim-solvers: KKT {r['m_kkt']:.1e} after {r['m_iter']} iterations "
                         f"(full solve {r['m_full_s']:.3f} s)")
        notes.append(f"initial cost rel. diff {r['rel_cost0']:.1e}, constraint rows {r['rows_diff']:.1e}, "
                     f"max state diff of the solutions {r['state_diff']:.1e}, locomo ADMM iterations {r['l_qp']}")
        print(f"- {r['problem']} ({r['threads']} thr): " + "; ".join(notes))
    if fddp_rows:
        print("\nlocomo SolverCSQP vs SolverFDDP per iteration, the same problems without constraints\n")
        print("| problem | thr | iters (CSQP / FDDP) | cost CSQP | cost FDDP | ms/iter CSQP | ms/iter FDDP | ratio |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|")
        for r in fddp_rows:
            print(f"| {r['problem']} | {r['threads']} | {r['csqp_iter']} / {r['fddp_iter']} | {r['csqp_cost']:.6f} | "
                  f"{r['fddp_cost']:.6f} | {r['csqp_ms']:.2f} | {r['fddp_ms']:.2f} | "
                  f"{r['csqp_ms'] / r['fddp_ms']:.2f} |")


if __name__ == "__main__":
    main()
