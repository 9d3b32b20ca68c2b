"""The centroidal model (issue 17, thesis ch. 2): exact derivatives, the GMM feasibility activation,
solves of contact sequences, and clear errors for bad input."""
import os
import subprocess
import sys

import numpy as np
import pytest

import locomo
from locomo import centroidal, feasibility
from locomo.contacts import Contact, ContactSequence, Phase
from locomo.scenarios import centroidal as scenarios

MASS = 90.0
DT = 0.05


def random_rotation(rng):
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    return q if np.linalg.det(q) > 0 else -q


@pytest.fixture
def node():
    """A node with a 6D foot and a 3D hand at random placements, every kind of cost, random (x, u)."""
    rng = np.random.default_rng(1)
    state = locomo.StateVector(9, 6)
    contacts = locomo.CentroidalContactSet([
        locomo.CentroidalContact("left_sole_link", "6d", random_rotation(rng), rng.standard_normal(3)),
        locomo.CentroidalContact("gripper_right_base_link", "3d", random_rotation(rng), rng.standard_normal(3))])
    costs = locomo.CostSum(state, contacts.nu)
    costs.add("momentum", locomo.ResidualState(state, np.zeros(9), contacts.nu), 1.0,
              locomo.ActivationWeightedQuadratic(np.r_[np.zeros(3), np.full(6, 2.0)]))
    costs.add("forces", locomo.ResidualControl(state, np.zeros(contacts.nu)), 1e-3)
    hand = contacts.contacts[1]
    cone = locomo.FrictionCone(hand.rotation, 0.5)
    costs.add("friction", locomo.ResidualContactForceLinear(state, contacts, hand.frame, cone.A), 10.0,
              locomo.ActivationQuadraticBarrier(cone.lb, cone.ub))
    for c in contacts.contacts:
        gmm = centroidal.gmm_activation(feasibility.load("talos", c.frame))
        costs.add(f"feasibility_{c.frame}", locomo.ResidualCoMInContactFrame(state, contacts, c.frame), 1.0, gmm)
    model = locomo.ActionModelCentroidal(state, contacts, MASS, DT, costs)
    x = rng.standard_normal(9)
    u = 100 * rng.standard_normal(contacts.nu)
    return model, x, u


def central_difference(f, z, h):
    cols = []
    for i in range(z.size):
        e = np.zeros(z.size)
        e[i] = h
        cols.append((np.asarray(f(z + e)) - np.asarray(f(z - e))) / (2 * h))
    return np.array(cols).T


def test_dynamics_are_the_symplectic_euler_step_of_the_centroidal_equations(node):
    model, x, u = node
    d = model.createData()
    model.calc(d, x, u)
    c, cd, L = x[:3], x[3:6], x[6:]
    f_foot, tau_foot, f_hand = u[:3], u[3:6], u[6:9]
    p = [ct.position for ct in model.contacts.contacts]
    cdd = (f_foot + f_hand) / MASS + np.array([0, 0, -9.81])
    Ldot = np.cross(p[0] - c, f_foot) + tau_foot + np.cross(p[1] - c, f_hand)
    cd_next = cd + DT * cdd
    np.testing.assert_allclose(d.xnext, np.r_[c + DT * cd_next, cd_next, L + DT * Ldot], rtol=1e-14, atol=1e-12)


