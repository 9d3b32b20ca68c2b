"""Finite differences on the manifold: perturb x through state.integrate, compare outputs through
state.diff (for next states) or plain subtraction (for vectors). Central differences, step eps."""
import numpy as np


def jacobian_x(fun, state, x, eps=1e-6, out_state=None):
    """d fun(x ⊕ dx) / d dx at dx = 0; fun returns a vector (or a state of out_state)."""
    f0 = fun(x)
    cols = []
    for i in range(state.ndx):
        e = np.zeros(state.ndx)
        e[i] = eps
        fp, fm = fun(state.integrate(x, e)), fun(state.integrate(x, -e))
        if out_state is not None:
            cols.append((out_state.diff(f0, fp) - out_state.diff(f0, fm)) / (2 * eps))
        else:
            cols.append((np.atleast_1d(fp) - np.atleast_1d(fm)) / (2 * eps))
    return np.array(cols).T


def jacobian_u(fun, u, eps=1e-6, out_state=None):
    """d fun(u) / du (Euclidean u)."""
    f0 = fun(u)
    cols = []
    for i in range(len(u)):
        e = np.zeros(len(u))
        e[i] = eps
        fp, fm = fun(u + e), fun(u - e)
        if out_state is not None:
            cols.append((out_state.diff(f0, fp) - out_state.diff(f0, fm)) / (2 * eps))
        else:
            cols.append((np.atleast_1d(fp) - np.atleast_1d(fm)) / (2 * eps))
    return np.array(cols).T.reshape(-1, len(u))


def check_action(model, x, u, tol=1e-5, eps=1e-6):
    """Checks Fx, Fu, Lx, Lu of an ActionModel (running node) against finite differences.
    Returns the max relative errors (dict) so tests can assert on each."""
    data = model.createData()
    model.calc(data, x, u)
    model.calcDiff(data, x, u)
    state = model.state

    def nxt(xx, uu):
        d = model.createData()
        model.calc(d, xx, uu)
        return d.xnext.copy(), d.cost

    Fx = jacobian_x(lambda xx: nxt(xx, u)[0], state, x, eps, out_state=state)
    Fu = jacobian_u(lambda uu: nxt(x, uu)[0], u, eps, out_state=state)
    Lx = jacobian_x(lambda xx: nxt(xx, u)[1], state, x, eps).ravel()
    Lu = jacobian_u(lambda uu: nxt(x, uu)[1], u, eps).ravel()
    return {
        "Fx": rel_err(data.Fx, Fx),
        "Fu": rel_err(data.Fu, Fu) if model.nu else 0.0,
        "Lx": rel_err(data.Lx, Lx),
        "Lu": rel_err(data.Lu, Lu) if model.nu else 0.0,
    }


def check_terminal(model, x, eps=1e-6):
    data = model.createData()
    model.calc(data, x)
    model.calcDiff(data, x)

    def cost(xx):
        d = model.createData()
        model.calc(d, xx)
        return d.cost

    return {"Lx": rel_err(data.Lx, jacobian_x(cost, model.state, x, eps).ravel())}


def check_differential(model, x, u, eps=1e-6):
    """Checks a DifferentialActionModel's Fx, Fu (accelerations) and Lx, Lu."""
    data = model.createData()
    model.calc(data, x, u)
    model.calcDiff(data, x, u)

    def ev(xx, uu):
        d = model.createData()
        model.calc(d, xx, uu)
        return d.xout.copy(), d.cost

    return {
        "Fx": rel_err(data.Fx, jacobian_x(lambda xx: ev(xx, u)[0], model.state, x, eps)),
        "Fu": rel_err(data.Fu, jacobian_u(lambda uu: ev(x, uu)[0], u, eps)) if model.nu else 0.0,
        "Lx": rel_err(data.Lx, jacobian_x(lambda xx: ev(xx, u)[1], model.state, x, eps).ravel()),
        "Lu": rel_err(data.Lu, jacobian_u(lambda uu: ev(x, uu)[1], u, eps).ravel()) if model.nu else 0.0,
    }


def rel_err(analytic, numeric):
    """max |a − n| / max(1, max |n|)"""
    analytic, numeric = np.asarray(analytic), np.asarray(numeric)
    assert analytic.shape == numeric.shape, (analytic.shape, numeric.shape)
    if analytic.size == 0:
        return 0.0
    return float(np.max(np.abs(analytic - numeric)) / max(1.0, np.max(np.abs(numeric))))
