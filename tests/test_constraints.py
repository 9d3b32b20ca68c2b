"""Hard constraints and SolverCSQP: the sets' projections, the constraint rows' Jacobians against finite
differences on the manifold (Euler, RK4, impulse and terminal nodes), the solver against IPOPT (CasADi) on
small problems and against FDDP when no constraint is active, infeasible problems, bad input."""
import numpy as np
import pytest

import fd
import locomo
from locomo import gaits, robots

casadi = pytest.importorskip("casadi")


# ------------------------------------------------------------------ sets
def test_box_projection_and_distance():
    box = locomo.BoxSet([-1.0, 0.0, -np.inf], [1.0, 0.0, 2.0])
    z = np.array([3.0, -0.5, 5.0])
    assert np.allclose(box.project(z), [1.0, 0.0, 2.0])
    assert box.distance(z) == pytest.approx(3.0)
    assert box.distance(np.array([0.5, 0.0, -10.0])) == 0.0
    assert np.allclose(locomo.BoxSet.negative_orthant(2).project([1.0, -1.0]), [0.0, -1.0])
    assert np.allclose(locomo.BoxSet.equality(2).project([1.0, -1.0]), [0.0, 0.0])


@pytest.mark.parametrize("dim", [2, 3, 5])
def test_second_order_cone_projection_is_the_euclidean_one(dim):
    cone = locomo.SecondOrderCone(dim)
    rng = np.random.default_rng(dim)
    for _ in range(200):
        z = rng.normal(size=dim) * 3
        p = cone.project(z)
        # p in the cone, z − p in the polar cone, ⟨z − p, p⟩ = 0 (Moreau): the projection's optimality
        assert np.linalg.norm(p[:-1]) <= p[-1] + 1e-12
        r = z - p
        assert np.linalg.norm(r[:-1]) <= -r[-1] + 1e-9
        assert abs(r @ p) < 1e-9
        assert cone.distance(z) == pytest.approx(np.abs(r).max(), abs=1e-12)
        assert np.allclose(cone.project(p), p)


def test_bad_sets():
    with pytest.raises(ValueError, match="lb\\[0\\]"):
        locomo.BoxSet([1.0], [0.0])
    with pytest.raises(ValueError, match="NaN"):
        locomo.BoxSet([np.nan], [0.0])
    with pytest.raises(ValueError, match="size"):
        locomo.BoxSet([0.0, 0.0], [1.0])
    with pytest.raises(ValueError, match="dimension"):
        locomo.SecondOrderCone(1)
    with pytest.raises(ValueError):
        locomo.BoxSet.equality(0)


def test_stack_checks_sizes_and_names():
    state = locomo.StateVector(4)
    stack = locomo.ConstraintStack(state, 2)
    stack.add("u", locomo.ResidualControl(state, np.zeros(2)), locomo.BoxSet([-1, -1], [1, 1]))
    with pytest.raises(ValueError, match="exists"):
        stack.add("u", locomo.ResidualControl(state, np.zeros(2)), locomo.BoxSet([-1, -1], [1, 1]))
    with pytest.raises(ValueError, match="rows"):
        stack.add("x", locomo.ResidualState(state, np.zeros(4), 2), locomo.SecondOrderCone(3))
    with pytest.raises(ValueError, match="nu"):
        stack.add("x", locomo.ResidualState(state, np.zeros(4), 3), locomo.BoxSet.equality(4))
    with pytest.raises(ValueError, match="no constraint named"):
        stack.set_active("missing", False)
    assert stack.nc == 2 and stack.names == ["u"]
    model = locomo.ActionModelLQR.random(4, 3, seed=1)
    with pytest.raises(ValueError, match="nu"):
        model.constraints = stack


