"""Contact-constrained whole-body dynamics: free / contact forward dynamics, impulses.

Derivatives against central finite differences through the state manifold; the KKT solutions against
Python Pinocchio's own forwardDynamics / impulseDynamics; physics sanity (momentum, standing still);
bad input → ValueError."""
import os

import numpy as np
import pinocchio as pin
import pytest

import fd
import locomo
from robots_for_tests import ROBOTS, feet, load, pinocchio_model, robots_dir

FD_TOL = 1e-6  # observed max relative errors are 1e-10 … 3e-8


@pytest.fixture(autouse=True)
def seed():
    np.random.seed(7)


def costs_for(state, nu):
    """A state and a control cost, so Lx, Lu are non-trivial."""
    costs = locomo.CostSum(state, nu)
    costs.add("state", locomo.ResidualState(state, state.rand(), nu), 1.0)
    if nu:
        costs.add("control", locomo.ResidualControl(state, np.random.randn(nu)), 0.1)
    return costs


def anymal_contacts(state, nu, gains=(0.0, 0.0), frame="local"):
    contacts = locomo.ContactSet(state, nu)
    for f in feet("anymal"):
        contacts.add(f, locomo.ContactModel3D(state, f, np.random.randn(3) * 0.3, gains, nu, reference_frame=frame))
    return contacts


def talos_contacts(state, nu, gains=(0.0, 0.0), frame="local"):
    contacts = locomo.ContactSet(state, nu)
    for f in feet("talos"):
        contacts.add(f, locomo.ContactModel6D(state, f, pin.SE3.Random().homogeneous, gains, nu, reference_frame=frame))
    return contacts


CONTACTS = {"anymal": anymal_contacts, "talos": talos_contacts}


def contact_dynamics(name, gains=(0.0, 0.0), inactive=(), damping=0.0, costs=True, frame="local"):
    robot, state, actuation = load(name)
    contacts = CONTACTS[name](state, actuation.nu, gains, frame)
    for f in inactive:
        contacts.set_active(f, False)
    model = locomo.DifferentialActionModelContactFwdDynamics(
        state, actuation, contacts, costs_for(state, actuation.nu) if costs else None, damping)
    return model, state, actuation


def stacked_forces(model, x, u):
    data = model.createData()
    model.calc(data, x, u)
    return np.concatenate([c.force for c in data.contact_forces])


def check_forces(model, state, x, u):
    """Max relative FD errors of dλ/dx and dλ/du (all contacts stacked, inactive ones zero)."""
    data = model.createData()
    model.calc(data, x, u)
    model.calcDiff(data, x, u)
    dfdx = np.vstack([c.dforce_dx for c in data.contact_forces])
    dfdu = np.vstack([c.dforce_du for c in data.contact_forces])
    num_x = fd.jacobian_x(lambda xx: stacked_forces(model, xx, u), state, x)
    num_u = fd.jacobian_u(lambda uu: stacked_forces(model, x, uu), u)
    return fd.rel_err(dfdx, num_x), fd.rel_err(dfdu, num_u)


# ------------------------------------------------------------------ derivatives
@pytest.mark.parametrize("name", ["anymal", "talos"])
def test_free_dynamics_derivatives(name):
    robot, state, actuation = load(name)
    model = locomo.DifferentialActionModelFreeFwdDynamics(state, actuation, costs_for(state, actuation.nu))
    for _ in range(2):
        x, u = state.rand(), np.random.randn(actuation.nu)
        errors = fd.check_differential(model, x, u)
        assert max(errors.values()) < FD_TOL, errors
        for integrated in (locomo.IntegratedActionModelEuler(model, 1e-2), locomo.IntegratedActionModelRK4(model, 1e-2),
                           locomo.IntegratedActionModelRK4(model, 1e-2, 2)):
            errors = fd.check_action(integrated, x, u)
            assert max(errors.values()) < FD_TOL, errors


CASES = [
    ("anymal", (0.0, 0.0), ()),
    ("anymal", (10.0, 3.0), ()),
    ("anymal", (0.0, 0.0), ("LF_FOOT",)),
    ("anymal", (10.0, 3.0), ("LF_FOOT", "RH_FOOT")),
    ("talos", (0.0, 0.0), ()),
    ("talos", (10.0, 3.0), ()),
    ("talos", (10.0, 3.0), ("left_sole_link",)),
]


@pytest.mark.parametrize("frame", ["local", "world_aligned"])
@pytest.mark.parametrize("name,gains,inactive", CASES)
def test_contact_dynamics_derivatives(name, gains, inactive, frame):
    model, state, actuation = contact_dynamics(name, gains, inactive, frame=frame)
    x, u = state.rand(), np.random.randn(actuation.nu)
    errors = fd.check_differential(model, x, u)
    assert max(errors.values()) < FD_TOL, errors
    ex, eu = check_forces(model, state, x, u)
    assert ex < FD_TOL and eu < FD_TOL, (ex, eu)
    for integrated in (locomo.IntegratedActionModelEuler(model, 1e-2), locomo.IntegratedActionModelRK4(model, 1e-2),
                       locomo.IntegratedActionModelRK4(model, 1e-2, 2)):
        errors = fd.check_action(integrated, x, u)
        assert max(errors.values()) < FD_TOL, (type(integrated).__name__, errors)


