"""SolverCSQP's stop on its relative KKT residual: kkt / kkt_scale ≤ termination_tolerance, kkt_scale the
largest term of the Lagrangian's gradient (OSQP's relative dual residual, Stellato et al. 2020 §3.4)."""
import numpy as np
import pytest

import locomo
from locomo import scenarios


def lagrangian_gradient(problem, solver):
    """max ‖∇L‖∞ and max(1, ‖ℓx‖∞, ‖ℓu‖∞, ‖Fᵀλ'‖∞, ‖λ‖∞, ‖Cᵀy‖∞) over the nodes, from the datas (the
    derivatives at the final iterate) and the solver's multipliers."""
    lam, y = solver.lambdas, solver.constraint_multipliers
    kkt, scale = 0.0, 1.0
    nodes = list(zip(problem.running_models, problem.running_datas)) + [(problem.terminal_model, problem.terminal_data)]
    for t, (m, d) in enumerate(nodes):
        terminal = t == len(nodes) - 1
        nu = 0 if terminal else m.nu
        nc = m.nc
        Cx = np.zeros((y[t].size, d.Lx.size))
        Cu = np.zeros((y[t].size, nu))
        if nc:
            Cx[:nc] = d.Cx
            if nu:
                Cu[:nc] = d.Cu
        if y[t].size > nc:
            Cu[nc:] = np.eye(nu)  # control-bound rows
        gx_terms = [d.Lx, -lam[t], Cx.T @ y[t]]
        gu_terms = []
        if not terminal:
            gx_terms.append(d.Fx.T @ lam[t + 1])
            if nu:
                gu_terms = [d.Lu, d.Fu.T @ lam[t + 1], Cu.T @ y[t]]
        for terms in (gx_terms, gu_terms):
            if terms:
                kkt = max(kkt, np.abs(sum(terms)).max())
                scale = max(scale, *(np.abs(v).max() for v in terms if v.size))
    return kkt, scale


@pytest.mark.parametrize("name", ["anymal_trot", "talos_legs_walk"])
def test_relative_kkt_stop(name):
    """kkt and kkt_scale are the Lagrangian's gradient and its largest term at the final iterate; with
    relative_kkt the solve stops once kkt ≤ 1e-6 kkt_scale, feasible to 1e-6, near the optimum the
    absolute stop finds (its 1e-5 here: 1e-6 lies under the rounding floor of these problems)."""
    sc = scenarios.build(name, constrained=True, knots=8)
    solver = locomo.SolverCSQP(sc.problem)
    assert not solver.relative_kkt  # the default: the absolute residual
    solver.relative_kkt = True
    assert solver.solve(sc.init_xs, sc.init_us, 300), solver.status_message
    kkt, scale = lagrangian_gradient(sc.problem, solver)
    assert solver.kkt == pytest.approx(kkt, rel=1e-6, abs=1e-12)
    assert solver.kkt_scale == pytest.approx(scale, rel=1e-12)
    assert scale > 100.0  # the terms are large: the relative stop is not the absolute one
    assert solver.kkt <= 1e-6 * solver.kkt_scale and solver.primal_infeasibility <= 1e-6

    reference = locomo.SolverCSQP(sc.problem)
    reference.termination_tolerance = 1e-5
    reference.solve(sc.init_xs, sc.init_us, 300)
    assert reference.kkt <= 1e-5 and reference.kkt <= solver.kkt
    assert solver.cost == pytest.approx(reference.cost, rel=1e-4)