# ------------------------------------------------------------------ Jacobians of the rows
def _contact_nodes(integrator):
    gait = gaits.QuadrupedGait(robots.load("anymal"), integrator=integrator, constrained=True)
    support = gait.support_node(1e-2, gait.feet)
    impulse = gait.touchdown_node(gait.feet[:2], [])
    # a row that reads the node's Pinocchio workspace (frame placements), not only its data
    foot = gait.feet[0]
    support.constraints.add("foot_height", locomo.ResidualFrameTranslation(gait.state, foot, np.zeros(3), gait.nu),
                            locomo.BoxSet([-np.inf, -np.inf, 0.0], [np.inf, np.inf, np.inf]))
    return gait, support, impulse


def _row_jacobians(model, x, u=None):
    data = model.createData()
    if u is None:
        model.calcConstraintsDiff(data, x)
    else:
        model.calcConstraintsDiff(data, x, u)

    def rows_x(xx):
        d = model.createData()
        model.calcConstraints(d, xx) if u is None else model.calcConstraints(d, xx, u)
        return d.c.copy()

    Cx = fd.jacobian_x(rows_x, model.state, x)
    out = {"Cx": fd.rel_err(data.Cx, Cx)}
    if u is not None and model.nu:
        def rows_u(uu):
            d = model.createData()
            model.calcConstraints(d, x, uu)
            return d.c.copy()
        out["Cu"] = fd.rel_err(data.Cu, fd.jacobian_u(rows_u, u))
    return out, data


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_constraint_jacobians_match_finite_differences(integrator):
    gait, support, impulse = _contact_nodes(integrator)
    state = gait.state
    for seed in range(3):
        x = state.rand(seed)
        x[state.nq:] *= 0.3
        u = np.random.default_rng(seed).normal(size=support.nu) * 5
        errors, data = _row_jacobians(support, x, u)
        assert support.nc > 0 and np.abs(data.Cu).max() > 0
        assert errors["Cx"] < 1e-6 and errors["Cu"] < 1e-6, errors
        errors, data = _row_jacobians(impulse, x)
        assert impulse.nc > 0 and np.abs(data.Cx).max() > 0
        assert errors["Cx"] < 1e-6, errors
        errors, _ = _row_jacobians(support, x)  # as a terminal node
        assert errors["Cx"] < 1e-6, errors


# ------------------------------------------------------------------ against IPOPT
def _solve_ipopt(build, x0, T, nx, nu, init_x, init_u):
    """IPOPT (CasADi) on min Σ ℓ(x_t, u_t) + ℓ_T(x_T) s.t. x_{t+1} = f(x_t, u_t), x_0 = x0 and the
    problem's constraints; build(opti, X, U) adds cost, dynamics and constraints."""
    opti = casadi.Opti()
    X, U = opti.variable(nx, T + 1), opti.variable(nu, T)
    opti.subject_to(X[:, 0] == x0)
    build(opti, X, U)
    opti.set_initial(X, np.array(init_x).T)
    opti.set_initial(U, np.array(init_u).T)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "tol": 1e-12, "acceptable_tol": 1e-12,
                                                 "sb": "yes", "max_iter": 3000})
    sol = opti.solve()
    return np.array(sol.value(X)).T.reshape(T + 1, nx), np.array(sol.value(U)).T.reshape(T, nu), sol.value(opti.f)


