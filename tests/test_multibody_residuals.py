"""Multibody residuals: values against Python Pinocchio / Crocoddyl, Jacobians against central finite
differences through the state manifold (standalone with ResidualEvaluator and inside the free and contact
dynamics), q/v/u dependence, no heap allocation, limits, bad input → ValueError."""
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import fd
import locomo
from locomo import robots

FD_TOL = 1e-6  # observed max relative errors: 1e-11 … 1e-8 (central differences, eps = 1e-6)
ROBOTS = ["anymal", "talos"]


@pytest.fixture(autouse=True)
def seed():
    np.random.seed(3)


_cache = {}


def setup(name):
    """(robot, state, actuation) for a robot of locomo.robots, cached."""
    if name not in _cache:
        robot = robots.load(name)
        state = locomo.StateMultibody(robot)
        _cache[name] = robot, state, locomo.Actuation.floating_base(state)
    return _cache[name]


def random_placement(max_angle=np.pi):
    """A random rigid transform whose rotation angle is uniform in [0, max_angle)."""
    axis = np.random.randn(3)
    axis /= np.linalg.norm(axis)
    angle = np.random.uniform(0, max_angle)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    M = np.eye(4)
    M[:3, :3] = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K  # Rodrigues
    M[:3, 3] = np.random.randn(3)
    return M


def frame_placement(state, frame, x):
    """World placement (4×4) of a frame at x, through a placement residual with identity reference."""
    r = locomo.ResidualEvaluator(locomo.ResidualFramePlacement(state, frame, np.eye(4))).calc(x).r
    # exp6 of (v, w): rotation by Rodrigues, translation V(w) v
    v, w = r[:3], r[3:]
    t = np.linalg.norm(w)
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if t < 1e-9:
        R, V = np.eye(3) + K, np.eye(3) + 0.5 * K
    else:
        R = np.eye(3) + np.sin(t) / t * K + (1 - np.cos(t)) / t ** 2 * K @ K
        V = np.eye(3) + (1 - np.cos(t)) / t ** 2 * K + (t - np.sin(t)) / t ** 3 * K @ K
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, V @ v
    return M


def kinematic_residuals(name):
    """One residual of each kinematic kind on the robot's first foot, random references."""
    _, state, actuation = setup(name)
    nu = actuation.nu
    foot = robots.feet(name)[0]
    return {
        "placement": locomo.ResidualFramePlacement(state, foot, random_placement(), nu),
        "translation": locomo.ResidualFrameTranslation(state, foot, np.random.randn(3), nu),
        "rotation": locomo.ResidualFrameRotation(state, foot, random_placement()[:3, :3], nu),
        "velocity_local": locomo.ResidualFrameVelocity(state, foot, np.random.randn(6), "local", nu),
        "velocity_world_aligned": locomo.ResidualFrameVelocity(state, foot, np.random.randn(6), "world_aligned", nu),
        "com": locomo.ResidualCoMPosition(state, np.random.randn(3), nu),
        "momentum": locomo.ResidualCentroidalMomentum(state, np.random.randn(6), nu),
    }


def aim_near(kind, residual, x):
    """Placement and rotation references within 2 rad of the frame's rotation at x: the rotation error
    stays away from π, where log3 is not differentiable (its branch cut) and finite differences fail."""
    if kind in ("placement", "rotation"):
        placement = frame_placement(residual.state, residual.frame, x) @ random_placement(max_angle=2.0)
        residual.reference = placement if kind == "placement" else placement[:3, :3]


DEPENDENCE = {  # (q, v, u)
    "placement": (True, False, False), "translation": (True, False, False), "rotation": (True, False, False),
    "velocity_local": (True, True, False), "velocity_world_aligned": (True, True, False),
    "com": (True, False, False), "momentum": (True, True, False),
}


