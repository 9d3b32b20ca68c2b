"""Plots of a :class:`~locomo.viz.Motion` (matplotlib, no display needed): one PNG per figure and a
summary sheet.

- base_com.png: base position (whole body) and CoM, against time, and seen from above with the footstep
  targets;
- contact_forces.png: per foot, the normal force, the tangential force ‖f_t‖ and its friction-cone limit
  μ f_n (‖f_t‖ ≤ μ f_n);
- joint_torques.png: every joint torque with its limit (±effort limit);
- momentum.png: the angular momentum about the CoM (and the linear momentum when stored);
- convergence.png: the solver's cost, stop criterion and gaps per iteration (and ADMM residuals);
- summary.png: the sheet with the main panel of each.
"""
import os

import numpy as np

from locomo.results import ResultsError

DPI = 100
STYLES = ("-", "--")  # level 0 (whole body), level 1 (centroidal of an ADMM result)


def _figure(rows=1, cols=1, size=(10, 4)):
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(rows, cols, figsize=size, squeeze=False)
    return fig, axes


def _node_time(level):
    return level.time[:-1] if len(level.time) > 1 else level.time


def plot_base_com(motion, ax_time=None, ax_top=None):
    fig = None
    if ax_time is None:
        fig, axes = _figure(1, 2, (12, 4.5))
        ax_time, ax_top = axes[0]
    for n, level in enumerate(motion.levels):
        ls = STYLES[n % 2]
        if level.kind == "whole_body":
            for i, c in enumerate("xyz"):
                ax_time.plot(level.time, level.xs[:, i], ls, color=f"C{i}", alpha=0.5,
                             label=f"base {c} ({level.label})")
            ax_top.plot(level.xs[:, 0], level.xs[:, 1], ls, color="C7", label=f"base ({level.label})")
        if level.com is not None:
            for i, c in enumerate("xyz"):
                ax_time.plot(level.time, level.com[:, i], ls, color=f"C{i}", lw=2, label=f"CoM {c} ({level.label})")
            ax_top.plot(level.com[:, 0], level.com[:, 1], ls, color="C2", lw=2, label=f"CoM ({level.label})")
        if len(level.footstep_targets):
            ax_top.plot(level.footstep_targets[:, 0], level.footstep_targets[:, 1], "o", color="C1",
                        label="footstep targets" if n == 0 else None)
    ax_time.set(xlabel="time (s)", ylabel="position (m)", title="base and CoM")
    ax_time.legend(fontsize=7, ncol=2)
    if ax_top is not None:
        ax_top.set(xlabel="x (m)", ylabel="y (m)", title="seen from above")
        ax_top.axis("equal")
        ax_top.legend(fontsize=7)
    return fig


def _levels_with_forces(motion):
    return [(n, lv) for n, lv in enumerate(motion.levels) if lv.contact_force is not None and lv.contact_frames]


def plot_contact_forces(motion, axes=None):
    levels = _levels_with_forces(motion)
    frames = []
    for _, lv in levels:
        frames += [f for f in lv.contact_frames if f not in frames]
    if not frames:
        return None
    fig = None
    if axes is None:
        cols = 2 if len(frames) > 1 else 1
        rows = (len(frames) + cols - 1) // cols
        fig, grid = _figure(rows, cols, (12, 2.8 * rows + 0.5))
        axes = list(grid.ravel())
    for n, lv in levels:
        t = _node_time(lv)
        mu = lv.friction_coefficient
        for j, frame in enumerate(lv.contact_frames):
            ax = axes[frames.index(frame) % len(axes)]
            f = lv.contact_force[:, j]
            ls = STYLES[n % 2]
            ax.plot(t, f[:, 2], ls, color="C0", label=f"normal f_n ({lv.label})")
            ax.plot(t, np.linalg.norm(f[:, :2], axis=1), ls, color="C1", label=f"tangential ‖f_t‖ ({lv.label})")
            if mu is not None:
                ax.plot(t, mu * f[:, 2], ls, color="C3", lw=0.8, label=f"cone limit μ f_n, μ = {mu:g}")
            for k in lv.impulse_nodes:
                ax.axvline(lv.time[k], color="k", lw=0.5, alpha=0.4)
            ax.set(title=frame, xlabel="time (s)", ylabel="force (N)")
    axes[0].legend(fontsize=7)
    return fig