def _point_mass_problem(T=30, dt=0.05, mu=0.4):
    """A 1-kg point mass pushed by a force in a friction cone (u = (f_x, f_y, μ f_z) ∈ SOC(3)), to a target."""
    m, g = 1.0, np.array([0, 0, -9.81])
    A = np.eye(6)
    A[:3, 3:] = dt * np.eye(3)
    scale = np.diag([1, 1, 1 / mu]) / m  # acceleration per control
    B = np.vstack([dt * dt * scale, dt * scale])
    f = np.concatenate([dt * dt * g, dt * g])
    target = np.array([1.0, 0.5, 0.3, 0, 0, 0])
    Q, R = 1.0 * np.eye(6), 1e-2 * np.eye(3)
    q = -Q @ target
    state = locomo.StateVector(6)
    models = []
    for _ in range(T):
        model = locomo.ActionModelLQR(A, B, Q * dt, R * dt, np.zeros((6, 3)), f, q * dt, np.zeros(3))
        stack = locomo.ConstraintStack(state, 3)
        stack.add("cone", locomo.ResidualControl(state, np.zeros(3)), locomo.SecondOrderCone(3))
        model.constraints = stack
        models.append(model)
    terminal = locomo.ActionModelLQR(A, B, 100 * Q, R, np.zeros((6, 3)), f, 100 * q, np.zeros(3))
    problem = locomo.ShootingProblem(np.zeros(6), models, terminal)

    def build(opti, X, U):
        cost = 0
        for t in range(T):
            x, u = X[:, t], U[:, t]
            cost += dt * (0.5 * casadi.dot(x, Q @ x) + 0.5 * casadi.dot(u, R @ u) + casadi.dot(q, x))
            opti.subject_to(X[:, t + 1] == A @ x + B @ u + f)
            opti.subject_to(u[0] ** 2 + u[1] ** 2 <= u[2] ** 2)
            opti.subject_to(u[2] >= 0)
        x = X[:, T]
        opti.minimize(cost + 100 * (0.5 * casadi.dot(x, Q @ x) + casadi.dot(q, x)))

    return problem, build


def _cartpole_problem(T=40, dt=0.05, force_limit=3.0, cart_limit=0.35):
    """Cart-pole swinging its pole up with |f| ≤ force_limit and |p| ≤ cart_limit (symplectic Euler)."""
    mc, mp, l, g = 1.0, 0.1, 0.5, 9.81
    state = locomo.StateVector(4)
    target = np.array([0.0, np.pi, 0.0, 0.0])
    wx, wu, wT = 1.0, 1e-2, 100.0

    def node(terminal):
        costs = locomo.CostSum(state, 1)
        costs.add("state", locomo.ResidualState(state, target, 1), wT if terminal else wx)
        if not terminal:
            costs.add("control", locomo.ResidualControl(state, np.zeros(1)), wu)
        dam = locomo.DifferentialActionModelCartpole(costs, mc, mp, l, g)
        model = locomo.IntegratedActionModelEuler(dam, dt)
        stack = locomo.ConstraintStack(state, 1)
        stack.add("cart", locomo.ResidualState(state, np.zeros(4), 1),
                  locomo.BoxSet([-cart_limit, -np.inf, -np.inf, -np.inf], [cart_limit, np.inf, np.inf, np.inf]))
        model.constraints = stack
        if not terminal:
            model.set_control_bounds([-force_limit], [force_limit])
        return model

    problem = locomo.ShootingProblem(np.zeros(4), [node(False) for _ in range(T)], node(True))

    def accel(x, u):
        s, c, w = casadi.sin(x[1]), casadi.cos(x[1]), x[3]
        den = mc + mp * s * s
        return casadi.vertcat((u[0] + mp * s * (l * w * w + g * c)) / den,
                              -(u[0] * c + mp * l * w * w * s * c + (mc + mp) * g * s) / (l * den))

    def build(opti, X, U):
        cost = 0
        for t in range(T):
            x, u = X[:, t], U[:, t]
            cost += dt * (0.5 * wx * casadi.sumsqr(x - target) + 0.5 * wu * casadi.sumsqr(u))
            v_next = x[2:] + dt * accel(x, u)
            opti.subject_to(X[:, t + 1] == casadi.vertcat(x[:2] + dt * v_next, v_next))
            opti.subject_to(opti.bounded(-force_limit, u[0], force_limit))
        for t in range(T + 1):
            opti.subject_to(opti.bounded(-cart_limit, X[0, t], cart_limit))
        opti.minimize(cost + 0.5 * wT * casadi.sumsqr(X[:, T] - target))

    return problem, build