@pytest.mark.parametrize("frame", ["local", "world_aligned"])
def test_contact_dynamics_derivatives_fixed_base(frame):
    """A fixed-base robot: the joint next to the universe is a revolute one (a world-aligned point
    contact treats the root joint's columns apart)."""
    urdf, srdf, _, _ = ROBOTS["anymal"]
    robot = locomo.Robot.from_urdf(os.path.join(robots_dir(), urdf), floating_base=False)
    state = locomo.StateMultibody(robot)
    actuation = locomo.Actuation.full(state)
    contacts = locomo.ContactSet(state, actuation.nu)
    for f in ("LF_FOOT", "RH_FOOT"):
        contacts.add(f, locomo.ContactModel3D(state, f, np.random.randn(3) * 0.3, (10.0, 3.0), actuation.nu,
                                              reference_frame=frame))
    model = locomo.DifferentialActionModelContactFwdDynamics(state, actuation, contacts,
                                                             costs_for(state, actuation.nu))
    x, u = state.rand(), np.random.randn(actuation.nu)
    errors = fd.check_differential(model, x, u)
    assert max(errors.values()) < FD_TOL, errors
    ex, eu = check_forces(model, state, x, u)
    assert ex < FD_TOL and eu < FD_TOL, (ex, eu)


def test_contact_switching_on_the_same_data():
    """set_active takes effect at the next calc; inactive contacts report zero force."""
    model, state, actuation = contact_dynamics("anymal")
    data = model.createData()
    x, u = state.rand(), np.random.randn(actuation.nu)
    model.calc(data, x, u)
    assert data.nc == 12
    model.contacts.set_active("RF_FOOT", False)
    model.calc(data, x, u)
    model.calcDiff(data, x, u)
    assert data.nc == 9 and model.contacts.nc == 9
    assert model.contacts.active_names == ["LF_FOOT", "LH_FOOT", "RH_FOOT"]
    rf = data.contact_force("RF_FOOT")
    assert not rf.active and np.all(rf.force == 0) and np.all(rf.dforce_dx == 0)
    assert np.abs(data.contact_force("LF_FOOT").force).max() > 1e-3
    errors = fd.check_differential(model, x, u)
    assert max(errors.values()) < FD_TOL, errors
    # all off: the free dynamics
    for f in feet("anymal"):
        model.contacts.set_active(f, False)
    free = locomo.DifferentialActionModelFreeFwdDynamics(state, actuation)
    df = free.createData()
    model.calc(data, x, u)
    free.calc(df, x, u)
    assert data.nc == 0
    np.testing.assert_allclose(data.xout, df.xout, atol=1e-8)


@pytest.mark.parametrize("frame", ["local", "world_aligned"])
def test_damped_contact_dynamics_derivatives(frame):
    """With damping ρ the model solves Jc a + a0 + ρ λ = 0 and its derivatives are exact."""
    model, state, actuation = contact_dynamics("talos", (5.0, 1.0), damping=1e-2, frame=frame)
    x, u = state.rand(), np.random.randn(actuation.nu)
    errors = fd.check_differential(model, x, u)
    assert max(errors.values()) < FD_TOL, errors
    ex, eu = check_forces(model, state, x, u)
    assert ex < FD_TOL and eu < FD_TOL
    data = model.createData()
    model.calc(data, x, u)
    np.testing.assert_allclose(data.Jc @ data.xout + data.drift + 1e-2 * data.forces, 0.0, atol=1e-9)


def test_rank_deficient_contacts_need_damping():
    """Two 6D contacts on the same foot: Jc is rank deficient. Undamped → refused at construction (the
    KKT system is singular); damped → finite forces that split the load evenly."""
    robot, state, actuation = load("talos")
    x = state.zero()
    x[: state.nq] = robot.reference_configuration("half_sitting")
    u = np.zeros(actuation.nu)
    contacts = locomo.ContactSet(state, actuation.nu)
    contacts.add("a", locomo.ContactModel6D(state, "left_sole_link"))
    contacts.add("b", locomo.ContactModel6D(state, "left_sole_link"))
    with pytest.raises(ValueError, match="'a' and 'b' are both on frame 'left_sole_link'"):
        locomo.DifferentialActionModelContactFwdDynamics(state, actuation, contacts, None, 0.0)
    for damping, finite in ((1e-6, True),):
        model = locomo.DifferentialActionModelContactFwdDynamics(state, actuation, contacts, None, damping)
        data = model.createData()
        model.calc(data, x, u)
        model.calcDiff(data, x, u)
        assert data.solved == finite
        assert np.all(np.isfinite(data.xout)) == finite
        if finite:
            np.testing.assert_allclose(data.contact_force("a").force, data.contact_force("b").force, atol=1e-6)


# ------------------------------------------------------------------ against Pinocchio
def pinocchio_constraint(pmodel, pdata, frames, sixd, q, v):
    """Jc (LOCAL) and the drift γ = J̇c v (classical linear for 3D, spatial for 6D) from Python Pinocchio."""
    pin.forwardKinematics(pmodel, pdata, q, v, np.zeros(pmodel.nv))
    pin.computeJointJacobians(pmodel, pdata, q)
    pin.updateFramePlacements(pmodel, pdata)
    J, gamma = [], []
    for f in frames:
        fid = pmodel.getFrameId(f)
        Jf = pin.getFrameJacobian(pmodel, pdata, fid, pin.LOCAL)
        if sixd:
            J.append(Jf)
            gamma.append(pin.getFrameAcceleration(pmodel, pdata, fid, pin.LOCAL).vector)
        else:
            J.append(Jf[:3])
            gamma.append(pin.getFrameClassicalAcceleration(pmodel, pdata, fid, pin.LOCAL).linear)
    return np.vstack(J), np.concatenate(gamma)


