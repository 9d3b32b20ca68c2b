"""The LQ backward step and linear rollout shared by the DDP family and SolverCSQP (core/riccati.hpp): its
structured symplectic-Euler products (Fx = E + B A) give the dense ones' results in both solvers."""
import numpy as np
import pytest

import locomo
from locomo import scenarios


def close(xs, ys, tol):
    return all(x.size == 0 or np.abs(x - y).max() <= tol * max(1.0, np.abs(y).max()) for x, y in zip(xs, ys))


@pytest.mark.parametrize("name", ["anymal_trot", "talos_legs_walk"])
def test_structured_rollout_gives_the_dense_expected_improvement(name):
    """The linear rollout δx' = Fx δx + Fu δu + f̄' through the structure gives the dense rollout's
    expected improvement d1, d2 (from an infeasible warm start: the gaps enter the rollout)."""
    def solve(structured):
        sc = scenarios.build(name, knots=6)
        nv = sc.problem.running_models[0].state.nv
        xs = [x.copy() for x in sc.init_xs]
        for t, x in enumerate(xs[1:]):  # gaps: velocities off the rollout's
            x[-nv:] += 0.01 * np.sin(np.arange(nv) + t)
        solver = locomo.SolverFDDP(sc.problem)
        solver.use_structure = structured
        solver.solve(xs, sc.init_us, 0)
        return solver

    a, b = solve(True), solve(False)
    assert not a.is_feasible and max(np.abs(f).max() for f in a.fs) > 1e-5
    assert abs(a.d1) > 1.0 and a.d1 == pytest.approx(b.d1, rel=1e-9)
    assert a.d2 == pytest.approx(b.d2, rel=1e-9)


def sc_problem(name):
    return scenarios.build(name, constrained=True, knots=6).problem


def constraint_jacobian(model, x, u):
    """The rows CSQP constrains at (x, u): the node's stack [Cx Cu], then its control bounds (r = u)."""
    d = model.createData()
    model.calcConstraintsDiff(d, x, u)
    C = np.hstack([np.asarray(d.Cx), np.asarray(d.Cu)])
    if model.has_control_bounds:
        C = np.vstack([C, np.hstack([np.zeros((model.nu, C.shape[1] - model.nu)), np.eye(model.nu)])])
    return C


@pytest.mark.parametrize("name", ["anymal_trot", "talos_legs_walk"])
def test_csqp_structured_riccati_equals_dense(name):
    """SolverCSQP's factorization (the shared Q-function plus σ I + Cᵀ diag(ρ) C) and its back-substitutions
    (the shared linear terms plus −σ dᵏ + Cᵀ w) give the same iterates with and without the structure, on
    the hard-constrained gaits (torque limits, friction cones, CoP, joint limits)."""
    def solve(structured):
        sc = scenarios.build(name, constrained=True, knots=6)
        solver = locomo.SolverCSQP(sc.problem)
        solver.use_structure = structured
        solver.solve(sc.init_xs, sc.init_us, 1)
        return solver

    # one SQP step: its QP runs tens of ADMM iterations, each a back-substitution through the shared
    # linear terms and rollout (later QPs stop where rounding decides, docs/performance.md)
    a, b = solve(True), solve(False)
    assert a.iter == b.iter == 1 and a.qp_iterations_total == b.qp_iterations_total > 10
    assert a.cost == pytest.approx(b.cost, rel=1e-9)
    assert close(a.xs, b.xs, 1e-8) and close(a.us, b.us, 1e-8)
    assert close(a.lambdas, b.lambdas, 1e-6)
    # the multipliers y themselves are not unique on Talos: its sole's CoP and friction rows are
    # linearly dependent, and rounding (a few ulp, which vary between processes) moves y along the null
    # space of Cᵀ by up to 4e-3 relative. What the KKT conditions fix is Cᵀ y (the rows' force on the
    # stationarity): 1.2e-6 apart at worst, measured; 6e-9 on the trot, whose y agree too.
    models = list(sc_problem(name).running_models)
    for k, (m, ya, yb) in enumerate(zip(models, a.constraint_multipliers, b.constraint_multipliers)):
        if ya.size:
            C = constraint_jacobian(m, a.xs[k], a.us[k])
            assert close([C.T @ ya], [C.T @ yb], 1e-5), k
