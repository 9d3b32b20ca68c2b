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


@pytest.mark.parametrize("name", ["anymal_trot", "talos_legs_walk"])
def test_csqp_structured_riccati_equals_dense(name):
    """SolverCSQP's factorization (the shared Q-function plus σ I + Cᵀ diag(ρ) C) and its back-substitutions
    (the shared linear terms plus −σ dᵏ + Cᵀ w) give the same iterates with and without the structure, on
    the hard-constrained gaits (torque limits, friction cones, CoP, joint limits)."""
    def solve(structured, fixed_rho=False):
        sc = scenarios.build(name, constrained=True, knots=6)
        solver = locomo.SolverCSQP(sc.problem)
        solver.use_structure = structured
        if fixed_rho:
            solver.rho_update_interval = solver.max_qp_iter + 1
        solver.solve(sc.init_xs, sc.init_us, 1)
        return solver

    # one SQP step: its QPs run hundreds of ADMM iterations, each a back-substitution through the shared
    # linear terms and rollout (later QPs stop where rounding decides, docs/performance.md)
    a, b = solve(True), solve(False)
    assert a.iter == b.iter == 1 and a.qp_iterations_total == b.qp_iterations_total > 10
    assert a.cost == pytest.approx(b.cost, rel=1e-9)
    assert close(a.xs, b.xs, 1e-8) and close(a.us, b.us, 1e-8)
    # the multipliers with ρ fixed: the adaptive ρ updates are discrete decisions (a residual ratio
    # against adaptive_rho_tolerance), which rounding can flip. On talos_legs_walk, in 3 of 8 heap
    # layouts measured, one such flip left the adaptive runs' λ 2.8e-5 and y 4.4e-3 apart (x, u
    # 2e-11); with ρ fixed, λ and y agree to 3e-11 in all 8.
    a, b = solve(True, fixed_rho=True), solve(False, fixed_rho=True)
    assert a.qp_iterations_total == b.qp_iterations_total > 10
    assert a.cost == pytest.approx(b.cost, rel=1e-9)
    assert close(a.xs, b.xs, 1e-8) and close(a.us, b.us, 1e-8)
    assert close(a.lambdas, b.lambdas, 1e-7) and close(a.constraint_multipliers, b.constraint_multipliers, 1e-7)