def test_Fx_Fu_Lx_Lu_match_finite_differences(node):
    model, x, u = node
    d = model.createData()

    def step(xx, uu):
        model.calc(d, xx, uu)
        return d.xnext.copy()

    def cost(xx, uu):
        model.calc(d, xx, uu)
        return d.cost

    model.calc(d, x, u)
    model.calcDiff(d, x, u)
    Fx, Fu, Lx, Lu = d.Fx.copy(), d.Fu.copy(), d.Lx.copy(), d.Lu.copy()
    Fx_fd = central_difference(lambda z: step(z, u), x, 1e-6)
    Fu_fd = central_difference(lambda z: step(x, z), u, 1e-3)
    Lx_fd = central_difference(lambda z: [cost(z, u)], x, 1e-6)[0]
    Lu_fd = central_difference(lambda z: [cost(x, z)], u, 1e-4)[0]
    # the dynamics are bilinear: central differences are exact up to rounding
    assert np.max(np.abs(Fx - Fx_fd)) < 1e-8
    assert np.max(np.abs(Fu - Fu_fd)) < 1e-9
    assert np.max(np.abs(Lx - Lx_fd)) < 1e-6 * max(1.0, np.max(np.abs(Lx)))
    assert np.max(np.abs(Lu - Lu_fd)) < 1e-6 * max(1.0, np.max(np.abs(Lu)))
    # Gauss–Newton Hessian: positive semi-definite
    H = np.block([[d.Lxx, d.Lxu], [d.Lxu.T, d.Luu]])
    assert np.min(np.linalg.eigvalsh(0.5 * (H + H.T))) > -1e-9 * np.max(np.abs(H))


def test_terminal_node_keeps_the_state_and_differentiates_its_cost(node):
    model, x, u = node
    d = model.createData()
    model.calc(d, x)
    np.testing.assert_array_equal(d.xnext, x)

    def cost(z):
        model.calc(d, z)
        return [d.cost]

    model.calc(d, x)
    model.calcDiff(d, x)
    np.testing.assert_allclose(d.Lx, central_difference(cost, x, 1e-6)[0], atol=1e-6)
    np.testing.assert_array_equal(d.Fx, np.eye(9))


def test_friction_cone_residual_is_the_exact_coulomb_cone():
    rng = np.random.default_rng(2)
    state = locomo.StateVector(9, 6)
    R = random_rotation(rng)
    contacts = locomo.CentroidalContactSet([locomo.CentroidalContact("foot", "3d", R, np.zeros(3))])
    r = locomo.ResidualContactForceLinear.friction_cone(state, contacts, "foot", 0.3)
    data = r.createData()
    f = rng.standard_normal(3)
    locomo.residual_calc(r, data, np.zeros(9), f)
    locomo.residual_calc(r, data, np.zeros(9), f, True)
    t1, t2, n = R.T
    np.testing.assert_allclose(data.r, [t1 @ f, t2 @ f, 0.3 * n @ f], atol=1e-14)
    np.testing.assert_allclose(data.Ru, np.diag([1, 1, 0.3]) @ R.T, atol=1e-15)
    # the linearized cone of the same frame accepts a force well inside the exact cone, rejects one outside
    cone = locomo.FrictionCone(R, 0.3)
    inside, outside = R @ [0.1, 0.1, 1.0], R @ [0.5, 0.0, 1.0]
    assert np.all(cone.A @ inside <= cone.ub) and not np.all(cone.A @ outside <= cone.ub)


@pytest.mark.parametrize("frame", ["left_sole_link", "right_sole_link", "gripper_left_base_link",
                                   "gripper_right_base_link"])
