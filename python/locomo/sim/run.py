"""The simulation loop and its report."""
from __future__ import annotations

import time

import numpy as np

from . import model as sim_model_module
from . import plan as sim_plan_module
from .controllers import CONTROLLERS

CONTROLLER_NAMES = ("open-loop", "pd", "riccati", "mpc")
FALL_HEIGHT_RATIO = 0.5          # fell: base height above the floor below half its height at x0 …
FALL_TILT_RAD = np.deg2rad(45)   # … or the base tilted by more than 45°
STAND_AFTER_S = 1.0              # default: simulate 1 s past the plan's end
MAX_DURATION_S = 60.0


def _tilt(qpos):
    w, x, y, z = qpos[3:7] / np.linalg.norm(qpos[3:7])
    return float(np.arccos(np.clip(1 - 2 * (x * x + y * y), -1.0, 1.0)))  # angle of the base's z axis


def make_controller(name, plan, sim_model, duration):
    if name == "mpc":
        from .mpc import MPC

        return MPC(plan, sim_model, duration)
    if name not in CONTROLLERS:
        raise ValueError(f"controller must be one of {', '.join(CONTROLLER_NAMES)}, got {name!r}")
    return CONTROLLERS[name](plan, sim_model)


def simulate(plan, controller="mpc", duration=None, sim_model=None, record_every=10):
    """Executes `plan` in MuJoCo under `controller` (a name of CONTROLLER_NAMES or a callable (t, x) → u)
    for `duration` seconds (default: the plan + 1 s). Returns (arrays, summary): the simulated and planned
    states at the same times, torques, and the report's numbers."""
    import mujoco

    from .plan import Plan

    if not isinstance(plan, Plan):
        raise TypeError(f"plan must be a locomo.sim.plan.Plan (from solve_scenario), got {type(plan).__name__}")
    if not (isinstance(controller, str) or callable(controller)):
        raise TypeError(f"controller must be a name ({', '.join(CONTROLLER_NAMES)}) or a callable (t, x) -> u")
    if duration is None:
        duration = plan.duration + STAND_AFTER_S
    if not (np.isfinite(duration) and 0 < duration <= MAX_DURATION_S):
        raise ValueError(f"duration must be in (0, {MAX_DURATION_S}] s, got {duration}")
    if not (isinstance(record_every, int) and record_every >= 1):
        raise ValueError(f"record_every must be an integer ≥ 1, got {record_every}")
    if sim_model is None:
        sim_model = sim_model_module.build(plan.robot_name, plan.xs[0])
    ctrl = make_controller(controller, plan, sim_model, duration) if isinstance(controller, str) else controller
    name = controller if isinstance(controller, str) else getattr(controller, "name", "custom")
    m = sim_model.mj_model
    d = mujoco.MjData(m)
    nq = plan.state.nq
    qpos, qvel = sim_model_module.to_mujoco(plan.xs[0], nq)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(m, d)
    dt = m.opt.timestep
    steps = int(round(duration / dt))
    limit = np.where(np.isfinite(sim_model.effort_limit) & (sim_model.effort_limit > 0),
                     sim_model.effort_limit, np.inf)
    mu = float(m.geom_friction[0, 0])
    site = {f: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f) for f in plan.feet}
    geom_foot = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{f}_geom"): f for f in plan.feet}
    h0 = qpos[2] - sim_model.floor_height

    rec_t, rec_x, rec_ref, rec_u = [], [], [], []
    max_ratio, max_friction, max_slip, max_err = 0.0, 0.0, 0.0, 0.0
    anchors = {}
    fell, fell_reason, fell_time = False, "", None
    force = np.zeros(6)
    saturated = control_steps = 0
    wall0 = time.perf_counter()
    for i in range(steps + 1):
        t = i * dt
        x = sim_model_module.from_mujoco(d.qpos, d.qvel)
        x_ref, _ = plan.reference(t)
        base_err = float(np.linalg.norm(d.qpos[:3] - np.asarray(x_ref[:3])))
        max_err = max(max_err, base_err)
        # falls: base too low, tilted, or the simulation blew up
        if not np.all(np.isfinite(x)) or d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0:
            fell, fell_reason = True, "diverged"
        elif d.qpos[2] - sim_model.floor_height < FALL_HEIGHT_RATIO * h0:
            fell, fell_reason = True, "base height"
        elif _tilt(d.qpos) > FALL_TILT_RAD:
            fell, fell_reason = True, "tilt"
        # contacts: feet touching, friction ratio |f_t| / (μ f_n)
        touching = set()
        for c in range(d.ncon):
            con = d.contact[c]
            foot = geom_foot.get(con.geom1) or geom_foot.get(con.geom2)
            if foot is None:
                continue
            mujoco.mj_contactForce(m, d, c, force)
            if force[0] > 1e-6:
                touching.add(foot)
                max_friction = max(max_friction, float(np.linalg.norm(force[1:3]) / (mu * force[0])))
        # slip: horizontal motion of a foot in planned stance since it touched the floor
        stance = plan.support_at(t)
        for f in plan.feet:
            p = d.site_xpos[site[f]][:2].copy()
            if f in stance and f in touching:
                anchors.setdefault(f, p)
                max_slip = max(max_slip, float(np.linalg.norm(p - anchors[f])))
            elif f not in stance:
                anchors.pop(f, None)
        if fell:
            fell_time = t
        if i % record_every == 0 or fell or i == steps:
            rec_t.append(t)
            rec_x.append(x)
            rec_ref.append(np.asarray(x_ref))
        if fell or i == steps:
            final_err = base_err
            break
        try:
            u = np.asarray(ctrl(t, x), dtype=float)
        except FloatingPointError as e:
            fell, fell_reason, fell_time, final_err = True, f"controller: {e}", t, base_err
            break
        if u.shape != (sim_model.nu,) or not np.all(np.isfinite(u)):
            fell, fell_reason, fell_time, final_err = True, "controller gave non-finite torques", t, base_err
            break
        ratio = float(np.max(np.abs(u) / limit))
        max_ratio = max(max_ratio, ratio)
        saturated += ratio > 1.0
        control_steps += 1
        d.ctrl[:] = np.clip(u, -limit, limit)   # the actuators' force range
        if i % record_every == 0:
            rec_u.append(u.copy())
        mujoco.mj_step(m, d)
    wall = time.perf_counter() - wall0
    simulated = rec_t[-1]
    summary = {
        "kind": "simulated",                      # for locomo view / plot
        "scenario": plan.name,
        "robot": plan.robot_name,
        "torque_limited_plan": bool(getattr(plan, "torque_limits", False)),
        "controller": name,
        "plan_duration_s": plan.duration,
        "duration_s": duration,
        "simulated_s": simulated,
        "fell": bool(fell),
        "fell_reason": fell_reason,
        "fell_time_s": fell_time,
        "final_base_error_m": float(final_err),
        "max_base_error_m": max_err,
        "max_slip_m": max_slip,
        "max_torque_ratio": max_ratio,            # requested |τ| / effort limit, before the actuators clip it
        "saturated_fraction": saturated / max(control_steps, 1),  # control steps with a joint clipped
        "max_friction_ratio": max_friction,
        "friction_mu": mu,
        "timestep_s": dt,
        "floor_height_m": sim_model.floor_height,
        "wall_time_s": wall,
        "real_time_factor": simulated / wall if wall > 0 else None,
    }
    try:
        demand, pulling = sim_plan_module.friction_demand(plan)
        # what the plan asks of the ground: beyond μ, the feet must slide in the simulation
        summary.update(plan_max_friction_ratio=demand / mu, plan_pulling_contacts=pulling)
    except Exception:  # a plan without contact forces (a custom solver)
        pass
    if hasattr(ctrl, "tick_ms") and ctrl.tick_ms:
        ticks = np.array(ctrl.tick_ms)
        summary.update(mpc_solve_ms_median=float(np.median(ticks)), mpc_solve_ms_max=float(ticks.max()),
                       mpc_cpu_ms_median=float(np.median(ctrl.tick_cpu_ms)),
                       mpc_cpu_ms_max=float(np.max(ctrl.tick_cpu_ms)),
                       mpc_build_ms_median=float(np.median(ctrl.build_ms)), mpc_ticks=len(ticks), mpc_period_s=ctrl.period, mpc_horizon_nodes=ctrl.H,
                       mpc_max_iter=ctrl.max_iter, mpc_statuses=dict(ctrl.statuses),
                       mpc_constrained_nodes=getattr(ctrl, "constrained_nodes", None),
                       mpc_policy_max_torque_ratio=getattr(ctrl, "policy_max_torque_ratio", None),
                       mpc_iterations_mean=float(np.mean(ctrl.iterations)),
                       mpc_qp_iterations_median=float(np.median(getattr(ctrl, "qp_iterations", None) or [0])))
    arrays = {"t": np.array(rec_t), "xs": np.array(rec_x), "xs_plan": np.array(rec_ref),
              "us": np.array(rec_u) if rec_u else np.zeros((0, sim_model.nu))}
    if hasattr(ctrl, "tick_ms"):
        arrays["mpc_tick_ms"] = np.array(ctrl.tick_ms)
    return arrays, summary