@pytest.mark.parametrize("make", [_point_mass_problem, _cartpole_problem], ids=["point_mass_cone", "cartpole_limits"])
def test_csqp_matches_ipopt(make):
    problem, build = make()
    solver = locomo.SolverCSQP(problem)
    solver.termination_tolerance = 1e-9
    solver.th_primal = 1e-9
    assert solver.solve([], [], 300), solver.status_message
    T, nx, nu = problem.T, problem.x0.size, problem.running_models[0].nu
    xs, us, cost = _solve_ipopt(build, problem.x0, T, nx, nu, solver.xs, solver.us)
    # warm-started at locomo's optimum, IPOPT stays there: a KKT point of the same problem
    assert np.abs(np.array(solver.xs) - xs).max() < 1e-5
    assert np.abs(np.array(solver.us) - us).max() < 1e-5
    assert solver.cost == pytest.approx(cost, rel=1e-7)
    assert solver.constraint_violation <= 1e-6
    # an active constraint, or the test would show nothing
    assert max(np.abs(y).max() for y in solver.constraint_multipliers if y.size) > 1e-3


def test_csqp_from_trivial_start_agrees_with_ipopt_from_the_same():
    problem, build = _point_mass_problem()
    T = problem.T
    init_x, init_u = [problem.x0] * (T + 1), [np.zeros(3)] * T
    solver = locomo.SolverCSQP(problem)
    assert solver.solve(init_x, init_u, 300), solver.status_message
    xs, us, cost = _solve_ipopt(build, problem.x0, T, 6, 3, init_x, init_u)
    assert solver.cost == pytest.approx(cost, rel=1e-5)
    assert np.abs(np.array(solver.us) - us).max() < 1e-4


# ------------------------------------------------------------------ against the unconstrained solvers
def test_inactive_constraints_give_the_fddp_solution():
    gait = gaits.QuadrupedGait(robots.load("anymal"), constrained=True)
    x0 = gait.x_default.copy()
    nodes = [gait.support_node(1e-2, gait.feet, gait.com(x0) + [0.02, 0, 0]) for _ in range(20)]
    for node in nodes:
        for name in node.constraints.names:
            node.constraints.set_active(name, False)
        node.set_control_bounds(-np.full(node.nu, np.inf), np.full(node.nu, np.inf))
    problem = gait.problem(x0, nodes)
    fddp = locomo.SolverFDDP(problem)
    fddp.th_stop = 1e-20
    fddp.solve([x0] * 20, problem.quasi_static([x0] * 19), 100)
    csqp = locomo.SolverCSQP(problem)
    csqp.termination_tolerance = 1e-10
    assert csqp.solve([x0] * 20, problem.quasi_static([x0] * 19), 300), csqp.status_message
    assert np.abs(np.array(csqp.xs) - np.array(fddp.xs)).max() < 1e-8
    assert np.abs(np.array(csqp.us) - np.array(fddp.us)).max() < 1e-8
    assert csqp.qp_iterations == 1  # no rows: the QP is the LQR


def test_infeasible_constraints_are_reported():
    state = locomo.StateVector(2)
    models = []
    for _ in range(10):
        model = locomo.ActionModelLQR(np.eye(2), np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2)), np.zeros(2),
                                      np.zeros(2), np.zeros(2))
        stack = locomo.ConstraintStack(state, 2)
        stack.add("u_above", locomo.ResidualControl(state, np.zeros(2)), locomo.BoxSet([1, -np.inf], [np.inf, np.inf]))
        stack.add("u_below", locomo.ResidualControl(state, np.zeros(2)), locomo.BoxSet([-np.inf, -np.inf], [-1, np.inf]))
        model.constraints = stack
        models.append(model)
    problem = locomo.ShootingProblem(np.zeros(2), models, models[0])
    solver = locomo.SolverCSQP(problem)
    assert not solver.solve([], [], 100)
    assert solver.status == "infeasible"
    assert "largest violation" in solver.status_message and "'u_" in solver.status_message
    assert solver.constraint_violation >= 0.99


