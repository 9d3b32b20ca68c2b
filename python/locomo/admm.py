"""ADMM between the centroidal and the whole-body problems (thesis ch. 5, Algorithm 1 in 5.4.2, R.
Budhiraja 2019; docs/admm.md).

Consensus on Φ = (c, m ċ, L, λ) at every knot of one contact sequence: Φ_c from the centroidal
solution, Φ_l = (CoM(q), A_g(q) q̇, λ) from the whole-body one (see locomo.tracking). In the scaled
form of Boyd et al. 2010 (§3.1.1), with Φ_d the scaled dual:

    centroidal plan (own costs: feasibility, CoM velocity 10, forces 1e-4 / 1e-2) → Φ_c
    whole body tracking Φ_c → Φ_l;  Φ_d ← Φ_c − Φ_l       (or Φ_d ← Φ_c: dual_init="centroidal")
    repeat: centroidal tracking Φ_l − Φ_d → Φ_c   (its own costs off but the friction cones and forces)
            whole body tracking Φ_c + Φ_d → Φ_l
            Φ_d ← Φ_d + Φ_c − Φ_l
    until the primal residual ‖Φ_c − Φ_l‖ and the dual residual ρ ‖Φ_l^k − Φ_l^{k−1}‖ are small.

Before each centroidal solve its model takes the whole body's discretization defects from the last Φ_l
(tracking.CentroidalLevel.set_defects): the symplectic-Euler whole body follows Newton–Euler only up
to O(dt²) terms per knot, which the plain centroidal model cannot represent (the consensus set would be
empty: the jump's mismatch stalled at 16.7 mm, 6.6 % without them; docs/admm.md).

The tracking weights are the penalties ρ = (ρ_c, ρ_m, ρ_λ) = (1, 1e-2, 1e-4) (thesis 5.5.2) times
`Penalties.scale`. Each subproblem keeps its problem and warm-starts from its previous solution: only
the references (and, with adaptive ρ, the weights) of the nodes' tracking terms change.
`adaptive=True`: residual balancing (Boyd et al. 2010 §3.4.1) per component, ρ ← τ ρ when r > μ s,
ρ ← ρ / τ when s > μ r (μ = 10, τ = 2), the scaled dual rescaled accordingly.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import tracking
from .tracking import Levels, Penalties, Phi, mismatch

DUAL_INITS = ("difference", "centroidal")
COMPONENTS = ("com", "momentum", "force")


@dataclass
class ADMMResult:
    levels: Levels
    phi_c: Phi
    phi_l: Phi
    phi_d: Phi
    residual_history: list                 # one dict per iteration (see solve)
    one_way: dict                          # mismatch of the one-way pipeline (iteration 0, no duals)
    final: dict                            # mismatch after the last iteration
    com_paths: list = field(default_factory=list)   # per iteration (0 = one way): (Φ_c com, Φ_l com)
    total_time: float = 0.0
    converged: bool = False
    # constrained=True: the final motion, after the iterations with the hard constraints (SolverCSQP): its
    # status, gaps and limit ratios (tracking.WholeBodyLevel.limits), the CSQP solves' total time and
    # iterations; `unconstrained` the mismatch and limits (key `limits`) of the last FDDP solution
    constrained: dict = None
    unconstrained: dict = None

    @property
    def centroidal(self):
        """(xs, us) of the centroidal solution."""
        return self.levels.centroidal.xs, self.levels.centroidal.us

    @property
    def whole_body(self):
        """(xs, us) of the whole-body solution."""
        return self.levels.whole_body.xs, self.levels.whole_body.us

    @property
    def iterations(self):
        return len(self.residual_history)


def _check_int(name, value, low):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer ≥ {low}, got {value!r}")


def _rescale(phi: Phi, factors):
    return phi.scaled(factors)


def solve(levels, iterations: int = 10, rho: Penalties = Penalties(), dual_init: str = "difference",
          adaptive: bool = False, tolerance=None, centroidal_iter: int = 100, whole_body_iter: int = 100,
          callback=None, balance_mu: float = 10.0, balance_tau: float = 2.0,
          whole_body_stop=None, constrained: bool = False, constrained_iter: int = 200,
          constrained_iterations: int = 3, defect_correction: bool = True) -> ADMMResult:
    """Runs ADMM on `levels` (tracking.build_levels, or a scenario name of tracking.SCENARIOS).

    iterations: the ADMM iterations after the one-way initialization (≥ 1). tolerance: None (run them
    all) or (com m, momentum relative to its peak, dual): stop once the CoM and momentum mismatches and
    the dual residual are under it. residual_history entries: iteration, com (max ‖c_c − c_l‖ over the
    knots, m), momentum (max ‖h_c − h_l‖ over the peak ‖h_c‖), force (max ‖λ_c − λ_l‖, N), primal (the
    three Frobenius norms), dual (ρ-weighted ‖Φ_l^k − Φ_l^{k−1}‖), both costs, each solve's time (s) and
    iterations, rho. callback(entry) after each iteration. whole_body_stop: the whole-body FDDP's
    stopping threshold (th_stop; default its 1e-9): looser, inexact solves are cheaper from the warm start.
    defect_correction: the centroidal model of each iteration follows the whole body's discretization
    (tracking.CentroidalLevel.set_defects with the last Φ_l; False: the plain model, whose discrete
    dynamics no whole-body motion satisfies).
    constrained: the whole body's barriers on its limits on (tracking.WholeBodyLevel.set_limit_costs), and
    after the iterations `constrained_iterations` more whose whole-body subproblem has the gait builders'
    hard constraints (tracking.WholeBodyLevel.constrain: torque limits, exact friction cones, CoP in the
    sole, joint limits), solved by SolverCSQP (at most constrained_iter iterations each) from the last
    solution; `final` is then the final motion's mismatch, `constrained` its limits, `unconstrained`
    the FDDP solution's before them. A tolerance ends the unconstrained iterations only."""
    if isinstance(levels, str):
        seq, robot, dt, height = tracking.scenario(levels)
        levels = tracking.build_levels(seq, robot, dt, True, height, name=levels)
    if not isinstance(levels, Levels):
        raise TypeError(f"levels must be a locomo.tracking.Levels or a scenario name, got {type(levels).__name__}")
    _check_int("iterations", iterations, 1)
    _check_int("centroidal_iter", centroidal_iter, 1)
    _check_int("whole_body_iter", whole_body_iter, 1)
    _check_int("constrained_iter", constrained_iter, 1)
    _check_int("constrained_iterations", constrained_iterations, 1)
    for flag, value in (("constrained", constrained), ("defect_correction", defect_correction)):
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"{flag} must be True or False, got {value!r}")
    if not isinstance(rho, Penalties):
        raise ValueError(f"rho must be a locomo.tracking.Penalties, got {type(rho).__name__}")
    rho.check()
    if dual_init not in DUAL_INITS:
        raise ValueError(f"dual_init must be one of {', '.join(DUAL_INITS)}, got {dual_init!r}")
    if tolerance is not None:
        tolerance = np.asarray(tolerance, dtype=float)
        if tolerance.shape != (3,) or not np.all(tolerance > 0):
            raise ValueError(f"tolerance must be (com, momentum, dual) > 0, got {tolerance!r}")
    if not (balance_mu > 1 and balance_tau > 1):
        raise ValueError("balance_mu and balance_tau must be > 1")
    if whole_body_stop is not None:
        if isinstance(whole_body_stop, bool) or not isinstance(whole_body_stop, (int, float)) \
                or not (np.isfinite(whole_body_stop) and whole_body_stop > 0):
            raise ValueError(f"whole_body_stop must be > 0 and finite, got {whole_body_stop!r}")
        levels.whole_body.solver.th_stop = float(whole_body_stop)

    ce, wb = levels.centroidal, levels.whole_body
    penalties = np.array([rho.com, rho.momentum, rho.force])
    t_start = time.perf_counter()
    # iteration 0: the one-way pipeline
    ce.set_defects(None)
    wb.set_limit_costs(constrained)   # the iterations' FDDP solves approach the hard constraints' limits
    phi_c, phi_l, one_way, t0 = tracking.track(levels, rho, centroidal_iter, whole_body_iter)
    com_paths = [(phi_c.com.copy(), phi_l.com.copy())]
    phi_d = phi_c - phi_l if dual_init == "difference" else phi_c.copy()
    ce.set_own_costs(False)
    history = []
    converged = False
    unconstrained, constrained_solves = None, []
    k, constrained_from = 0, iterations + 1   # the first iteration whose whole body has the hard constraints
    while k < constrained_from - 1 + (constrained_iterations if constrained else 0):
        k += 1
        if constrained and k == constrained_from:
            unconstrained = dict(mismatch(phi_c, phi_l), limits=wb.limits())   # the FDDP solution's
            wb.constrain()
        weights = rho.scale * penalties
        if defect_correction:
            ce.set_defects(phi_l)
        ce.set_targets(phi_l - phi_d, weights)
        tc = ce.solve(centroidal_iter)
        phi_c = ce.phi()
        wb.set_targets(phi_c + phi_d, weights, ce.contact_sets)
        tw = wb.solve(constrained_iter if wb.constrained else whole_body_iter)
        if wb.constrained:
            constrained_solves.append(tw)
        phi_l_new = wb.phi(ce.contact_sets)
        r = phi_c - phi_l_new
        phi_d = phi_d + r
        primal = r.norms()
        change = (phi_l_new - phi_l).norms()
        dual_parts = penalties * change
        phi_l = phi_l_new
        m = mismatch(phi_c, phi_l)
        entry = {"iteration": k, "com": m["com"], "momentum": m["momentum"], "force": m["force"],
                 "primal": primal.tolist(), "dual": float(np.linalg.norm(dual_parts)),
                 "dual_parts": dual_parts.tolist(),
                 "centroidal_cost": tc["cost"], "whole_body_cost": tw["cost"],
                 "centroidal_time": tc["time"], "centroidal_iterations": tc["iterations"],
                 "whole_body_time": tw["time"], "whole_body_iterations": tw["iterations"],
                 "rho": penalties.tolist(), "constrained": bool(wb.constrained)}
        history.append(entry)
        com_paths.append((phi_c.com.copy(), phi_l.com.copy()))
        if callback is not None:
            callback(entry)
        if tolerance is not None and not wb.constrained and m["com"] <= tolerance[0] \
                and m["momentum"] <= tolerance[1] and entry["dual"] <= tolerance[2]:
            converged = True
            if not constrained:
                break
            constrained_from = k + 1
            continue
        if adaptive and not wb.constrained:
            factors = np.ones(3)
            for i in range(3):
                if primal[i] > balance_mu * dual_parts[i]:
                    factors[i] = balance_tau
                elif dual_parts[i] > balance_mu * primal[i]:
                    factors[i] = 1.0 / balance_tau
            penalties = penalties * factors
            phi_d = _rescale(phi_d, 1.0 / factors)   # scaled dual u = y / ρ
    final = mismatch(phi_c, phi_l)
    limits = None
    if constrained:
        last = constrained_solves[-1]
        limits = dict(wb.limits(), time=sum(t["time"] for t in constrained_solves),
                      iterations=[t["iterations"] for t in constrained_solves], converged=last["converged"],
                      cost=last["cost"])
    result = ADMMResult(levels, phi_c, phi_l, phi_d, history, one_way, final, com_paths,
                        time.perf_counter() - t_start, converged, limits, unconstrained)
    result.one_way_timings = t0
    return result


