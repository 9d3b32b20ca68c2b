"""Plots of a learned feasibility model (matplotlib, Agg backend): per frame, the KDE and the chosen
GMM projected on the three coordinate planes; per robot, KL(KDE‖GMM) against the number of components
and the sample clouds."""
from __future__ import annotations

import os

import numpy as np

PLANES = ((0, 1), (0, 2), (1, 2))
AXES = "xyz"
GRID = 50
CLOUD_POINTS = 3000


def _figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path):
    """Atomic: a temporary file in the same folder, then rename."""
    from .._files import atomic_write

    return atomic_write(path, lambda f: fig.savefig(f, dpi=110, format="png"), binary=True, what="plot")


def _gmm_marginal_logpdf(model, dims, pts):
    from .model import FeasibilityModel

    dims = list(dims)
    marginal = FeasibilityModel(model.weights, model.means[:, dims],
                                model.covariances[:, dims][:, :, dims])
    return marginal.log_density(pts)


def projections(model, kde, points, path):
    plt = _figure()
    fig, axes = plt.subplots(2, 3, figsize=(12, 7.5))
    lo, hi = points.min(axis=0), points.max(axis=0)
    pad = 0.1 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    for col, (i, j) in enumerate(PLANES):
        gx, gy = np.meshgrid(np.linspace(lo[i], hi[i], GRID), np.linspace(lo[j], hi[j], GRID))
        pts = np.column_stack([gx.ravel(), gy.ravel()])
        dens = {"KDE": kde.marginal([i, j]).pdf(pts.T),
                f"GMM ({model.n_components} components)": np.exp(_gmm_marginal_logpdf(model, (i, j), pts))}
        levels = np.linspace(0, max(d.max() for d in dens.values()), 12)[1:]
        for row, (name, d) in enumerate(dens.items()):
            ax = axes[row, col]
            ax.contourf(gx, gy, d.reshape(gx.shape), levels=levels, cmap="viridis", extend="max")
            ax.set_xlabel(f"{AXES[i]} (m)")
            ax.set_ylabel(f"{AXES[j]} (m)")
            ax.set_title(f"{name}: {AXES[i]}{AXES[j]}", fontsize=9)
    fig.suptitle(f"{model.robot} — CoM in {model.frame}: KDE vs GMM marginals")
    fig.tight_layout()
    out = _save(fig, path)
    plt.close(fig)
    return out


def kl_curves(result, path):
    plt = _figure()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for frame, model in result.models.items():
        kl = np.array(model.fit["kl_kde_gmm"])
        se = np.array(model.fit["kl_stderr"])
        ks = np.arange(1, kl.size + 1)
        line, = ax.plot(ks, kl, "o-", label=frame)
        ax.fill_between(ks, kl - 2 * se, kl + 2 * se, color=line.get_color(), alpha=0.15)
        k = model.fit["chosen_k"]
        ax.plot([k], [kl[k - 1]], "s", color=line.get_color(), markersize=10, markerfacecolor="none")
    ax.set_xlabel("number of components K")
    ax.set_ylabel("KL(KDE ‖ GMM) (nats, Monte-Carlo)")
    ax.set_title(f"{result.samples.robot}: mixture size (squares: chosen)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out = _save(fig, path)
    plt.close(fig)
    return out


def sample_clouds(result, path):
    plt = _figure()
    frames = list(result.models)
    fig = plt.figure(figsize=(4.2 * len(frames), 4.2))
    rng = np.random.default_rng(0)
    for n, frame in enumerate(frames):
        pts = result.samples.com[frame]
        pick = rng.choice(len(pts), size=min(CLOUD_POINTS, len(pts)), replace=False)
        ax = fig.add_subplot(1, len(frames), n + 1, projection="3d")
        ax.scatter(*pts[pick].T, s=1, alpha=0.3)
        ax.set_title(frame, fontsize=9)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
    fig.suptitle(f"{result.samples.robot}: CoM in each end-effector frame ({len(result.samples.configurations)} "
                 f"collision-free samples)")
    out = _save(fig, path)
    plt.close(fig)
    return out


def write_all(result, out):
    robot = result.samples.robot
    files = [projections(m, result.kdes[f], result.samples.com[f], os.path.join(out, f"{robot}__{f}_projections.png"))
             for f, m in result.models.items()]
    files.append(kl_curves(result, os.path.join(out, f"{robot}__kl.png")))
    files.append(sample_clouds(result, os.path.join(out, f"{robot}__samples.png")))
    return files