def _torque_matrix(level):
    """(nodes, nu) with NaN rows at nodes without controls (impulses)."""
    if not level.us:
        return None
    nu = max(len(u) for u in level.us)
    if nu == 0:
        return None
    out = np.full((len(level.us), nu), np.nan)
    for k, u in enumerate(level.us):
        if len(u) == nu:
            out[k] = u
    return out


def plot_joint_torques(motion, axes=None):
    level = next((lv for lv in motion.levels if lv.kind == "whole_body"), None)
    tau = _torque_matrix(level) if level is not None else None
    if tau is None:
        return None
    nu = tau.shape[1]
    names = []
    if level.robot:
        from locomo import robots

        names = list(robots.load(level.robot).joint_names)[-nu:]
    fig = None
    if axes is None:
        cols = min(nu, 4 if nu <= 16 else 6)
        rows = (nu + cols - 1) // cols
        fig, grid = _figure(rows, cols, (3.2 * cols, 2.2 * rows + 0.5))
        axes = list(grid.ravel())
        for ax in axes[nu:]:
            ax.axis("off")
    t = _node_time(level)[: len(tau)]
    limit = level.torque_limit
    for i in range(nu):
        ax = axes[i % len(axes)]
        ax.plot(t, tau[:, i], color="C0")
        if limit is not None and i < len(limit) and np.isfinite(limit[i]) and limit[i] < 1e30:
            ax.axhline(limit[i], color="C3", lw=0.8)
            ax.axhline(-limit[i], color="C3", lw=0.8)
        if len(axes) >= nu:
            ax.set_title(names[i] if i < len(names) else f"joint {i}", fontsize=8)
            ax.tick_params(labelsize=7)
    if fig is not None:
        fig.supxlabel("time (s)")
        fig.supylabel("torque (N m); red: ±limit")
        # fixed margins: tight_layout on a dozen small axes costs seconds
        fig.subplots_adjust(left=0.07, right=0.98, bottom=0.08, top=0.95, hspace=0.55, wspace=0.3)
        fig.locomo_fixed_layout = True
    return fig


def plot_momentum(motion, ax=None):
    levels = [(n, lv) for n, lv in enumerate(motion.levels) if lv.angular_momentum is not None]
    if not levels:
        return None
    fig = None
    ax_lin = None
    if ax is None:
        lin = any(lv.linear_momentum is not None for _, lv in levels)
        fig, grid = _figure(1, 2 if lin else 1, (12 if lin else 7, 4))
        ax = grid[0, 0]
        ax_lin = grid[0, 1] if lin else None
    for n, lv in levels:
        for i, c in enumerate("xyz"):
            ax.plot(lv.time, lv.angular_momentum[:, i], STYLES[n % 2], color=f"C{i}", label=f"L{c} ({lv.label})")
            if ax_lin is not None and lv.linear_momentum is not None:
                ax_lin.plot(lv.time, lv.linear_momentum[:, i], STYLES[n % 2], color=f"C{i}",
                            label=f"p{c} ({lv.label})")
    ax.set(xlabel="time (s)", ylabel="kg m²/s", title="angular momentum about the CoM")
    ax.legend(fontsize=7)
    if ax_lin is not None:
        ax_lin.set(xlabel="time (s)", ylabel="kg m/s", title="linear momentum")
        ax_lin.legend(fontsize=7)
    return fig