# ------------------------------------------------------------------------------------------ standalone
@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("kind", list(DEPENDENCE))
def test_kinematic_residual_jacobians(name, kind):
    _, state, _ = setup(name)
    residual = kinematic_residuals(name)[kind]
    ev = locomo.ResidualEvaluator(residual)
    worst = 0.0
    for _ in range(3):
        x = state.rand()
        aim_near(kind, residual, x)
        Rx = ev.calcDiff(x).Rx.copy()
        numeric = fd.jacobian_x(lambda xx: ev.calc(xx).r.copy(), state, x)
        worst = max(worst, fd.rel_err(Rx, numeric))
        assert np.abs(Rx).max() > 1e-3  # not trivially zero
    assert worst < FD_TOL, f"{name} {kind}: max relative FD error {worst:.2e}"


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("kind", list(DEPENDENCE))
def test_dependence_flags(name, kind):
    _, state, _ = setup(name)
    residual = kinematic_residuals(name)[kind]
    q_dep, v_dep, u_dep = DEPENDENCE[kind]
    assert (residual.q_dependent, residual.v_dependent, residual.u_dependent) == (q_dep, v_dep, u_dep)
    d = locomo.ResidualEvaluator(residual).calcDiff(state.rand())
    nv = state.nv
    assert (np.abs(d.Rx[:, :nv]).max() > 0) == q_dep
    assert (np.abs(d.Rx[:, nv:]).max() > 0) == v_dep
    assert np.abs(d.Ru).max() == 0.0


def pinocchio_model(name):
    """The same robot in Python Pinocchio (built from the same URDF)."""
    pin = pytest.importorskip("pinocchio")
    info = robots.info(name)
    return pin, pin.buildModelFromUrdf(os.path.join(robots.robots_dir(), info.urdf), pin.JointModelFreeFlyer())


@pytest.mark.parametrize("name", ROBOTS)
def test_values_against_pinocchio(name):
    pin, model = pinocchio_model(name)
    data = model.createData()
    _, state, actuation = setup(name)
    res = kinematic_residuals(name)
    foot = robots.feet(name)[0]
    fid = model.getFrameId(foot)
    for _ in range(3):
        x = state.rand()
        q, v = x[:state.nq], x[state.nq:]
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacements(model, data)
        oMf = data.oMf[fid]
        r = {k: locomo.ResidualEvaluator(rr).calc(x).r.copy() for k, rr in res.items()}
        ref = res["placement"].reference
        expected = pin.log6(pin.SE3(ref[:3, :3], ref[:3, 3]).actInv(oMf)).vector
        np.testing.assert_allclose(r["placement"], expected, atol=1e-12)
        np.testing.assert_allclose(r["translation"], oMf.translation - res["translation"].reference, atol=1e-12)
        np.testing.assert_allclose(r["rotation"], pin.log3(res["rotation"].reference.T @ oMf.rotation), atol=1e-12)
        for rf, key in ((pin.LOCAL, "velocity_local"), (pin.LOCAL_WORLD_ALIGNED, "velocity_world_aligned")):
            vf = pin.getFrameVelocity(model, data, fid, rf).vector
            np.testing.assert_allclose(r[key], vf - res[key].reference, atol=1e-12)
        np.testing.assert_allclose(r["com"], pin.centerOfMass(model, data, q) - res["com"].reference, atol=1e-12)
        hg = pin.computeCentroidalMomentum(model, data, q, v).vector
        np.testing.assert_allclose(r["momentum"], hg - res["momentum"].reference, atol=1e-10)
        # the momentum is A_g v
        Ag = pin.computeCentroidalMap(model, data, q)
        np.testing.assert_allclose(r["momentum"] + res["momentum"].reference, Ag @ v, atol=1e-10)


def test_placement_residual_vanishes_at_its_reference():
    robot, state, _ = setup("anymal")
    x = state.zero()
    x[:state.nq] = robot.reference_configuration("standing")
    res = locomo.ResidualFramePlacement(state, "LF_FOOT", frame_placement(state, "LF_FOOT", x))
    assert np.abs(locomo.ResidualEvaluator(res).calc(x).r).max() < 1e-12
    # standing: ANYmal's feet are on the ground and the base 0.48 m above it
    t = locomo.ResidualFrameTranslation(state, "LF_FOOT", np.zeros(3))
    p = locomo.ResidualEvaluator(t).calc(x).r
    np.testing.assert_allclose(p, [0.3699, 0.1986, 0.0], atol=1e-3)