@pytest.mark.parametrize("name,damping", [("anymal", 0.0), ("talos", 0.0), ("talos", 1e-3)])
def test_contact_dynamics_matches_pinocchio(name, damping):
    model, state, actuation = contact_dynamics(name, damping=damping, costs=False)
    pmodel = pinocchio_model(name)
    pdata = pmodel.createData()
    sixd = name == "talos"
    for _ in range(3):
        x, u = state.rand(), np.random.randn(actuation.nu) * 10
        q, v = x[: state.nq], x[state.nq:]
        data = model.createData()
        model.calc(data, x, u)
        J, gamma = pinocchio_constraint(pmodel, pdata, feet(name), sixd, q, v)
        np.testing.assert_allclose(data.Jc, J, atol=1e-10)
        np.testing.assert_allclose(data.drift, gamma, atol=1e-9)
        tau = actuation.selection @ u
        a_ref = pin.forwardDynamics(pmodel, pdata, q, v, tau, J, gamma, damping)
        scale = max(1.0, np.abs(a_ref).max())
        assert np.abs(data.xout - a_ref).max() / scale < 1e-9
        np.testing.assert_allclose(data.forces, pdata.lambda_c, rtol=1e-8, atol=1e-8)
        if damping == 0.0:
            # the constraint holds: Jc a + J̇c v = 0, checked with Pinocchio's kinematics at (q, v, a)
            pin.forwardKinematics(pmodel, pdata, q, v, data.xout)
            for f in feet(name):
                fid = pmodel.getFrameId(f)
                if sixd:
                    acc = pin.getFrameAcceleration(pmodel, pdata, fid, pin.LOCAL).vector
                else:
                    acc = pin.getFrameClassicalAcceleration(pmodel, pdata, fid, pin.LOCAL).linear
                assert np.abs(acc).max() < 1e-9, (f, acc)


def test_world_aligned_forces_are_rotated_local_forces():
    """Same dynamics in both conventions; λ_world_aligned = oRf λ_local (and for the torque part)."""
    robot, state, actuation = load("talos")
    refs = [pin.SE3.Random().homogeneous for _ in feet("talos")]

    def model(frame):
        contacts = locomo.ContactSet(state, actuation.nu)
        for f, ref in zip(feet("talos"), refs):
            contacts.add(f, locomo.ContactModel6D(state, f, ref, [2.0, 1.0], reference_frame=frame))
        return locomo.DifferentialActionModelContactFwdDynamics(state, actuation, contacts)

    local, world = model("local"), model("world_aligned")
    pmodel = pinocchio_model("talos")
    pdata = pmodel.createData()
    x, u = state.rand(), np.random.randn(actuation.nu)
    dl, dw = local.createData(), world.createData()
    local.calc(dl, x, u)
    world.calc(dw, x, u)
    np.testing.assert_allclose(dl.xout, dw.xout, atol=1e-9)
    pin.framesForwardKinematics(pmodel, pdata, x[: state.nq])
    for cl, cw in zip(dl.contact_forces, dw.contact_forces):
        R = pdata.oMf[cl.frame].rotation
        assert cw.reference_frame == "world_aligned" and cl.reference_frame == "local"
        np.testing.assert_allclose(cw.force[:3], R @ cl.force[:3], atol=1e-8)
        np.testing.assert_allclose(cw.force[3:], R @ cl.force[3:], atol=1e-8)


def test_baumgarte_terms_match_their_definition():
    """a0 = J̇v + kp·error + kd·velocity: 3D error oRfᵀ(p − p_ref), 6D error log6(ref⁻¹ oMf)."""
    kp, kd = 7.0, 2.0
    for name, sixd in (("anymal", False), ("talos", True)):
        robot, state, actuation = load(name)
        pmodel = pinocchio_model(name)
        pdata = pmodel.createData()
        frame = feet(name)[0]
        fid = pmodel.getFrameId(frame)
        ref = pin.SE3.Random()
        if sixd:
            contact = locomo.ContactModel6D(state, frame, ref.homogeneous, [kp, kd])
        else:
            contact = locomo.ContactModel3D(state, frame, ref.translation, [kp, kd])
        contacts = locomo.ContactSet(state, actuation.nu)
        contacts.add(frame, contact)
        model = locomo.DifferentialActionModelContactFwdDynamics(state, actuation, contacts)
        data = model.createData()
        x = state.rand()
        q, v = x[: state.nq], x[state.nq:]
        model.calc(data, x, np.zeros(actuation.nu))
        J, gamma = pinocchio_constraint(pmodel, pdata, [frame], sixd, q, v)
        oMf = pdata.oMf[fid]
        vel = pin.getFrameVelocity(pmodel, pdata, fid, pin.LOCAL)
        if sixd:
            expected = gamma + kp * pin.log6(ref.actInv(oMf)).vector + kd * vel.vector
        else:
            expected = gamma + kp * oMf.rotation.T @ (oMf.translation - ref.translation) + kd * vel.linear
        np.testing.assert_allclose(data.drift, expected, atol=1e-9)
        assert contact.gains.tolist() == [kp, kd]


def test_shared_kinematics_for_the_residuals():
    """The Pinocchio data left for the residuals describe (q, v, a): CoM position, velocity and
    acceleration equal Pinocchio's at the model's own acceleration (free, contact, impulse at a = 0)."""
    robot, state, actuation = load("talos")
    pmodel = pinocchio_model("talos")
    pdata = pmodel.createData()
    contact, _, _ = contact_dynamics("talos", (3.0, 1.0), costs=False)
    free = locomo.DifferentialActionModelFreeFwdDynamics(state, actuation)
    impulse, _ = impulse_model("talos", costs=False)
    x, u = state.rand(), np.random.randn(actuation.nu)
    q, v = x[: state.nq], x[state.nq:]
    for model in (free, contact, impulse):
        data = model.createData()
        if model is impulse:
            model.calc(data, x)
            a = np.zeros(state.nv)
        else:
            model.calc(data, x, u)
            a = data.xout
        pin.centerOfMass(pmodel, pdata, q, v, a)
        np.testing.assert_allclose(data.com, pdata.com[0], atol=1e-10)
        np.testing.assert_allclose(data.vcom, pdata.vcom[0], atol=1e-10)
        np.testing.assert_allclose(data.acom, pdata.acom[0], atol=1e-9)
        model.calcDiff(data, x, u) if model is not impulse else model.calcDiff(data, x)
        np.testing.assert_allclose(data.com, pdata.com[0], atol=1e-10)


