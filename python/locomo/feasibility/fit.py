"""Fitting the feasibility measure (thesis ch. 2): a Gaussian KDE of the CoM samples as ground truth,
Gaussian mixtures of 1…K components by EM, and the mixture size chosen by the Monte-Carlo estimate of
KL(KDE ‖ GMM) (Hershey & Olsen, "Approximating the Kullback Leibler divergence between Gaussian mixture
models", ICASSP 2007):

    KL(f ‖ g) ≈ (1/M) Σ_m [log f(x_m) − log g(x_m)],   x_m ~ f.

The same draws x_m serve every K (common random numbers), so the differences between sizes are less
noisy than each estimate. Rule: the smallest K whose KL is within max(KL_TOL, 2 standard errors of the
difference) of the smallest KL over 1…K_max.
"""
from __future__ import annotations

import time
import warnings

import numpy as np

from .model import FeasibilityModel

KL_TOL = 0.02          # nats: sizes whose KL differ by less than this are equally good
DEFAULT_K_MAX = 10
DEFAULT_MC_SAMPLES = 4000


def fit_kde(points):
    from scipy.stats import gaussian_kde

    return gaussian_kde(np.asarray(points, dtype=float).T)   # Scott's rule bandwidth


def fit_gmm(points, k, seed):
    from sklearn.mixture import GaussianMixture

    gmm = GaussianMixture(n_components=k, covariance_type="full", random_state=seed, n_init=2,
                          max_iter=500, tol=1e-4, reg_covar=1e-6)
    from sklearn.exceptions import ConvergenceWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # reported as em_converged instead
        gmm.fit(points)
    converged = bool(gmm.converged_)
    return gmm, converged


def choose_size(kl, diff_stderr):
    """Index of the smallest size whose KL is within max(KL_TOL, 2·stderr) of the best."""
    kl = np.asarray(kl)
    best = int(np.argmin(kl))
    for i in range(len(kl)):
        if kl[i] - kl[best] <= max(KL_TOL, 2.0 * diff_stderr[i]):
            return i
    return best


def fit_mixtures(points, robot="", frame="", k_max=DEFAULT_K_MAX, seed=0, mc_samples=DEFAULT_MC_SAMPLES,
                 progress=False, extra_fit=None):
    """GMMs of 1…k_max components; returns (chosen FeasibilityModel, diagnostics dict, all models, kde).
    BLAS/OpenMP run on one thread: on these small problems more threads only contend (15–60× slower
    with a loaded machine)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return _fit_mixtures(points, robot, frame, k_max, seed, mc_samples, progress, extra_fit)


def _fit_mixtures(points, robot, frame, k_max, seed, mc_samples, progress, extra_fit):
    from tqdm import tqdm

    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[0] < 2 or points.shape[1] < 1:
        raise ValueError(f"points must be an n×d array with n ≥ 2, got shape {points.shape}")
    if isinstance(k_max, bool) or not isinstance(k_max, (int, np.integer)) or not 1 <= k_max <= points.shape[0]:
        raise ValueError(f"k_max must be an integer in [1, {points.shape[0]}], got {k_max!r}")
    if isinstance(mc_samples, bool) or not isinstance(mc_samples, (int, np.integer)) or mc_samples < 2:
        raise ValueError(f"mc_samples must be an integer ≥ 2, got {mc_samples!r}")
    t0 = time.perf_counter()
    kde = fit_kde(points)
    rng = np.random.default_rng(seed)
    x_mc = kde.resample(mc_samples, seed=rng).T
    log_f = kde.logpdf(x_mc.T)
    models, kl, kl_se, diffs, loglik, bic, converged = [], [], [], [], [], [], []
    for k in tqdm(range(1, k_max + 1), desc=f"{robot}/{frame}: GMMs", disable=not progress, leave=False):
        gmm, ok = fit_gmm(points, k, seed)
        m = FeasibilityModel(gmm.weights_, gmm.means_, gmm.covariances_, robot, frame)
        d = log_f - m.log_density(x_mc)
        models.append(m)
        diffs.append(d)
        kl.append(float(np.mean(d)))
        kl_se.append(float(np.std(d, ddof=1) / np.sqrt(mc_samples)))
        loglik.append(float(gmm.score(points)))
        bic.append(float(gmm.bic(points)))
        converged.append(ok)
    best = int(np.argmin(kl))
    diff_se = [float(np.std(diffs[i] - diffs[best], ddof=1) / np.sqrt(mc_samples)) for i in range(k_max)]
    chosen = choose_size(kl, diff_se)
    seconds = time.perf_counter() - t0
    fit = dict(extra_fit or {})
    fit.update({
        "n_samples": int(points.shape[0]),
        "seed": int(seed),
        "k_max": int(k_max),
        "chosen_k": chosen + 1,
        "rule": f"smallest K with KL(KDE||GMM_K) - min_K KL <= max({KL_TOL}, 2 standard errors of the difference)",
        "kl_kde_gmm": kl,
        "kl_stderr": kl_se,
        "kl_diff_stderr": diff_se,
        "mc_samples": int(mc_samples),
        "kde": "scipy.stats.gaussian_kde, Scott's rule",
        "kde_bandwidth_factor": float(kde.factor),
        "mean_log_likelihood": loglik,
        "bic": bic,
        "em_converged": converged,
        "fit_time_s": seconds,
    })
    m = models[chosen]
    model = FeasibilityModel(m.weights, m.means, m.covariances, robot, frame, fit)
    return model, fit, models, kde