def test_no_allocation_in_calc_and_calcdiff():
    counter = os.path.join(os.path.dirname(locomo._core.__file__), "liblocomo_alloc_counter.so")
    if not os.path.exists(counter):
        pytest.skip("allocation counter library not built")
    script = textwrap.dedent(
        """
        import sys, numpy as np
        sys.path[:0] = [{tests!r}, {tests!r} + "/support"]
        import test_multibody_residuals as t
        counts = {{}}
        for name in t.ROBOTS:
            for kind, r in t.kinematic_residuals(name).items():
                ev = t.locomo.ResidualEvaluator(r)
                counts[name + kind] = ev._count_allocations(t.setup(name)[1].rand())
            for kind, (r, contacts, force) in t.contact_residuals(name).items():
                ev = t.locomo.ResidualEvaluator(r, contacts)
                ev.set_contact_force(contacts[0][0], force, np.ones((len(force), r.state.ndx)), np.ones((len(force), r.nu)))
                counts[name + kind] = ev._count_allocations(t.setup(name)[1].rand())
        print(counts)
        """
    ).format(tests=os.path.dirname(__file__))
    out = subprocess.run([sys.executable, "-c", script], env=dict(os.environ, LD_PRELOAD=counter),
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    counts = eval(out.stdout.strip().splitlines()[-1])
    assert len(counts) == 2 * len(DEPENDENCE) + 2 + 4
    assert all(c == 0 for c in counts.values()), counts


# ------------------------------------------------------------------------------------------ contacts
def contact_residuals(name):
    """{kind: (residual, contacts for ResidualEvaluator, a force)} on the robot's first foot."""
    _, state, actuation = setup(name)
    nu = actuation.nu
    foot = robots.feet(name)[0]
    if name == "anymal":
        c3 = [("foot", foot, 3)]
        return {
            "force": (locomo.ResidualContactForce(state, "foot", np.random.randn(3), nu), c3, np.random.randn(3)),
            "friction": (locomo.ResidualContactFrictionCone(state, "foot", locomo.FrictionCone(np.eye(3), 0.7), nu),
                         c3, np.random.randn(3)),
        }
    c6 = [("foot", foot, 6)]
    return {
        "force": (locomo.ResidualContactForce(state, "foot", np.random.randn(6), nu), c6, np.random.randn(6)),
        "friction": (locomo.ResidualContactFrictionCone(state, "foot", locomo.FrictionCone(np.eye(3), 0.7), nu), c6,
                     np.random.randn(6)),
        "wrench": (locomo.ResidualContactWrenchCone(state, "foot", locomo.WrenchCone(np.eye(3), 0.7, (0.1, 0.05)), nu),
                   c6, np.random.randn(6)),
        "cop": (locomo.ResidualContactCoPPosition(state, "foot", locomo.CoPSupport(np.eye(3), (0.1, 0.05)), nu), c6,
                np.random.randn(6)),
    }


@pytest.mark.parametrize("name", ROBOTS)
def test_contact_residuals_with_synthetic_forces(name):
    """r = A λ − b exactly, Rx = A ∂λ/∂x, Ru = A ∂λ/∂u; inactive contacts give λ = 0."""
    _, state, _ = setup(name)
    for kind, (res, contacts, force) in contact_residuals(name).items():
        ev = locomo.ResidualEvaluator(res, contacts)
        k = len(force)
        dfx, dfu = np.random.randn(k, state.ndx), np.random.randn(k, res.nu)
        ev.set_contact_force("foot", force, dfx, dfu)
        x = state.rand()
        d = ev.calcDiff(x)
        r, Rx, Ru = d.r.copy(), d.Rx.copy(), d.Ru.copy()
        if kind == "force":
            A, b = np.eye(k), res.reference
        else:
            cone = res.support if kind == "cop" else res.cone
            A, b = cone.A, np.zeros(res.nr)
        assert res.nr == A.shape[0]
        n = A.shape[1]
        np.testing.assert_allclose(r, A @ force[:n] - b, atol=1e-12)
        np.testing.assert_allclose(Rx, A @ dfx[:n], atol=1e-12)
        np.testing.assert_allclose(Ru, A @ dfu[:n], atol=1e-12)
        ev.set_contact_force("foot", force, dfx, dfu, active=False)
        d = ev.calcDiff(x)
        np.testing.assert_allclose(d.r, -b)
        assert np.abs(d.Rx).max() == 0 and np.abs(d.Ru).max() == 0


def contact_model(name, extra_costs=True):
    """Contact dynamics on every foot (3D for ANYmal, 6D for Talos) whose costs hold every residual."""
    _, state, actuation = setup(name)
    nu = actuation.nu
    six = name == "talos"
    contacts = locomo.ContactSet(state, nu)
    for f in robots.feet(name):
        contacts.add(f, locomo.ContactModel6D(state, f) if six else locomo.ContactModel3D(state, f))
    costs = locomo.CostSum(state, nu)
    foot = robots.feet(name)[0]
    R = np.linalg.qr(np.random.randn(3, 3))[0]
    R *= np.sign(np.linalg.det(R))
    costs.add("force", locomo.ResidualContactForce(state, foot, np.random.randn(6 if six else 3), nu), 1.0)
    costs.add("friction", locomo.ResidualContactFrictionCone(state, foot, locomo.FrictionCone(R, 0.6, 6), nu), 1.0)
    # the gaits' 4 facets (5 rows): a kernel of its own (times_force_rows)
    costs.add("friction4", locomo.ResidualContactFrictionCone(state, foot, locomo.FrictionCone(R, 0.6, 4), nu), 1.0)
    if six:
        costs.add("wrench", locomo.ResidualContactWrenchCone(state, foot, locomo.WrenchCone(R, 0.6, (0.1, 0.05)), nu), 1.0)
        costs.add("cop", locomo.ResidualContactCoPPosition(state, foot, locomo.CoPSupport(R, (0.1, 0.05)), nu), 1.0)
    if extra_costs:
        for kind, res in kinematic_residuals(name).items():
            costs.add(kind, res, 1.0)
    return locomo.DifferentialActionModelContactFwdDynamics(state, actuation, contacts, costs), state, costs


def aim_costs_near(costs, x):
    for kind in ("placement", "rotation"):
        if kind in costs:
            aim_near(kind, costs[kind].residual, x)


def residual_jacobian_errors(model, state, costs, x, u):
    """{cost name: (Rx error, Ru error)} of every cost term of a differential model against FD."""
    data = model.createData()
    model.calc(data, x, u)
    model.calcDiff(data, x, u)
    errors = {}
    for name in costs.names:
        rd = locomo.cost_residual_data(costs, data.costs, name)
        Rx, Ru = rd.Rx.copy(), rd.Ru.copy()

        def r_of(xx, uu):
            d = model.createData()
            model.calc(d, xx, uu)
            return locomo.cost_residual_data(costs, d.costs, name).r.copy()

        errors[name] = (fd.rel_err(Rx, fd.jacobian_x(lambda xx: r_of(xx, u), state, x)),
                        fd.rel_err(Ru, fd.jacobian_u(lambda uu: r_of(x, uu), u)))
    return errors


@pytest.mark.parametrize("name", ROBOTS)
def test_residuals_inside_contact_dynamics(name):
    """Every residual evaluated on the data the contact dynamics leave (the DataCollectorMultibody
    contract): Rx and Ru against finite differences of the whole node."""
    model, state, costs = contact_model(name)
    x, u = state.rand(), np.random.randn(model.nu)
    aim_costs_near(costs, x)
    errors = residual_jacobian_errors(model, state, costs, x, u)
    assert set(errors) >= {"force", "friction", "friction4", "placement", "momentum"}
    worst = max(max(e) for e in errors.values())
    assert worst < FD_TOL, errors


@pytest.mark.parametrize("name", ROBOTS)
def test_residuals_inside_free_dynamics(name):
    _, state, actuation = setup(name)
    costs = locomo.CostSum(state, actuation.nu)
    for kind, res in kinematic_residuals(name).items():
        costs.add(kind, res, 1.0)
    model = locomo.DifferentialActionModelFreeFwdDynamics(state, actuation, costs)
    x = state.rand()
    aim_costs_near(costs, x)
    errors = residual_jacobian_errors(model, state, costs, x, np.random.randn(actuation.nu))
    worst = max(max(e) for e in errors.values())
    assert worst < FD_TOL, errors


def test_contact_force_residual_reads_the_dynamics_forces():
    model, state, costs = contact_model("anymal", extra_costs=False)
    x, u = state.rand(), np.random.randn(model.nu)
    data = model.createData()
    model.calc(data, x, u)
    foot = robots.feet("anymal")[0]
    reference = costs["force"].residual.reference
    np.testing.assert_allclose(locomo.cost_residual_data(costs, data.costs, "force").r,
                               data.contact_force(foot).force - reference, atol=1e-12)


# ------------------------------------------------------------------------------------------ cones
def test_cones_match_crocoddyl():
    """Same rows as Crocoddyl's cones (whose box is the full foot size); our unilateral row is −f_n ≤ 0
    where Crocoddyl bounds +f_n from below."""
    crocoddyl = pytest.importorskip("crocoddyl")
    R = np.linalg.qr(np.random.randn(3, 3))[0]
    R *= np.sign(np.linalg.det(R))
    for nf in (4, 6, 8):
        for inner in (True, False):
            ours = locomo.WrenchCone(R, 0.7, (0.1, 0.05), nf, inner)
            theirs = crocoddyl.WrenchCone(R, 0.7, np.array([0.2, 0.1]), nf, inner)
            sign = np.ones(ours.nr)
            sign[nf] = -1
            np.testing.assert_allclose(ours.A, sign[:, None] * theirs.A, atol=1e-14)
            ours = locomo.FrictionCone(R, 0.7, nf, inner)
            np.testing.assert_allclose(ours.A, sign[:nf + 1, None] * crocoddyl.FrictionCone(R, 0.7, nf, inner).A,
                                       atol=1e-14)
    np.testing.assert_allclose(locomo.CoPSupport(R, (0.1, 0.05)).A,
                               crocoddyl.CoPSupport(R, np.array([0.2, 0.1])).A, atol=1e-14)


def test_friction_cone_geometry():
    """Rows ≤ 0 exactly for forces inside the (inner) pyramid; a force outside the true cone violates."""
    mu = 0.5
    R = np.eye(3)
    cone = locomo.FrictionCone(R, mu, 4, True)
    assert cone.nr == 5 and np.all(cone.ub == 0) and np.all(np.isneginf(cone.lb))
    mu_inner = mu * np.cos(np.pi / 4)
    for _ in range(200):
        fn = np.random.uniform(0.1, 10)
        ft = np.random.uniform(-1, 1, 2) * mu_inner * fn
        assert np.all(cone.A @ np.array([*ft, fn]) <= 1e-12)
    assert np.max(cone.A @ np.array([0.6, 0.0, 1.0])) > 0  # |f_t| = 0.6 > μ f_n
    assert np.max(cone.A @ np.array([0.0, 0.0, -1.0])) > 0  # pulling
    # outer approximation: the cone's boundary force along x is on the facet
    outer = locomo.FrictionCone(R, mu, 4, False)
    assert abs(np.max(outer.A @ np.array([mu, 0.0, 1.0]))) < 1e-12
    # a rotated surface: the same force expressed in the contact frame
    Rz = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # normal along contact x
    tilted = locomo.FrictionCone(Rz, mu)
    np.testing.assert_allclose(tilted.A @ (Rz @ np.array([0.1, 0.1, 1.0])), cone.A @ np.array([0.1, 0.1, 1.0]))
    bounded = locomo.FrictionCone(R, mu, 4, True, 5.0, 50.0)
    assert bounded.lb[4] == -50.0 and bounded.ub[4] == -5.0


def test_wrench_cone_geometry():
    """A foot pressing with its CoP inside the box and a small yaw torque is inside the cone; CoP outside the
    box or a large yaw torque is not (the CoP residual says the same for the CoP)."""
    L, W, mu = 0.1, 0.05, 0.7
    cone = locomo.WrenchCone(np.eye(3), mu, (L, W))
    cop = locomo.CoPSupport(np.eye(3), (L, W))
    assert cone.nr == 17 and cop.nr == 4

    def wrench(px, py, fz=100.0, tz=0.0, fx=0.0, fy=0.0):
        # τ = p × f for a force f at the CoP p = (px, py, 0), plus a yaw torque
        return np.array([fx, fy, fz, py * fz, -px * fz, tz + px * fy - py * fx])

    for px, py in [(0.0, 0.0), (0.09, 0.04), (-0.09, -0.04)]:
        w = wrench(px, py)
        assert np.all(cone.A @ w <= 1e-9) and np.all(cop.A @ w <= 1e-9)
    for px, py in [(0.11, 0.0), (0.0, -0.06)]:
        w = wrench(px, py)
        assert np.max(cone.A @ w) > 0 and np.max(cop.A @ w) > 0
    # yaw: τ_max = μ'(L+W) f_z for f_t = 0, τ_x = τ_y = 0
    tz_max = mu * np.cos(np.pi / 4) * (L + W) * 100.0
    assert np.all(cone.A @ wrench(0, 0, tz=0.99 * tz_max) <= 1e-9)
    assert np.max(cone.A @ wrench(0, 0, tz=1.01 * tz_max)) > 0
    assert np.max(cone.A @ wrench(0, 0, tz=-1.01 * tz_max)) > 0


# ------------------------------------------------------------------------------------------ limits
def test_state_limits():
    robot, state, actuation = setup("anymal")
    nv = state.nv
    lb, ub = locomo.limits.state_bounds(state)
    assert lb.shape == (state.ndx,)
    assert np.all(np.isinf(lb[:6])) and np.all(np.isinf(ub[:6]))  # free flyer
    np.testing.assert_allclose(lb[6:nv], robot.lower_position_limit[7:])
    np.testing.assert_allclose(ub[6:nv], robot.upper_position_limit[7:])
    np.testing.assert_allclose(ub[nv + 6:], robot.velocity_limit[6:])
    np.testing.assert_allclose(lb[nv + 6:], -robot.velocity_limit[6:])
    residual, activation = locomo.limits.state_limits(state, actuation.nu)
    rdata, adata = residual.createData(), activation.createData()

    def cost(x):
        locomo.residual_calc(residual, rdata, x, np.zeros(actuation.nu))
        activation.calc(adata, rdata.r)
        return adata.a

    x = state.zero()
    x[:state.nq] = robot.reference_configuration("standing")
    assert cost(x) == 0.0  # the reference configuration is within the limits
    x[7] = robot.upper_position_limit[7] + 0.1  # LF_HAA 0.1 rad beyond its limit
    x[state.nq + 8] = robot.velocity_limit[8] + 2.0  # LF_KFE 2 rad/s too fast
    assert cost(x) == pytest.approx(0.5 * (0.1 ** 2 + 2.0 ** 2))
    lb2, ub2 = locomo.limits.state_bounds(state, position_margin=0.05, velocity_scale=0.5)
    np.testing.assert_allclose(ub2[6:nv], ub[6:nv] - 0.05)
    np.testing.assert_allclose(ub2[nv:], ub[nv:] * 0.5)
    with pytest.raises(ValueError):
        locomo.limits.state_bounds(state, position_margin=10.0)


def test_torque_limits():
    robot, state, actuation = setup("talos")
    lb, ub = locomo.limits.torque_bounds(actuation)
    np.testing.assert_allclose(ub, robot.effort_limit[6:])
    np.testing.assert_allclose(lb, -robot.effort_limit[6:])
    assert ub[0] == 100.0  # leg_left_1_joint
    residual, activation = locomo.limits.torque_limits(actuation, scale=0.5)
    assert residual.nu == actuation.nu and activation.nr == actuation.nu
    np.testing.assert_allclose(activation.ub, 0.5 * ub)


# ------------------------------------------------------------------------------------------ bad input
def test_bad_input():
    _, state, actuation = setup("anymal")
    nu = actuation.nu
    with pytest.raises(ValueError, match="LF_FOOT"):  # suggestion
        locomo.ResidualFrameTranslation(state, "LF_FOT", np.zeros(3), nu)
    with pytest.raises(ValueError, match="size 2, expected 3"):
        locomo.ResidualFrameTranslation(state, "LF_FOOT", np.zeros(2), nu)
    with pytest.raises(ValueError, match="4×4"):
        locomo.ResidualFramePlacement(state, "LF_FOOT", np.eye(3), nu)
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(ValueError, match="not a rotation"):
        locomo.ResidualFramePlacement(state, "LF_FOOT", bad, nu)
    with pytest.raises(ValueError, match="not a rotation"):
        locomo.ResidualFrameRotation(state, "LF_FOOT", np.diag([1.0, 1.0, -1.0]), nu)  # a reflection
    with pytest.raises(ValueError, match="last row"):
        locomo.ResidualFramePlacement(state, "LF_FOOT", np.ones((4, 4)), nu)
    with pytest.raises(ValueError, match="NaN"):
        locomo.ResidualCoMPosition(state, np.array([0.0, np.nan, 0.0]), nu)
    with pytest.raises(ValueError, match="reference_frame"):
        locomo.ResidualFrameVelocity(state, "LF_FOOT", np.zeros(6), "world", nu)
    with pytest.raises(ValueError, match="size 3, expected 6"):
        locomo.ResidualCentroidalMomentum(state, np.zeros(3), nu)
    with pytest.raises(ValueError, match="size 3 .* or 6"):
        locomo.ResidualContactForce(state, "LF", np.zeros(4), nu)
    res = locomo.ResidualFrameTranslation(state, "LF_FOOT", np.zeros(3), nu)
    with pytest.raises(ValueError, match="size 4, expected 3"):
        res.reference = np.zeros(4)
    # cones
    for mu in (0.0, -0.5, np.inf):
        with pytest.raises(ValueError, match="mu"):
            locomo.FrictionCone(np.eye(3), mu)
        with pytest.raises(ValueError, match="mu"):
            locomo.WrenchCone(np.eye(3), mu, (0.1, 0.05))
    with pytest.raises(ValueError, match="nfacets"):
        locomo.FrictionCone(np.eye(3), 0.7, 5)
    with pytest.raises(ValueError, match="not a rotation"):
        locomo.FrictionCone(2 * np.eye(3), 0.7)
    with pytest.raises(ValueError, match="3×3"):
        locomo.FrictionCone(np.eye(4), 0.7)
    with pytest.raises(ValueError, match="box"):
        locomo.WrenchCone(np.eye(3), 0.7, (0.1,))
    with pytest.raises(ValueError, match="> 0"):
        locomo.CoPSupport(np.eye(3), (0.1, -0.05))
    with pytest.raises(ValueError, match="normal force"):
        locomo.FrictionCone(np.eye(3), 0.7, 4, True, 10.0, 5.0)
    # contacts the node does not have, or of the wrong kind
    cone = locomo.ResidualContactFrictionCone(state, "LF", locomo.FrictionCone(np.eye(3), 0.7), nu)
    with pytest.raises(ValueError, match="no contacts"):
        locomo.ResidualEvaluator(cone)
    with pytest.raises(ValueError, match="closest: LF_"):
        locomo.ResidualEvaluator(cone, [("LF_contact", "LF_FOOT", 3)])
    wrench = locomo.ResidualContactWrenchCone(state, "LF", locomo.WrenchCone(np.eye(3), 0.7, (0.1, 0.05)), nu)
    with pytest.raises(ValueError, match="6D contact"):
        locomo.ResidualEvaluator(wrench, [("LF", "LF_FOOT", 3)])
    force6 = locomo.ResidualContactForce(state, "LF", np.zeros(6), nu)
    with pytest.raises(ValueError, match="dimension 3"):
        locomo.ResidualEvaluator(force6, [("LF", "LF_FOOT", 3)])
    with pytest.raises(ValueError, match="frame"):
        locomo.ResidualEvaluator(cone, [("LF", "LF_FOT", 3)])
    ev = locomo.ResidualEvaluator(cone, [("LF", "LF_FOOT", 3)])
    with pytest.raises(ValueError, match="size 2, expected 3"):
        ev.set_contact_force("LF", np.zeros(2))
    with pytest.raises(ValueError, match="size 3, expected 37"):
        ev.calc(np.zeros(3))
    with pytest.raises(ValueError, match="multibody data"):
        res.createData()  # no shared multibody data outside a multibody node
    with pytest.raises(TypeError):
        locomo.ResidualCoMPosition(locomo.StateVector(4), np.zeros(3), 0)


@pytest.mark.parametrize("name", ["anymal", "talos", "icub", "solo12"])
def test_state_difference_jacobian_structure(name):
    """Jdiff(x0, x1, second) and both Jintegrate blocks are blockdiag(D, ±I) with D of size
    dense_jacobian_block (the free-flyer): the state costs and the Euler chain rule rely on it."""
    _, state, _ = setup(name) if name in ROBOTS else (None, locomo.StateMultibody(robots.load(name)), None)
    k = state.dense_jacobian_block
    assert k == 6  # floating base, all other joints 1-dof
    for _ in range(5):
        x, dx = state.rand(), np.random.randn(state.ndx)
        for J in (state.Jdiff(state.rand(), x, "second"), state.Jintegrate(x, dx, "first"),
                  state.Jintegrate(x, dx, "second")):
            np.testing.assert_array_equal(J[k:, k:], np.eye(state.ndx - k))
            np.testing.assert_array_equal(J[:k, k:], 0.0)
            np.testing.assert_array_equal(J[k:, :k], 0.0)
            assert np.abs(J[:k, :k] - np.eye(k)).max() > 1e-3  # the SE(3) block is not trivial


@pytest.mark.parametrize("name", ROBOTS)
def test_state_and_control_costs_gauss_newton(name):
    """The structured Gauss–Newton terms of state and control costs equal the dense Σ w Rxᵀ diag(a'') Rx."""
    _, state, actuation = setup(name)
    nu = actuation.nu
    xref, x, u = state.rand(), state.rand(), np.random.randn(nu)
    w_x = np.random.rand(state.ndx) + 0.1
    lb, ub = -0.3 * np.ones(state.ndx), 0.3 * np.ones(state.ndx)  # some rows violate the bounds
    costs = locomo.CostSum(state, nu)
    costs.add("weighted", locomo.ResidualState(state, xref, nu), 0.7, locomo.ActivationWeightedQuadratic(w_x))
    costs.add("bounds", locomo.ResidualState(state, xref, nu), 2.0, locomo.ActivationQuadraticBarrier(lb, ub))
    costs.add("control", locomo.ResidualControl(state, np.zeros(nu)), 0.1)
    model = locomo.DifferentialActionModelFreeFwdDynamics(state, actuation, costs)
    data = model.createData()
    model.calc(data, x, u)
    model.calcDiff(data, x, u)
    r = state.diff(xref, x)
    Rx = state.Jdiff(xref, x, "second")
    viol = np.minimum(r - lb, 0) + np.maximum(r - ub, 0)
    Lx = 0.7 * Rx.T @ (w_x * r) + 2.0 * Rx.T @ viol
    Lxx = 0.7 * Rx.T @ np.diag(w_x) @ Rx + 2.0 * Rx.T @ np.diag((viol != 0).astype(float)) @ Rx
    np.testing.assert_allclose(data.Lx, Lx, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(data.Lxx, Lxx, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(data.Lu, 0.1 * u, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(data.Luu, 0.1 * np.eye(nu), rtol=1e-12, atol=1e-14)
    assert np.count_nonzero(viol) > 0


@pytest.mark.parametrize("name", ROBOTS)
def test_contact_costs_gauss_newton(name):
    """The contact residuals' Gauss–Newton terms, added through the cost sum's stacked rows
    √(w Arrᵢᵢ) (Rxᵢ, Ruᵢ), equal the dense Σ Rxᵀ Arr Rx, Rxᵀ Arr Ru, Ruᵀ Arr Ru (quadratic and barrier
    activations, some rows active)."""
    model, state, costs = contact_model(name, extra_costs=False)
    foot = robots.feet(name)[0]
    cone = locomo.FrictionCone(np.eye(3), 0.3, 4)
    costs.add("cone_barrier", locomo.ResidualContactFrictionCone(state, foot, cone, model.nu), 3.0,
              locomo.ActivationQuadraticBarrier(cone.lb, cone.ub))
    x, u = state.rand(), np.random.randn(model.nu)
    data = model.createData()
    model.calc(data, x, u)
    model.calcDiff(data, x, u)
    Lx, Lu = np.zeros(state.ndx), np.zeros(model.nu)
    Lxx, Lxu, Luu = np.zeros((state.ndx, state.ndx)), np.zeros((state.ndx, model.nu)), np.zeros((model.nu, model.nu))
    active_rows = 0
    for term in costs.names:
        rd = locomo.cost_residual_data(costs, data.costs, term)
        r, Rx, Ru = rd.r, rd.Rx, rd.Ru
        w = costs[term].weight
        if term == "cone_barrier":
            Ar = np.minimum(r - cone.lb, 0) + np.maximum(r - cone.ub, 0)
            arr = (Ar != 0).astype(float)
            active_rows += int(arr.sum())
        else:
            Ar, arr = r, np.ones(len(r))
        Lx += w * Rx.T @ Ar
        Lu += w * Ru.T @ Ar
        Lxx += w * Rx.T @ (arr[:, None] * Rx)
        Lxu += w * Rx.T @ (arr[:, None] * Ru)
        Luu += w * Ru.T @ (arr[:, None] * Ru)
    assert active_rows > 0
    for got, want in ((data.Lx, Lx), (data.Lu, Lu), (data.Lxx, Lxx), (data.Lxu, Lxu), (data.Luu, Luu)):
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())