def test_out_of_iterations_is_not_infeasible():
    problem, _ = _point_mass_problem(T=30)
    solver = locomo.SolverCSQP(problem)
    assert not solver.solve([], [], 1)
    assert solver.status == "max_iterations" and "reached max_iter" in solver.status_message


def test_threads_give_the_serial_solution():
    problem, _ = _point_mass_problem()
    solver = locomo.SolverCSQP(problem)
    solver.solve([], [], 50)
    xs1 = np.array(solver.xs)
    problem.nthreads = 2
    solver2 = locomo.SolverCSQP(problem)
    solver2.solve([], [], 50)
    assert np.abs(np.array(solver2.xs) - xs1).max() < 1e-10


def test_settings_are_validated():
    problem, _ = _point_mass_problem(T=3)
    solver = locomo.SolverCSQP(problem)
    for name, value in [("termination_tolerance", -1.0), ("rho_init", np.nan), ("admm_alpha", 2.0),
                        ("max_qp_iter", 0), ("alphas", []), ("sigma", 0.0)]:
        fresh = locomo.SolverCSQP(problem)
        setattr(fresh, name, value)
        with pytest.raises(ValueError, match=name):
            fresh.solve([], [], 2)
    assert solver.solve([], [], 100)


# ------------------------------------------------------------------ constrained scenarios
@pytest.mark.parametrize("name, knots", [("anymal_jump", 10), ("talos_legs_walk", 8)])
def test_constrained_gaits_stay_within_the_limits(name, knots):
    """Hard torque limits, friction cones (forces and touchdown impulses), CoP: the plan's ratios ≤ 1,
    where the unconstrained FDDP plan of the same scenario exceeds at least one of them."""
    from locomo import scenarios
    free = scenarios.build(name, knots=knots)
    fddp = locomo.SolverFDDP(free.problem)
    fddp.solve(free.init_xs, free.init_us, 100)
    free_ratios = free.summary(fddp)
    sc = scenarios.build(name, knots=knots, constrained=True)
    solver = locomo.SolverCSQP(sc.problem)
    # the KKT residual's last decade below 1e-5 takes a number of iterations that depends on rounding
    # (docs/performance.md): the limits are what this test is about
    solver.termination_tolerance = 1e-5
    assert solver.solve(sc.init_xs, sc.init_us, 300), solver.status_message
    assert solver.kkt <= 1e-5 and solver.constraint_violation <= 1e-6
    ratios = sc.summary(solver)
    assert ratios["max_torque_ratio"] <= 1 + 1e-6
    # absolute: a foot lifting off carries 0.1 N, where 1e-6 N of rounding is a ratio of 1 + 1e-5
    assert ratios["max_friction_excess"] <= 1e-5
    assert max(free_ratios["max_torque_ratio"], free_ratios["max_friction_ratio"]) > 1.01


def test_constrained_centroidal_jump_respects_its_cones():
    from locomo import scenarios
    sc = scenarios.build("talos_jump_forward", constrained=True)
    solver = locomo.SolverCSQP(sc.problem)
    assert solver.solve(sc.init_xs, sc.init_us, 200), solver.status_message
    summary = sc.summary(solver)
    assert summary["max_friction_ratio"] <= 1 + 1e-6
    assert summary["min_normal_force_N"] >= -1e-6
    assert summary["dynamics_residual"] <= 1e-8


def test_cli_solve_constrained(tmp_path):
    import json
    from locomo import cli
    assert cli.main(["solve", "anymal_trot", "--constrained", "--knots", "6", "--quiet", "--out", str(tmp_path)]) == 0
    summary = json.loads(next(tmp_path.glob("*.json")).read_text())
    assert summary["solver"] == "csqp" and summary["constrained"] and summary["converged"]
    for key in ("max_torque_ratio", "max_friction_ratio", "max_friction_excess", "max_cop_ratio", "kkt",
                "constraint_violation"):
        assert key in summary
    assert summary["max_friction_excess"] <= 1e-5
    assert cli.main(["solve", "cartpole", "--constrained", "--out", str(tmp_path)]) == 2  # no constrained variant