def test_contact_nodes_of_one_robot_share_a_workspace_safely():
    """Contact and impulse nodes (called on their own: each in its data's workspace): a node's calcDiff
    after another node's calc gives the derivatives of calc and calcDiff in a row (also for residuals
    that read the kinematics), and solves on two Python threads at once (each problem binding its
    own workspaces) equal the same solves one after the other."""
    import threading

    from locomo import scenarios

    _, state, actuation = load("talos")
    nu = actuation.nu

    def node():
        costs = costs_for(state, nu)
        costs.add("foot", locomo.ResidualFramePlacement(state, feet("talos")[0], pin.SE3.Random().homogeneous, nu), 1.0)
        costs.add("com", locomo.ResidualCoMPosition(state, np.random.randn(3), nu), 1.0)
        contacts = talos_contacts(state, nu, (3.0, 1.0), "world_aligned")
        return locomo.DifferentialActionModelContactFwdDynamics(state, actuation, contacts, costs)

    model, other = node(), node()
    x, u = state.rand(), np.random.randn(nu)
    ref = model.createData()
    model.calc(ref, x, u)
    model.calcDiff(ref, x, u)
    data, other_data = model.createData(), other.createData()
    model.calc(data, x, u)
    other.calc(other_data, state.rand(), np.random.randn(nu))  # overwrites the thread's Pinocchio data
    model.calcDiff(data, x, u)
    for name in ("Fx", "Fu", "Lx", "Lu", "Lxx", "Lxu", "Luu"):
        np.testing.assert_allclose(getattr(data, name), getattr(ref, name), rtol=1e-12, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(data.com, ref.com, rtol=0, atol=1e-14)

    impulse, _ = impulse_model("talos", restitution=0.3, frame="world_aligned")
    x = state.rand()
    ref, data = impulse.createData(), impulse.createData()
    impulse.calc(ref, x)
    impulse.calcDiff(ref, x)
    impulse.calc(data, x)
    other.calc(other_data, state.rand(), np.random.randn(nu))  # overwrites the thread's Pinocchio data
    impulse.calcDiff(data, x)
    for name in ("Fx", "Lx", "Lxx"):
        np.testing.assert_allclose(getattr(data, name), getattr(ref, name), rtol=1e-12, atol=1e-12, err_msg=name)

    scs = [scenarios.build("anymal_trot", knots=6), scenarios.build("anymal_walk", knots=6)]

    def solve(sc, out, i):
        solver = locomo.SolverFDDP(sc.problem)
        solver.solve(sc.init_xs, sc.init_us, 5)
        out[i] = (solver.iter, solver.cost, np.concatenate(solver.xs))

    serial, parallel = [None, None], [None, None]
    for i, sc in enumerate(scs):
        solve(sc, serial, i)
    threads = [threading.Thread(target=solve, args=(sc, parallel, i)) for i, sc in enumerate(scs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    # Not bit for bit: two solves of one problem in a row already differ by up to ~1e-9 relative in cost
    # after these 5 (unconverged) iterations, from rounding-level differences (~1e-18 in single node
    # derivatives) that the iterations amplify; a data race gives errors of the size of the derivatives.
    for (it_a, cost_a, xs_a), (it_b, cost_b, xs_b) in zip(serial, parallel):
        assert it_a == it_b and cost_a == pytest.approx(cost_b, rel=1e-7)
        np.testing.assert_allclose(xs_b, xs_a, rtol=0, atol=1e-6)


@pytest.mark.parametrize("frame", ["local", "world_aligned"])
@pytest.mark.parametrize("name", ["anymal", "talos"])
def test_same_as_crocoddyl(name, frame):
    """Same formulation as Crocoddyl's ContactModel3D/6D (LOCAL, Baumgarte gains) with
    DifferentialActionModelContactFwdDynamics, and its ActionModelImpulseFwdDynamics."""
    crocoddyl = pytest.importorskip("crocoddyl")
    robot, state, actuation = load(name)
    pmodel = pinocchio_model(name)
    cstate = crocoddyl.StateMultibody(pmodel)
    cactuation = crocoddyl.ActuationModelFloatingBase(cstate)
    ccontacts = crocoddyl.ContactModelMultiple(cstate, cactuation.nu)
    cimpulses = crocoddyl.ImpulseModelMultiple(cstate)
    contacts = locomo.ContactSet(state, actuation.nu)
    impulses = locomo.ImpulseSet(state)
    gains = np.array([8.0, 2.5])
    rf = pin.LOCAL if frame == "local" else pin.LOCAL_WORLD_ALIGNED
    for f in feet(name):
        fid = pmodel.getFrameId(f)
        if name == "talos":
            ref = pin.SE3.Random()
            ccontacts.addContact(f, crocoddyl.ContactModel6D(cstate, fid, ref, rf, cactuation.nu, gains))
            contacts.add(f, locomo.ContactModel6D(state, f, ref.homogeneous, gains, reference_frame=frame))
            cimpulses.addImpulse(f, crocoddyl.ImpulseModel6D(cstate, fid, rf))
            impulses.add(f, locomo.ImpulseModel6D(state, f, frame))
        else:
            ref = np.random.randn(3)
            ccontacts.addContact(f, crocoddyl.ContactModel3D(cstate, fid, ref, rf, cactuation.nu, gains))
            contacts.add(f, locomo.ContactModel3D(state, f, ref, gains, reference_frame=frame))
            cimpulses.addImpulse(f, crocoddyl.ImpulseModel3D(cstate, fid, rf))
            impulses.add(f, locomo.ImpulseModel3D(state, f, frame))
    cmodel = crocoddyl.DifferentialActionModelContactFwdDynamics(
        cstate, cactuation, ccontacts, crocoddyl.CostModelSum(cstate, cactuation.nu))
    model = locomo.DifferentialActionModelContactFwdDynamics(state, actuation, contacts)
    x, u = state.rand(), np.random.randn(actuation.nu)
    cdata, data = cmodel.createData(), model.createData()
    for m, d in ((cmodel, cdata), (model, data)):
        m.calc(d, x, u)
        m.calcDiff(d, x, u)
    np.testing.assert_allclose(data.xout, cdata.xout, atol=1e-9)
    np.testing.assert_allclose(data.Fx, cdata.Fx, atol=1e-9 * np.abs(cdata.Fx).max())
    np.testing.assert_allclose(data.Fu, cdata.Fu, atol=1e-9 * np.abs(cdata.Fu).max())
    dim = 6 if name == "talos" else 3
    cforces = np.concatenate([cdata.multibody.contacts.contacts[f].f.vector[:dim] for f in feet(name)])
    np.testing.assert_allclose(data.forces, cforces, atol=1e-9)

    cimpulse = crocoddyl.ActionModelImpulseFwdDynamics(cstate, cimpulses, crocoddyl.CostModelSum(cstate, 0),
                                                       0.0, 0.0, True)
    impulse = locomo.ActionModelImpulseFwdDynamics(state, impulses)
    cidata, idata = cimpulse.createData(), impulse.createData()
    cimpulse.calc(cidata, x, np.zeros(0))
    cimpulse.calcDiff(cidata, x, np.zeros(0))
    impulse.calc(idata, x)
    impulse.calcDiff(idata, x)
    np.testing.assert_allclose(idata.xnext, cidata.xnext, atol=1e-10)
    np.testing.assert_allclose(idata.Fx, cidata.Fx, atol=1e-9 * np.abs(cidata.Fx).max())


# ------------------------------------------------------------------ impulses
def impulse_model(name, restitution=0.0, damping=0.0, costs=True, frame="local"):
    robot, state, actuation = load(name)
    impulses = locomo.ImpulseSet(state)
    for f in feet(name):
        impulses.add(f, locomo.ImpulseModel6D(state, f, frame) if name == "talos" else
                     locomo.ImpulseModel3D(state, f, frame))
    return locomo.ActionModelImpulseFwdDynamics(state, impulses, costs_for(state, 0) if costs else None,
                                                restitution, damping), state


def impulse_next(model, x):
    data = model.createData()
    model.calc(data, x)
    return data.xnext.copy(), np.concatenate([c.force for c in data.contact_forces]), data.cost


@pytest.mark.parametrize("frame", ["local", "world_aligned"])
@pytest.mark.parametrize("name,restitution", [("anymal", 0.0), ("anymal", 0.5), ("talos", 0.0), ("talos", 0.3)])
def test_impulse_dynamics_derivatives(name, restitution, frame):
    model, state = impulse_model(name, restitution, frame=frame)
    x = state.rand()
    data = model.createData()
    model.calc(data, x, np.zeros(0))
    model.calcDiff(data, x, np.zeros(0))
    Fx = fd.jacobian_x(lambda xx: impulse_next(model, xx)[0], state, x, out_state=state)
    dimp = fd.jacobian_x(lambda xx: impulse_next(model, xx)[1], state, x)
    Lx = fd.jacobian_x(lambda xx: impulse_next(model, xx)[2], state, x).ravel()
    errors = {
        "Fx": fd.rel_err(data.Fx, Fx),
        "impulse": fd.rel_err(np.vstack([c.dforce_dx for c in data.contact_forces]), dimp),
        "Lx": fd.rel_err(data.Lx, Lx),
    }
    assert max(errors.values()) < FD_TOL, errors
    assert data.Fu.shape == (state.ndx, 0)
    # terminal calc is the same node without control
    dt = model.createData()
    model.calc(dt, x)
    np.testing.assert_allclose(dt.xnext, data.xnext)


@pytest.mark.parametrize("name,restitution", [("anymal", 0.0), ("talos", 0.4)])
def test_impulse_dynamics_matches_pinocchio(name, restitution):
    model, state = impulse_model(name, restitution, costs=False)
    pmodel = pinocchio_model(name)
    pdata = pmodel.createData()
    x = state.rand()
    q, v = x[: state.nq], x[state.nq:]
    data = model.createData()
    model.calc(data, x)
    J, _ = pinocchio_constraint(pmodel, pdata, feet(name), name == "talos", q, v)
    v_after = pin.impulseDynamics(pmodel, pdata, q, v, J, restitution, 0.0)
    np.testing.assert_allclose(data.xnext[: state.nq], q)
    np.testing.assert_allclose(data.xnext[state.nq:], v_after, atol=1e-9)
    np.testing.assert_allclose(data.impulses, pdata.impulse_c, rtol=1e-8, atol=1e-9)
    # the velocity jump: Jc v⁺ = −e Jc v⁻
    np.testing.assert_allclose(J @ data.xnext[state.nq:], -restitution * J @ v, atol=1e-9)


def test_impulse_node_in_a_shooting_problem():
    """An impulse node (nu = 0) between contact nodes: calc, calcDiff and an FDDP solve run."""
    robot, state, actuation = load("anymal")
    x0 = state.zero()
    x0[: state.nq] = robot.reference_configuration("standing")
    def node(contact_feet):
        contacts = locomo.ContactSet(state, actuation.nu)
        for f in contact_feet:
            contacts.add(f, locomo.ContactModel3D(state, f))
        costs = locomo.CostSum(state, actuation.nu)
        costs.add("state", locomo.ResidualState(state, x0, actuation.nu), 1.0)
        costs.add("control", locomo.ResidualControl(state, np.zeros(actuation.nu)), 1e-3)
        dam = locomo.DifferentialActionModelContactFwdDynamics(state, actuation, contacts, costs)
        return locomo.IntegratedActionModelEuler(dam, 1e-2)
    impulses = locomo.ImpulseSet(state)
    impulses.add("LF_FOOT", locomo.ImpulseModel3D(state, "LF_FOOT"))
    impulse_costs = locomo.CostSum(state, 0)
    impulse_costs.add("state", locomo.ResidualState(state, x0, 0), 1.0)
    impulse = locomo.ActionModelImpulseFwdDynamics(state, impulses, impulse_costs)
    three = feet("anymal")[1:]
    running = [node(three)] * 5 + [impulse] + [node(feet("anymal"))] * 5
    problem = locomo.ShootingProblem(x0, running, node(feet("anymal")))
    us = problem.quasi_static([x0] * len(running))
    xs = problem.rollout(us)
    assert all(np.all(np.isfinite(x)) for x in xs)
    solver = locomo.SolverFDDP(problem)
    solver.solve(xs, us, 20)
    assert np.isfinite(solver.cost)


# ------------------------------------------------------------------ physics
def test_free_fall_conserves_centroidal_angular_momentum():
    """Zero torques, no contacts: the angular momentum about the CoM is constant (gravity acts at the
    CoM) and the linear momentum changes by m g t. RK4 with small steps."""
    robot, state, actuation = load("anymal")  # no rotor inertia in this model
    pmodel = pinocchio_model("anymal")
    pdata = pmodel.createData()
    model = locomo.IntegratedActionModelRK4(locomo.DifferentialActionModelFreeFwdDynamics(state, actuation), 1e-3)
    data = model.createData()
    x = state.rand()
    u = np.zeros(actuation.nu)

    def momentum(xx):
        return pin.computeCentroidalMomentum(pmodel, pdata, xx[: state.nq], xx[state.nq:]).copy()

    h0 = momentum(x)
    for _ in range(200):
        model.calc(data, x, u)
        x = data.xnext.copy()
    h = momentum(x)
    assert np.abs(h.angular - h0.angular).max() < 1e-6 * max(1.0, np.abs(h0.angular).max())
    np.testing.assert_allclose(h.linear - h0.linear, robot.mass * pmodel.gravity.linear * 0.2, atol=1e-6)


def test_rk4_steps_compose_single_steps():
    """IntegratedActionModelRK4(dam, dt, 3) is three RK4 steps of dt/3 with the control held: its next
    state and cost equal three single-step nodes', and its derivatives their chain rule (Fx = F₃F₂F₁,
    Gauss–Newton Hessians through ∂sⱼ/∂(x, u)), computed here from the single-step nodes."""
    robot, state, actuation = load("talos")
    dam = locomo.DifferentialActionModelFreeFwdDynamics(state, actuation, costs_for(state, actuation.nu))
    stepped, single = locomo.IntegratedActionModelRK4(dam, 0.03, 3), locomo.IntegratedActionModelRK4(dam, 0.01)
    assert stepped.steps == 3 and single.steps == 1 and stepped.dt == 0.03
    rng = np.random.default_rng(4)
    x, u = state.rand(seed=4), rng.standard_normal(actuation.nu)
    data = stepped.createData()
    stepped.calc(data, x, u)
    stepped.calcDiff(data, x, u)
    ndx, nu = state.ndx, actuation.nu
    Sx, Su = np.eye(ndx), np.zeros((ndx, nu))
    cost, Lx, Lu = 0.0, np.zeros(ndx), np.zeros(nu)
    Lxx, Lxu, Luu = np.zeros((ndx, ndx)), np.zeros((ndx, nu)), np.zeros((nu, nu))
    s = x
    for _ in range(3):
        d = single.createData()
        single.calc(d, s, u)
        single.calcDiff(d, s, u)
        cost += d.cost
        Lx += Sx.T @ d.Lx
        Lu += Su.T @ d.Lx + d.Lu
        Lxx += Sx.T @ d.Lxx @ Sx
        Lxu += Sx.T @ (d.Lxx @ Su + d.Lxu)
        Luu += Su.T @ d.Lxx @ Su + Su.T @ d.Lxu + d.Lxu.T @ Su + d.Luu
        Sx, Su = d.Fx @ Sx, d.Fx @ Su + d.Fu
        s = d.xnext.copy()
    assert np.abs(state.diff(s, data.xnext)).max() < 1e-12
    assert abs(data.cost - cost) <= 1e-12 * abs(cost)
    for name, ref in [("Fx", Sx), ("Fu", Su), ("Lx", Lx), ("Lu", Lu), ("Lxx", Lxx), ("Lxu", Lxu), ("Luu", Luu)]:
        assert fd.rel_err(getattr(data, name), ref) < 1e-10, name
    with pytest.raises(ValueError, match="steps"):
        locomo.IntegratedActionModelRK4(dam, 0.03, 0)


def test_rk4_steps_conserve_momentum_in_free_fall():
    """Free fall from a fast random state, nodes of 0.05 s: the angular momentum about the CoM drifts
    by the integrator's error alone, O(h⁴): four steps per node cut it by ≥ 100 (4⁴ = 256 in theory)."""
    robot, state, actuation = load("anymal")
    pmodel = pinocchio_model("anymal")
    pdata = pmodel.createData()
    dam = locomo.DifferentialActionModelFreeFwdDynamics(state, actuation)
    x0 = state.rand(seed=7)
    u = np.zeros(actuation.nu)

    def drift(steps):
        model = locomo.IntegratedActionModelRK4(dam, 0.05, steps)
        data, x = model.createData(), x0.copy()
        h0 = pin.computeCentroidalMomentum(pmodel, pdata, x[: state.nq], x[state.nq:]).angular.copy()
        for _ in range(10):
            model.calc(data, x, u)
            x = data.xnext.copy()
        h = pin.computeCentroidalMomentum(pmodel, pdata, x[: state.nq], x[state.nq:]).angular
        return np.abs(h - h0).max() / np.abs(h0).max()

    one, four = drift(1), drift(4)
    assert four < one / 100, (one, four)


def test_anymal_standing_quasi_static_stays_still():
    model, state, actuation = contact_dynamics("anymal", costs=False)
    robot = state.robot
    x = state.zero()
    x[: state.nq] = robot.reference_configuration("standing")
    integrated = locomo.IntegratedActionModelEuler(model, 1e-2)
    u = integrated.quasi_static(integrated.createData(), x)
    data = model.createData()
    model.calc(data, x, u)
    assert np.abs(data.xout).max() < 1e-6
    # the feet carry the weight: Σ world-frame forces = m g (upwards)
    pmodel = pinocchio_model("anymal")
    pdata = pmodel.createData()
    pin.framesForwardKinematics(pmodel, pdata, x[: state.nq])
    total = sum(pdata.oMf[pmodel.getFrameId(c.name)].rotation @ c.force for c in data.contact_forces)
    np.testing.assert_allclose(total, [0.0, 0.0, robot.mass * 9.81], atol=1e-5)
    # and it stays still when integrated
    idata = integrated.createData()
    xt = x.copy()
    for _ in range(20):
        integrated.calc(idata, xt, u)
        xt = idata.xnext.copy()
    assert np.abs(state.diff(x, xt)).max() < 1e-8


# ------------------------------------------------------------------ API and bad input
def test_contact_set_api():
    robot, state, actuation = load("anymal")
    contacts = anymal_contacts(state, actuation.nu)
    assert contacts.names == feet("anymal") and len(contacts) == 4
    assert contacts.nc == 12 and contacts.nc_total == 12
    contacts.set_active("LH_FOOT", False)
    assert contacts.nc == 9 and not contacts.is_active("LH_FOOT") and "LH_FOOT" in contacts
    contacts.remove("LH_FOOT")
    assert contacts.names == ["LF_FOOT", "RF_FOOT", "RH_FOOT"]
    assert contacts["LF_FOOT"].frame_name == "LF_FOOT" and contacts["LF_FOOT"].dimension == 3
    model = locomo.DifferentialActionModelContactFwdDynamics(state, actuation, contacts)
    assert contacts.frozen
    with pytest.raises(ValueError, match="used by a dynamics model"):
        contacts.add("LH_FOOT", locomo.ContactModel3D(state, "LH_FOOT"))
    contacts.set_active("LF_FOOT", False)  # still allowed
    assert model.contacts.active_names == ["RF_FOOT", "RH_FOOT"]
    c6 = locomo.ContactModel6D(state, "LF_FOOT", np.eye(4), [1.0, 2.0])
    np.testing.assert_allclose(c6.reference, np.eye(4))
    assert c6.dimension == 6


def test_bad_input():
    robot, state, actuation = load("anymal")
    nu = actuation.nu
    with pytest.raises(ValueError, match="unknown frame 'LF_FOOOT'.*LF_FOOT"):
        locomo.ContactModel3D(state, "LF_FOOOT")
    with pytest.raises(ValueError, match="unknown frame"):
        locomo.ImpulseModel3D(state, "nope")
    with pytest.raises(ValueError, match="gains"):
        locomo.ContactModel3D(state, "LF_FOOT", np.zeros(3), [-1.0, 0.0])
    with pytest.raises(ValueError, match="gains"):
        locomo.ContactModel3D(state, "LF_FOOT", np.zeros(3), [float("nan"), 0.0])
    with pytest.raises(ValueError, match=r"gains \[kp, kd\] has size 3, expected 2"):
        locomo.ContactModel3D(state, "LF_FOOT", np.zeros(3), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="reference position has size 2"):
        locomo.ContactModel3D(state, "LF_FOOT", [0.0, 0.0])
    with pytest.raises(ValueError, match="NaN"):
        locomo.ContactModel3D(state, "LF_FOOT", [0.0, float("nan"), 0.0])
    with pytest.raises(ValueError, match="reference_frame must be 'local' or 'world_aligned'"):
        locomo.ContactModel3D(state, "LF_FOOT", reference_frame="world")
    with pytest.raises(ValueError, match="reference_frame"):
        locomo.ImpulseModel6D(state, "LF_FOOT", "global")
    with pytest.raises(ValueError, match="4×4"):
        locomo.ContactModel6D(state, "LF_FOOT", np.eye(3))
    with pytest.raises(ValueError, match="rotation"):
        locomo.ContactModel6D(state, "LF_FOOT", 2 * np.eye(4))
    contacts = locomo.ContactSet(state, nu)
    contacts.add("LF", locomo.ContactModel3D(state, "LF_FOOT"))
    with pytest.raises(ValueError, match="duplicate contact name 'LF'; contacts: LF"):
        contacts.add("LF", locomo.ContactModel3D(state, "RF_FOOT"))
    with pytest.raises(ValueError, match="unknown contact 'RF'"):
        contacts.set_active("RF", False)
    with pytest.raises(ValueError, match="unknown contact 'XX'.*contacts: LF"):
        contacts.remove("XX")
    with pytest.raises(ValueError, match="nu 3, expected 12"):
        contacts.add("RF", locomo.ContactModel3D(state, "RF_FOOT", nu=3))
    with pytest.raises(ValueError, match="damping"):
        locomo.DifferentialActionModelContactFwdDynamics(state, actuation, contacts, None, -1.0)
    with pytest.raises(ValueError, match="contact set nu"):
        locomo.DifferentialActionModelContactFwdDynamics(state, actuation, locomo.ContactSet(state, 3))
    impulses = locomo.ImpulseSet(state)
    impulses.add("LF", locomo.ImpulseModel3D(state, "LF_FOOT"))
    with pytest.raises(ValueError, match="restitution"):
        locomo.ActionModelImpulseFwdDynamics(state, impulses, None, 1.5)
    with pytest.raises(ValueError, match="damping"):
        locomo.ActionModelImpulseFwdDynamics(state, impulses, None, 0.0, float("nan"))
    with pytest.raises(ValueError, match="costs nu"):
        locomo.ActionModelImpulseFwdDynamics(state, impulses, locomo.CostSum(state, nu))
    # another robot's contact
    _, talos_state, _ = load("talos")
    with pytest.raises(ValueError, match="another robot"):
        contacts.add("T", locomo.ContactModel6D(talos_state, "left_sole_link"))
    # wrong sizes and NaN at calc
    model = locomo.DifferentialActionModelContactFwdDynamics(state, actuation, contacts)
    data = model.createData()
    with pytest.raises(ValueError, match="u has size 3, expected 12"):
        model.calc(data, state.rand(), np.zeros(3))
    with pytest.raises(ValueError, match="x has size"):
        model.calc(data, np.zeros(5), np.zeros(nu))
    x = state.rand()
    x[3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        model.calc(data, x, np.zeros(nu))
    imodel = locomo.ActionModelImpulseFwdDynamics(state, impulses)
    with pytest.raises(ValueError, match="u has size 2, expected 0"):
        imodel.calc(imodel.createData(), state.rand(), np.zeros(2))


ALLOCATION_SCRIPT = """
import sys, numpy as np, locomo
sys.path.insert(0, {support!r})
from robots_for_tests import load, feet
robot, state, actuation = load("anymal")
x0 = state.zero()
x0[: state.nq] = robot.reference_configuration("standing")

def node(contact_feet, integrator, frame):
    contacts = locomo.ContactSet(state, actuation.nu)
    for f in contact_feet:
        contacts.add(f, locomo.ContactModel3D(state, f, np.zeros(3), [1.0, 1.0], reference_frame=frame))
    costs = locomo.CostSum(state, actuation.nu)
    costs.add("state", locomo.ResidualState(state, x0, actuation.nu), 1.0)
    costs.add("control", locomo.ResidualControl(state, np.zeros(actuation.nu)), 1e-3)
    if contact_feet:
        dam = locomo.DifferentialActionModelContactFwdDynamics(state, actuation, contacts, costs, 1e-8)
    else:
        dam = locomo.DifferentialActionModelFreeFwdDynamics(state, actuation, costs)
    return integrator(dam, 1e-2)

impulses = locomo.ImpulseSet(state)
impulses.add("LF", locomo.ImpulseModel3D(state, "LF_FOOT", "world_aligned"))
impulse_costs = locomo.CostSum(state, 0)
impulse_costs.add("state", locomo.ResidualState(state, x0, 0), 1.0)
euler, rk4 = locomo.IntegratedActionModelEuler, locomo.IntegratedActionModelRK4
running = ([node(feet("anymal")[1:], euler, "local")] * 3
           + [locomo.ActionModelImpulseFwdDynamics(state, impulses, impulse_costs, 0.2, 1e-9)]
           + [node(feet("anymal"), rk4, "world_aligned")] * 3 + [node([], euler, "local")] * 2)
problem = locomo.ShootingProblem(x0, running, node(feet("anymal"), euler, "local"))
problem.nthreads = int(sys.argv[1])
solver = locomo.SolverFDDP(problem)
xs = [x0] * (problem.T + 1)
us = problem.quasi_static(xs[:-1])
solver.solve(xs, us, 5)
print(solver._count_solve_allocations(xs, us, 5))
"""


@pytest.mark.parametrize("threads", [1, 2])
def test_dynamics_do_not_allocate(threads):
    """calc/calcDiff of free, contact (Euler, RK4, local and world-aligned) and impulse nodes inside an
    FDDP solve make no heap allocation (LD_PRELOAD-ed counter)."""
    import os
    import subprocess
    import sys

    counter = os.path.join(os.path.dirname(locomo._core.__file__), "liblocomo_alloc_counter.so")
    if not os.path.exists(counter):
        pytest.skip("allocation counter library not built")
    script = ALLOCATION_SCRIPT.format(support=os.path.join(os.path.dirname(__file__), "support"))
    out = subprocess.run([sys.executable, "-c", script, str(threads)], env=dict(os.environ, LD_PRELOAD=counter),
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.strip().splitlines()[-1]) == 0
