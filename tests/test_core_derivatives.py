"""Every core model, residual, activation and integrator: analytical derivatives against finite
differences taken through the state's integrate, at random points (one generic test per kind)."""
import numpy as np
import pytest

import locomo
from fd import check_action, check_differential, check_terminal, jacobian_u, jacobian_x, rel_err

RNG = np.random.default_rng(0)
TOL = 2e-6


def cartpole(terminal=False):
    return locomo.DifferentialActionModelCartpole.with_default_costs(np.array([0.0, np.pi, 0.0, 0.0]), terminal)


def rich_costs_model():
    """Cart-pole with every activation in its cost sum (checks CostSum's Gauss–Newton sums)."""
    state = locomo.StateVector(4)
    costs = locomo.CostSum(state, 1)
    xref = RNG.standard_normal(4)
    costs.add("quad", locomo.ResidualState(state, xref, 1), 1.3)
    costs.add("weighted", locomo.ResidualState(state, xref, 1), 0.7,
              locomo.ActivationWeightedQuadratic(np.array([1.0, 2.0, 3.0, 4.0])))
    costs.add("barrier", locomo.ResidualState(state, np.zeros(4), 1), 2.0,
              locomo.ActivationQuadraticBarrier(-0.3 * np.ones(4), 0.3 * np.ones(4)))
    costs.add("smooth", locomo.ResidualControl(state, np.array([0.2])), 0.5, locomo.ActivationSmoothAbs(1))
    costs.add("wbarrier", locomo.ResidualControl(state, np.zeros(1)), 1.0,
              locomo.ActivationWeightedQuadraticBarrier(np.array([-0.1]), np.array([0.1]), np.array([3.0])))
    return locomo.DifferentialActionModelCartpole(costs)


def action_models():
    lqr = locomo.ActionModelLQR.random(5, 3, seed=2)
    return {
        "unicycle": locomo.ActionModelUnicycle(),
        "lqr": lqr,
        "euler-cartpole": locomo.IntegratedActionModelEuler(cartpole(), 0.05),
        "rk4-cartpole": locomo.IntegratedActionModelRK4(cartpole(), 0.05),
        "euler-rich-costs": locomo.IntegratedActionModelEuler(rich_costs_model(), 0.05),
        "rk4-rich-costs": locomo.IntegratedActionModelRK4(rich_costs_model(), 0.05),
        "rk4-3-steps-cartpole": locomo.IntegratedActionModelRK4(cartpole(), 0.05, 3),
        "rk4-3-steps-rich-costs": locomo.IntegratedActionModelRK4(rich_costs_model(), 0.05, 3),
    }


@pytest.mark.parametrize("name", list(action_models()))
@pytest.mark.parametrize("trial", range(3))
def test_action_model_derivatives(name, trial):
    model = action_models()[name]
    x, u = model.state.rand(), RNG.standard_normal(model.nu)
    errors = check_action(model, x, u)
    assert max(errors.values()) < TOL, errors
    assert check_terminal(model, x)["Lx"] < TOL


@pytest.mark.parametrize("trial", range(3))
def test_differential_model_derivatives(trial):
    for model in (cartpole(), rich_costs_model()):
        x, u = model.state.rand(), RNG.standard_normal(model.nu)
        errors = check_differential(model, x, u)
        assert max(errors.values()) < TOL, errors


def test_gauss_newton_hessian_is_exact_for_linear_residuals():
    """Euler cart-pole: state/control residuals are linear, so Lxx, Luu, Lxu are exact Hessians."""
    model = action_models()["euler-cartpole"]
    x, u = model.state.rand(), RNG.standard_normal(1)
    data = model.createData()
    model.calc(data, x, u)
    model.calcDiff(data, x, u)

    def grads(xx, uu):
        d = model.createData()
        model.calc(d, xx, uu)
        model.calcDiff(d, xx, uu)
        return np.concatenate([d.Lx, d.Lu])

    Hx = jacobian_x(lambda xx: grads(xx, u), model.state, x)
    Hu = jacobian_u(lambda uu: grads(x, uu), u)
    assert rel_err(data.Lxx, Hx[:4]) < TOL
    assert rel_err(data.Lxu, Hu[:4]) < TOL
    assert rel_err(data.Luu, Hu[4:]) < TOL