# ------------------------------------------------------------------ the box solvers against each other
def _torque_limited_jump(knots):
    from locomo import scenarios
    sc = scenarios.build("anymal_jump", knots=knots)
    effort = robots.load("anymal").effort_limit[6:]
    for m in sc.problem.running_models:
        if m.nu:
            m.set_control_bounds(-effort, effort)
    return sc.problem, sc.init_xs, sc.init_us


def _force_limited_cartpole():
    problem, _ = _cartpole_problem()
    for m in list(problem.running_models) + [problem.terminal_model]:
        m.constraints = None  # the force bounds only
    return problem, [], []


@pytest.mark.parametrize("make", [_force_limited_cartpole, lambda: _torque_limited_jump(10)], ids=["cartpole", "anymal_jump"])
def test_box_kkt_box_fddp_and_csqp_agree_on_control_bounds(make):
    """Box-KKT (projected Newton on the whole horizon), Box-FDDP (projected Newton per node) and CSQP (the
    bounds as ADMM rows) on the same control-bounded problem: one optimum, with active bounds."""
    solutions = {}
    for cls in (locomo.SolverBoxKKT, locomo.SolverBoxFDDP, locomo.SolverCSQP):
        problem, xs, us = make()
        solver = cls(problem)
        if cls is locomo.SolverCSQP:  # its last decade below 1e-5 takes a rounding-dependent iteration count
            solver.termination_tolerance = 1e-5
        else:
            solver.th_stop = 1e-16
        assert solver.solve(xs, us, 500), (cls.__name__, solver.status_message)
        solutions[cls.__name__] = solver
    reference = solutions["SolverBoxKKT"]
    bounds_hit = sum(int(np.sum((np.abs(u - m.u_ub) < 1e-9) | (np.abs(u - m.u_lb) < 1e-9)))
                     for u, m in zip(reference.us, reference.problem.running_models) if m.nu)
    assert bounds_hit > 0
    for name, solver in solutions.items():
        assert solver.cost == pytest.approx(reference.cost, rel=1e-8), name
        gap = max(np.abs(np.asarray(a) - np.asarray(b)).max() for a, b in zip(solver.us, reference.us) if len(a))
        assert gap < 1e-4, (name, gap)


def test_constraints_refuse_parts_of_another_node_or_robot():
    gait = gaits.QuadrupedGait(robots.load("anymal"))
    node = gait.support_node(0.01, gait.feet[:2])  # LF, RF in contact
    stack = locomo.ConstraintStack(gait.state, gait.nu)
    stack.add("f", locomo.ResidualContactFrictionSOC(gait.state, "RH_FOOT_contact", np.eye(3), 0.7, gait.nu),
              locomo.SecondOrderCone(3))
    node.constraints = stack
    with pytest.raises(ValueError, match="unknown contact 'RH_FOOT_contact'"):
        locomo.ShootingProblem(gait.x_default, [node], node)
    hyq = gaits.QuadrupedGait(robots.load("hyq"))
    with pytest.raises(ValueError, match="hyq"):
        node.constraints = locomo.ConstraintStack(hyq.state, hyq.nu)
    with pytest.raises(ValueError, match="mu"):
        locomo.ResidualContactFrictionSOC(gait.state, "LF_FOOT_contact", np.eye(3), -1.0, gait.nu)
    with pytest.raises(ValueError, match="gravity contains NaN"):
        robots.load("anymal").with_gravity([0.0, np.nan, 0.0])
    assert np.allclose(robots.load("anymal").with_gravity([0.0, 0.0, 0.0]).gravity, 0.0)