def summary_table(history) -> str:
    """The per-iteration table the CLI prints."""
    lines = [f"{'iter':>4} {'com mm':>8} {'mom %':>7} {'force N':>8} {'dual':>9} {'cost c':>10} {'cost wb':>10} "
             f"{'t_c s':>6} {'it_c':>4} {'t_wb s':>6} {'it_wb':>5}"]
    for e in history:
        it = f"{e['iteration']}{'c' if e.get('constrained') else ''}"   # c: the whole body under hard constraints
        lines.append(f"{it:>4} {1e3 * e['com']:>8.2f} {1e2 * e['momentum']:>7.2f} {e['force']:>8.1f} "
                     f"{e['dual']:>9.3g} {e['centroidal_cost']:>10.4g} {e['whole_body_cost']:>10.4g} "
                     f"{e['centroidal_time']:>6.2f} {e['centroidal_iterations']:>4} {e['whole_body_time']:>6.2f} "
                     f"{e['whole_body_iterations']:>5}")
    return "\n".join(lines)


def plot(result: ADMMResult, directory, name) -> list:
    """Figures like thesis Fig. 5.2–5.4 as PNG files in `directory`: the residuals per iteration
    (NAME_residuals.png) and the CoM in the XY plane of both levels for the first iterations
    (NAME_com_xy.png). Returns their paths."""
    import os

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = result.residual_history
    it = [0] + [e["iteration"] for e in h]
    paths = []
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].semilogy(it, [result.one_way["com"]] + [e["com"] for e in h], "o-", label="CoM (m)")
    ax[0].semilogy(it, [result.one_way["momentum"]] + [e["momentum"] for e in h], "s-",
                   label="momentum (/ peak)")
    ax[0].semilogy(it, [result.one_way["force"] / (9.81 * result.levels.whole_body.mass)]
                   + [e["force"] / (9.81 * result.levels.whole_body.mass) for e in h], "^-", label="force (/ mg)")
    ax[0].set_xlabel("ADMM iteration (0: one way)")
    ax[0].set_title("primal residual (max over knots)")
    ax[0].legend()
    ax[1].semilogy([e["iteration"] for e in h], [e["dual"] for e in h], "o-")
    ax[1].set_xlabel("ADMM iteration")
    ax[1].set_title("dual residual ρ‖Φ_l^k − Φ_l^{k−1}‖")
    fig.tight_layout()
    p = os.path.join(directory, f"{name}_residuals.png")
    fig.savefig(p, dpi=100)
    plt.close(fig)
    paths.append(p)
    fig, ax = plt.subplots(figsize=(6, 4))
    for k, (cc, cl) in enumerate(result.com_paths[:4]):
        line, = ax.plot(cc[:, 0], cc[:, 1], "-", label=f"centroidal, it {k}")
        ax.plot(cl[:, 0], cl[:, 1], "--", color=line.get_color(), label=f"whole body, it {k}")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("CoM in the XY plane (0: one way)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    p = os.path.join(directory, f"{name}_com_xy.png")
    fig.savefig(p, dpi=100)
    plt.close(fig)
    paths.append(p)
    return paths