ACTIVATIONS = {
    "quadratic": lambda: locomo.ActivationQuadratic(4),
    "weighted": lambda: locomo.ActivationWeightedQuadratic(np.array([1.0, 0.5, 2.0, 0.0])),
    "barrier": lambda: locomo.ActivationQuadraticBarrier(-0.5 * np.ones(4), 0.5 * np.ones(4)),
    "weighted-barrier": lambda: locomo.ActivationWeightedQuadraticBarrier(-0.5 * np.ones(4), 0.5 * np.ones(4),
                                                                          np.array([1.0, 2.0, 3.0, 4.0])),
    "smooth-abs": lambda: locomo.ActivationSmoothAbs(4),
}


@pytest.mark.parametrize("name", list(ACTIVATIONS))
def test_activation_derivatives(name):
    act = ACTIVATIONS[name]()
    for _ in range(5):
        r = RNG.standard_normal(4)
        d = act.createData()
        act.calc(d, r)
        act.calcDiff(d, r)

        def value(rr):
            dd = act.createData()
            act.calc(dd, rr)
            return dd.a

        def grad(rr):
            dd = act.createData()
            act.calc(dd, rr)
            act.calcDiff(dd, rr)
            return dd.Ar.copy()

        assert rel_err(d.Ar, jacobian_u(value, r).ravel()) < TOL
        assert rel_err(d.Arr, jacobian_u(grad, r)) < 1e-5


def test_activation_values():
    r = np.array([1.0, -2.0, 0.1, 0.0])
    d = locomo.ActivationQuadratic(4).createData()
    locomo.ActivationQuadratic(4).calc(d, r)
    assert d.a == pytest.approx(0.5 * (1 + 4 + 0.01))
    b = locomo.ActivationQuadraticBarrier(-0.5 * np.ones(4), 0.5 * np.ones(4))
    db = b.createData()
    b.calc(db, r)
    assert db.a == pytest.approx(0.5 * (0.5**2 + 1.5**2))
    s = locomo.ActivationSmoothAbs(4)
    ds = s.createData()
    s.calc(ds, r)
    assert ds.a == pytest.approx(np.sqrt(1 + r @ r))


@pytest.mark.parametrize("nx", [3, 6])
def test_state_vector_manifold(nx):
    state = locomo.StateVector(nx)
    x0, x1 = state.rand(), state.rand()
    dx = state.diff(x0, x1)
    np.testing.assert_allclose(state.integrate(x0, dx), x1, atol=1e-14)
    np.testing.assert_allclose(state.Jdiff(x0, x1, "first"), -np.eye(nx))
    np.testing.assert_allclose(state.Jdiff(x0, x1, "second"), np.eye(nx))
    np.testing.assert_allclose(state.Jintegrate(x0, dx, "first"), np.eye(nx))


def test_residual_derivatives():
    state = locomo.StateVector(4)
    for res in (locomo.ResidualState(state, RNG.standard_normal(4), 2), locomo.ResidualControl(state, RNG.standard_normal(2))):
        x, u = state.rand(), RNG.standard_normal(2)
        d = res.createData()
        locomo.residual_calc(res, d, x, u, diff=True)

        def r_of(xx, uu):
            dd = res.createData()
            locomo.residual_calc(res, dd, xx, uu)
            return dd.r.copy()

        assert rel_err(d.Rx, jacobian_x(lambda xx: r_of(xx, u), state, x)) < TOL
        assert rel_err(d.Ru, jacobian_u(lambda uu: r_of(x, uu), u)) < TOL