def test_gmm_activation_matches_the_python_model_with_exact_gradient_and_psd_hessian(frame):
    model = feasibility.load("talos", frame)
    act = centroidal.gmm_activation(model)
    data = act.createData()
    rng = np.random.default_rng(3)
    points = np.r_[model.sample(20, seed=4) + 0.05 * rng.standard_normal((20, 3)),
                   model.means + rng.standard_normal(model.means.shape)]
    worst_gradient = 0.0
    for r in points:
        act.calc(data, r)
        assert data.a == pytest.approx(-model.log_density(r), rel=1e-12, abs=1e-12)
        act.calcDiff(data, r)
        g = central_difference(lambda z: [(act.calc(data, z), data.a)[1]], r, 1e-6)[0]
        act.calcDiff(data, r)
        worst_gradient = max(worst_gradient, np.max(np.abs(data.Ar - g)) / max(1.0, np.max(np.abs(g))))
        np.testing.assert_allclose(data.Ar, -model.gradient(r), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(data.Arr, model.cost_hessian_approximation(r), rtol=1e-9, atol=1e-9)
        assert np.min(np.linalg.eigvalsh(data.Arr)) > 0
    assert worst_gradient < 1e-6


def test_gmm_activation_is_finite_far_from_the_data_and_samples_score_higher_than_one_metre_away():
    rng = np.random.default_rng(5)
    for frame in ("left_sole_link", "right_sole_link"):
        model = feasibility.load("talos", frame)
        act = centroidal.gmm_activation(model)
        data = act.createData()

        def log_density(r):
            act.calc(data, r)
            return -data.a

        far = np.array([30.0, -40.0, 50.0])
        act.calcDiff(data, far)
        assert np.isfinite(data.a) and np.all(np.isfinite(data.Ar)) and np.all(np.isfinite(data.Arr))
        pts = model.sample(500, seed=6)
        d = rng.standard_normal(pts.shape)
        away = pts + d / np.linalg.norm(d, axis=1, keepdims=True)
        lp = np.array([log_density(p) for p in pts])
        la = np.array([log_density(p) for p in away])
        assert np.mean(lp > la) > 0.97, frame


def small_stairs(steps=1):
    return scenarios.stairs_sequence(steps=steps, start=0.4, end=0.6)


@pytest.mark.parametrize("with_feasibility", [True, False])
def test_solve_converges_with_exact_dynamics_and_a_bounded_friction_ratio(with_feasibility):
    plan = centroidal.build(small_stairs(), "talos", DT, with_feasibility=with_feasibility)
    solver = centroidal.solve(plan, max_iter=100)
    assert solver.status == "converged", solver.status_message
    xs, us = list(solver.xs), list(solver.us)
    assert plan.dynamics_residual(xs, us) <= 1e-8
    assert solver.gap_norm <= 1e-8
    np.testing.assert_allclose(xs[-1][3:], 0.0, atol=5e-3)        # at rest
    np.testing.assert_allclose(xs[-1][:3], plan.x_final[:3], atol=5e-3)
    assert plan.max_friction_ratio(us) < 1.1                    # a penalty, not a hard constraint


@pytest.mark.parametrize("name", ["talos_stairs", "talos_stairs_handrail", "talos_jump_forward"])
def test_scenarios_converge_and_the_feasibility_term_raises_the_minimum_log_density(name):
    from locomo import scenarios as registry

    measures = {}
    for flag in (True, False):
        sc = registry.build(name, feasibility=flag)
        solver = locomo.SolverFDDP(sc.problem)
        solver.solve(sc.init_xs, sc.init_us, sc.max_iter)
        assert solver.status == "converged", (name, flag, solver.status_message)
        measures[flag] = sc.summary(solver)
        assert measures[flag]["dynamics_residual"] <= 1e-8
        assert measures[flag]["max_friction_ratio"] < 1.01        # penalized, not constrained
        assert measures[flag]["min_normal_force_N"] > -1e-3
    assert measures[True]["min_log_density"] > measures[False]["min_log_density"] + 1.0


def test_terminal_costs_rest_and_optional_final_com():
    plan = centroidal.build(small_stairs(), "talos", DT)
    assert plan.problem.terminal_model.costs.names == ["rest", "final_com", "feasibility_right_sole_link",
                                                       "feasibility_left_sole_link"]
    free = centroidal.build(small_stairs(), "talos", DT, weights=centroidal.CentroidalWeights(final_com=0.0))
    assert "final_com" not in free.problem.terminal_model.costs.names
    solver = centroidal.solve(free)
    assert solver.status == "converged"
    np.testing.assert_allclose(solver.xs[-1][3:], 0.0, atol=5e-3)   # at rest, wherever the feasibility puts it


def test_flight_phase_has_no_controls_and_keeps_momentum():
    plan = centroidal.build(scenarios.jump_forward_sequence(ground=0.5, landed=0.5), "talos", DT,
                            with_feasibility=False)
    flight = [t for t in range(plan.T) if plan.contact_sets[t].nu == 0]
    assert len(flight) == round(0.3 / DT)
    solver = centroidal.solve(plan, max_iter=200)
    assert solver.status == "converged", solver.status_message
    xs = np.array(solver.xs)
    for t in flight:   # ballistic: L constant, c̈ = g
        np.testing.assert_allclose(xs[t + 1, 6:], xs[t, 6:], atol=1e-10)
        np.testing.assert_allclose(xs[t + 1, 3:6] - xs[t, 3:6], [0, 0, -9.81 * DT], atol=1e-10)
    assert np.ptp(xs[:, 0]) > 0.25   # it jumped forward


def test_solve_allocates_no_heap_memory():
    counter = os.path.join(os.path.dirname(locomo._core.__file__), "liblocomo_alloc_counter.so")
    if not os.path.exists(counter):
        pytest.skip("allocation counter library not built")
    script = (
        "import locomo\nfrom locomo import centroidal\nfrom locomo.scenarios import centroidal as s\n"
        "plan = centroidal.build(s.stairs_sequence(steps=1, start=0.4, end=0.6), 'talos', 0.05)\n"
        "solver = locomo.SolverFDDP(plan.problem)\nxs, us = plan.warm_start()\nsolver.solve(xs, us, 5)\n"
        "print(solver._count_solve_allocations(xs, us, 5))\n")
    out = subprocess.run([sys.executable, "-c", script], env=dict(os.environ, LD_PRELOAD=counter),
                         capture_output=True, text=True, check=True)
    assert int(out.stdout.split()[-1]) == 0


def test_bad_input_raises_clear_value_errors():
    state = locomo.StateVector(9, 6)
    R, p = np.eye(3), np.zeros(3)
    with pytest.raises(ValueError, match="kind must be '3d' or '6d'"):
        locomo.CentroidalContact("foot", "2d", R, p)
    with pytest.raises(ValueError, match="position has size 2"):
        locomo.CentroidalContact("foot", "3d", R, np.zeros(2))
    with pytest.raises(ValueError, match="position contains NaN"):
        locomo.CentroidalContact("foot", "3d", R, [0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match="rotation is not a rotation"):
        locomo.CentroidalContact("foot", "3d", 2 * R, p)
    with pytest.raises(ValueError, match="appears twice"):
        locomo.CentroidalContactSet([locomo.CentroidalContact("foot", "3d", R, p)] * 2)
    contacts = locomo.CentroidalContactSet([locomo.CentroidalContact("foot", "3d", R, p)])
    with pytest.raises(ValueError, match="unknown contact frame 'hand'.*foot"):
        locomo.ResidualCoMInContactFrame(state, contacts, "hand")
    with pytest.raises(ValueError, match="A has 6 columns, expected 3"):
        locomo.ResidualContactForceLinear(state, contacts, "foot", np.ones((2, 6)))
    with pytest.raises(ValueError, match="state must be StateVector\\(9, 6\\)"):
        locomo.ActionModelCentroidal(locomo.StateVector(9), contacts, MASS, DT)
    with pytest.raises(ValueError, match="mass must be finite and > 0"):
        locomo.ActionModelCentroidal(state, contacts, np.nan, DT)
    with pytest.raises(ValueError, match="costs nu"):
        locomo.ActionModelCentroidal(state, contacts, MASS, DT, locomo.CostSum(state, 6))
    other = locomo.CentroidalContactSet([locomo.CentroidalContact("foot", "3d", R, p)])
    costs = locomo.CostSum(state, 3)
    costs.add("com", locomo.ResidualCoMInContactFrame(state, other, "foot"), 1.0)
    with pytest.raises(ValueError, match="another contact set"):
        locomo.ActionModelCentroidal(state, contacts, MASS, DT, costs)
    model = locomo.ActionModelCentroidal(state, contacts, MASS, DT)
    with pytest.raises(ValueError, match="u has size 2, expected 3"):
        model.calc(model.createData(), np.zeros(9), np.zeros(2))
    with pytest.raises(ValueError, match="x contains NaN"):
        model.calc(model.createData(), np.full(9, np.nan), np.zeros(3))
    cov = [np.eye(3)]
    with pytest.raises(ValueError, match="weights must sum to 1"):
        locomo.ActivationGMMNegLogDensity([0.5], np.zeros((1, 3)), cov)
    with pytest.raises(ValueError, match="covariances\\[0\\] is not positive definite"):
        locomo.ActivationGMMNegLogDensity([1.0], np.zeros((1, 3)), [-np.eye(3)])
    with pytest.raises(ValueError, match="covariances \\(one per component\\) has size 1, expected 2"):
        locomo.ActivationGMMNegLogDensity([0.5, 0.5], np.zeros((2, 3)), cov)
    with pytest.raises(ValueError, match="means contains NaN"):
        locomo.ActivationGMMNegLogDensity([1.0], np.full((1, 3), np.nan), cov)
    # the builder: unknown frames for the robot, a bad dt
    seq = ContactSequence([Phase(1.0, [Contact("no_such_frame", np.eye(4))])])
    with pytest.raises(ValueError, match="unknown frame 'no_such_frame'"):
        centroidal.build(seq, "talos", DT)
    with pytest.raises(ValueError, match="not a whole number of time steps"):
        centroidal.build(small_stairs(), "talos", 0.03)
    with pytest.raises(ValueError, match="x0 must be 9 finite numbers"):
        centroidal.build(small_stairs(), "talos", DT, x0=np.full(9, np.nan))


def test_cli_solves_a_centroidal_scenario_with_and_without_feasibility(tmp_path):
    from locomo import results
    from locomo.cli import main

    assert main(["solve", "talos_jump_forward", "--no-feasibility", "--quiet", "--out", str(tmp_path)]) == 0
    arrays, summary = results.load(tmp_path / "talos_jump_forward_no_feasibility")
    assert summary["feasibility_term"] is False and summary["dynamics_residual"] <= 1e-8
    assert arrays["com"].shape == (summary["nodes"] + 1, 3)
    frames = list(arrays["contact_frame_names"])
    assert arrays["contact_force_world"].shape == (summary["nodes"], len(frames), 3)
    flight = arrays["contact_active"].sum(axis=1) == 0
    assert flight.sum() == 6 and np.all(np.isnan(arrays["contact_force_world"][flight]))
    assert arrays["linear_momentum"].shape == arrays["angular_momentum"].shape == (summary["nodes"] + 1, 3)
    assert main(["solve", "unicycle", "--no-feasibility", "--out", str(tmp_path)]) == 2
    assert main(["solve", "talos_stairs", "--knots", "3", "--out", str(tmp_path)]) == 2


def test_jump_com_dips_with_the_feasibility_term():
    """Thesis ch. 2: with the learned feasibility the CoM dips before take-off and after landing (measured
    0.877 → 0.765 m and 0.757 m); without it the plan keeps the CoM up and leaves the ground from 1.22 m
    ("very long legs")."""
    import locomo
    from locomo import scenarios

    def heights(feasibility):
        sc = scenarios.build("talos_jump_forward", feasibility=feasibility)
        solver = locomo.SolverFDDP(sc.problem)
        assert solver.solve(sc.init_xs, sc.init_us, 200), solver.status_message
        extras = sc.extras(solver)
        z, flight = extras["com"][:, 2], np.where(extras["contact_active"].sum(axis=1) == 0)[0]
        return z[0], z[:flight[0]].min(), z[flight[0]], z[flight[-1] + 1:].min()

    z0, before, takeoff, after = heights(True)
    assert before < z0 - 0.05 and after < z0 - 0.05
    z0_free, before_free, takeoff_free, _ = heights(False)
    assert before_free > z0_free - 0.01 and takeoff_free > takeoff + 0.1
