"""Plots and GIFs of a simulation (arrays and summary from locomo.sim.run.simulate)."""
import numpy as np


def plot(arrays, summary, path):
    """Planned vs simulated base position, and |τ| / limit, in one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, xs, ref = arrays["t"], arrays["xs"], arrays["xs_plan"]
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for i, axis in enumerate("xyz"):
        axes[0].plot(t, xs[:, i], label=f"{axis} simulated", color=f"C{i}")
        axes[0].plot(t, ref[:, i], "--", label=f"{axis} planned", color=f"C{i}")
    axes[0].axvline(summary["plan_duration_s"], color="gray", lw=0.8)
    axes[0].set_ylabel("base position (m)")
    axes[0].legend(ncol=3, fontsize=7)
    status = f"fell ({summary['fell_reason']})" if summary["fell"] else "stayed up"
    axes[0].set_title(f"{summary['scenario']} under {summary['controller']}: {status}")
    us = arrays["us"]
    if len(us):
        axes[1].plot(t[:len(us)], np.abs(us).max(axis=1), label="max |τ| (N m)")
    axes[1].set_xlabel("time (s)")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def render_gif(plan, arrays, path, width=320, height=240, fps=25):
    """Replays the simulated states off-screen (MuJoCo's renderer, EGL) into a GIF. RuntimeError when
    off-screen OpenGL is not available."""
    for arg, value in (("width", width), ("height", height), ("fps", fps)):
        if not (isinstance(value, int) and 1 <= value <= 4096):
            raise ValueError(f"{arg} must be an integer in [1, 4096], got {value!r}")
    if len(arrays.get("xs", [])) == 0:
        raise ValueError("arrays has no simulated states 'xs' to render")
    import mujoco
    from PIL import Image

    from . import model as sim_model

    sm = sim_model.build(plan.robot_name, plan.xs[0])
    m = sm.mj_model
    d = mujoco.MjData(m)
    try:
        renderer = mujoco.Renderer(m, height, width)
    except Exception as e:  # mujoco.FatalError, OpenGL errors: no usable GL platform
        raise RuntimeError(f"off-screen rendering is not available here ({type(e).__name__}: {e}; "
                           "MUJOCO_GL=egl must be set before mujoco is first imported)") from e
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = 1
    camera.distance, camera.azimuth, camera.elevation = 2.0, 135.0, -20.0
    t = arrays["t"]
    step = max(1, int(round((1.0 / fps) / max(t[1] - t[0], 1e-9)))) if len(t) > 1 else 1
    frames = []
    nq = plan.state.nq
    for x in arrays["xs"][::step]:
        d.qpos[:], d.qvel[:] = sim_model.to_mujoco(x, nq)
        mujoco.mj_forward(m, d)
        renderer.update_scene(d, camera)
        frames.append(Image.fromarray(renderer.render()))
    renderer.close()
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)
    return path