def plot_convergence(motion, ax=None):
    history = {k: v for k, v in motion.history.items() if len(v)}
    if not history:
        return None
    fig = None
    if ax is None:
        fig, grid = _figure(1, 1, (7, 4))
        ax = grid[0, 0]
    for key, values in history.items():
        values = np.abs(np.asarray(values, dtype=float))
        positive = np.where(values > 0, values, np.nan)
        if np.any(np.isfinite(positive)):
            ax.semilogy(np.arange(len(values)), positive, "o-", ms=3, label=key)
    ax.set(xlabel="iteration", title="solver convergence (|value|, log scale)")
    ax.legend(fontsize=7)
    return fig


def _save(fig, path):
    import matplotlib.pyplot as plt

    tmp = path + ".tmp.png"
    try:
        if not getattr(fig, "locomo_fixed_layout", False):
            fig.tight_layout()
        fig.savefig(tmp, dpi=DPI)
        os.replace(tmp, path)
    except OSError as e:
        raise ResultsError(f"can't write '{path}': {e.strerror or e}") from e
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)


def plot_summary(motion):
    fig, grid = _figure(2, 3, (18, 9))
    (a, b, c), (d, e, f) = grid
    plot_base_com(motion, a, b)
    lv = next((lv for _, lv in _levels_with_forces(motion)), None)
    if lv is not None:
        t = _node_time(lv)
        for j, frame in enumerate(lv.contact_frames):
            c.plot(t, lv.contact_force[:, j, 2], label=frame)
        c.set(xlabel="time (s)", ylabel="N", title=f"normal contact forces ({lv.label})")
        c.legend(fontsize=7)
    else:
        c.text(0.5, 0.5, "no contact forces", ha="center", transform=c.transAxes)
    level = next((lv for lv in motion.levels if lv.kind == "whole_body"), None)
    tau = _torque_matrix(level) if level is not None else None
    if tau is not None:
        d.plot(_node_time(level)[: len(tau)], tau, lw=0.8)
        if level.torque_limit is not None:
            finite = level.torque_limit[np.isfinite(level.torque_limit) & (level.torque_limit < 1e30)]
            if len(finite):
                d.axhline(finite.min(), color="C3", lw=0.8)
                d.axhline(-finite.min(), color="C3", lw=0.8)
        d.set(xlabel="time (s)", ylabel="N m", title="joint torques (red: ± smallest limit)")
    else:
        d.text(0.5, 0.5, "no joint torques", ha="center", transform=d.transAxes)
    if any(lv.angular_momentum is not None for lv in motion.levels):
        plot_momentum(motion, e)
    else:
        e.text(0.5, 0.5, "no angular momentum", ha="center", transform=e.transAxes)
    if any(len(v) for v in motion.history.values()):
        plot_convergence(motion, f)
    else:
        f.text(0.5, 0.5, "no solver history", ha="center", transform=f.transAxes)
    s = motion.summary
    title = f"{motion.name} ({motion.kind.replace('_', '-')})"
    if "iterations" in s:
        title += f": {s.get('solver', '')} {s['iterations']} iterations, cost {s.get('cost', float('nan')):.6g}, " \
                 f"{s.get('status', '')}"
    fig.suptitle(title)
    return fig


FIGURES = (("base_com", plot_base_com), ("contact_forces", plot_contact_forces),
           ("joint_torques", plot_joint_torques), ("momentum", plot_momentum),
           ("convergence", plot_convergence), ("summary", plot_summary))


def write_plots(motion, directory):
    """Writes DIRECTORY/<motion name>_<figure>.png for every figure the motion has data for; returns the
    paths written."""
    try:
        os.makedirs(directory, exist_ok=True)
    except (OSError, ValueError) as e:
        raise ResultsError(f"--out '{directory}' can't be used as a folder: {getattr(e, 'strerror', None) or e}") from e
    if not os.path.isdir(directory):
        raise ResultsError(f"--out '{directory}' is not a folder")
    written = []
    for name, plot in FIGURES:
        fig = plot(motion)
        if fig is None:
            continue
        path = os.path.join(directory, f"{motion.name}_{name}.png")
        _save(fig, path)
        written.append(path)
    return written
