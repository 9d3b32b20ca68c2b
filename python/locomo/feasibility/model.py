"""The learned kinematic-feasibility measure of one end-effector: a Gaussian mixture p(c) over the CoM
position c expressed in the end-effector's frame (thesis ch. 2). The centroidal cost is the log barrier
−Σᵢ log pᵢ(cᵢ) over the end-effectors in contact; this module gives it with its exact gradient and a
positive semi-definite Hessian approximation (the reference for the C++ port).

    log p(c) = logsumexp_k [log w_k + log N(c; μ_k, Σ_k)]
    ∇ log p  = Σ_k r_k g_k,      g_k = −Σ_k⁻¹ (c − μ_k),   r_k = w_k N_k / p (responsibilities)
    ∇² log p = Σ_k r_k (g_k g_kᵀ − Σ_k⁻¹) − ∇ log p ∇ log pᵀ
    so ∇²(−log p) = Σ_k r_k Σ_k⁻¹ − Cov_r(g); dropping −Cov_r(g) ⪯ 0 leaves Σ_k r_k Σ_k⁻¹ ⪰ 0.
"""
from __future__ import annotations

import json
import math
import os

import numpy as np

FORMAT = "locomo.feasibility_model/1"


class FeasibilityModelError(ValueError):
    """A model file or model parameters that are not valid; the message names the field."""


class FeasibilityModel:
    """GMM of the CoM in `frame`'s coordinates: `weights` (K), `means` (K×3), `covariances` (K×3×3)."""

    def __init__(self, weights, means, covariances, robot: str = "", frame: str = "", fit: dict | None = None):
        try:
            w = np.array(weights, dtype=float).reshape(-1)
            mu = np.array(means, dtype=float)
            cov = np.array(covariances, dtype=float)
        except (TypeError, ValueError) as e:
            raise FeasibilityModelError(f"weights, means and covariances must be numeric arrays: {e}") from None
        K = w.size
        if K == 0:
            raise FeasibilityModelError("weights: a mixture needs at least one component")
        if mu.ndim != 2 or mu.shape[0] != K:
            raise FeasibilityModelError(f"means must be {K}×d, got shape {mu.shape}")
        d = mu.shape[1]
        if cov.shape != (K, d, d):
            raise FeasibilityModelError(f"covariances must be {K}×{d}×{d}, got shape {cov.shape}")
        for name, a in (("weights", w), ("means", mu), ("covariances", cov)):
            if not np.all(np.isfinite(a)):
                raise FeasibilityModelError(f"{name} must be finite")
        if np.any(w <= 0) or abs(w.sum() - 1) > 1e-6:
            raise FeasibilityModelError(f"weights must be > 0 and sum to 1, got sum {w.sum()}")
        if np.max(np.abs(cov - cov.transpose(0, 2, 1))) > 1e-9 * max(1.0, np.max(np.abs(cov))):
            raise FeasibilityModelError("covariances must be symmetric")
        try:
            L = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            raise FeasibilityModelError("covariances must be positive definite") from None
        self.robot, self.frame, self.fit = str(robot), str(frame), dict(fit or {})
        self.weights, self.means, self.covariances = w / w.sum(), mu, cov
        self.dim = d
        self._L_inv = np.linalg.inv(L)                           # Σ⁻¹ = L⁻ᵀ L⁻¹
        self.precisions = np.einsum("kji,kjl->kil", self._L_inv, self._L_inv)
        # log w_k − ½ (d log 2π + log det Σ_k)
        self._log_norm = (np.log(self.weights) - 0.5 * d * math.log(2 * math.pi)
                          - np.sum(np.log(np.diagonal(L, axis1=1, axis2=2)), axis=1))
        for a in (self.weights, self.means, self.covariances, self.precisions):
            a.setflags(write=False)

    @property
    def n_components(self) -> int:
        return self.weights.size

    def __repr__(self):
        return f"FeasibilityModel({self.robot}/{self.frame}, {self.n_components} components)"

    # ------------------------------------------------------------------ evaluation
    def _points(self, c):
        try:
            x = np.asarray(c, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"c must be a point of size {self.dim} or an n×{self.dim} array, got {c!r}") from None
        single = x.ndim == 1
        x = np.atleast_2d(x)
        if x.ndim != 2 or x.shape[1] != self.dim:
            raise ValueError(f"c must be a point of size {self.dim} or an n×{self.dim} array, got shape {np.shape(c)}")
        if not np.all(np.isfinite(x)):
            raise ValueError("c must be finite")
        return x, single

    def _component_log_terms(self, x):
        """(n, K): log w_k + log N(x; μ_k, Σ_k), and the whitened residuals (n, K, d)."""
        z = np.einsum("kij,nkj->nki", self._L_inv, x[:, None, :] - self.means[None])
        return self._log_norm[None] - 0.5 * np.sum(z * z, axis=2), z

    def log_density(self, c):
        """log p(c) for one point (float) or n points (array), by logsumexp (no underflow far away)."""
        from scipy.special import logsumexp  # here, not at import: `locomo --help` stays fast

        x, single = self._points(c)
        terms, _ = self._component_log_terms(x)
        out = logsumexp(terms, axis=1)
        return float(out[0]) if single else out

    def _responsibilities(self, x):
        from scipy.special import logsumexp

        terms, _ = self._component_log_terms(x)
        return np.exp(terms - logsumexp(terms, axis=1, keepdims=True))   # (n, K), rows sum to 1

    def gradient(self, c):
        """∇ log p(c) = −Σ_k r_k Σ_k⁻¹ (c − μ_k): (d,) for one point, (n, d) for n."""
        x, single = self._points(c)
        r = self._responsibilities(x)
        g = -np.einsum("kij,nkj->nki", self.precisions, x[:, None, :] - self.means[None])  # (n, K, d)
        out = np.einsum("nk,nki->ni", r, g)
        return out[0] if single else out

    def hessian(self, c):
        """Exact ∇² log p(c) (d×d, or n×d×d)."""
        x, single = self._points(c)
        r = self._responsibilities(x)
        g = -np.einsum("kij,nkj->nki", self.precisions, x[:, None, :] - self.means[None])
        mean_g = np.einsum("nk,nki->ni", r, g)
        H = (np.einsum("nk,nki,nkj->nij", r, g, g) - np.einsum("nk,kij->nij", r, self.precisions)
             - np.einsum("ni,nj->nij", mean_g, mean_g))
        return H[0] if single else H

    def cost_hessian_approximation(self, c):
        """Σ_k r_k Σ_k⁻¹: a positive semi-definite approximation of ∇²(−log p)(c) (see the module doc);
        the exact one is this minus the responsibility-weighted covariance of the g_k."""
        x, single = self._points(c)
        H = np.einsum("nk,kij->nij", self._responsibilities(x), self.precisions)
        return H[0] if single else H

    def sample(self, n, seed=0):
        """n points drawn from the mixture (for checks and plots)."""
        rng = np.random.default_rng(seed)
        k = rng.choice(self.n_components, size=n, p=self.weights)
        z = rng.standard_normal((n, self.dim))
        L = np.linalg.cholesky(self.covariances)
        return self.means[k] + np.einsum("nij,nj->ni", L[k], z)

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict:
        return {"format": FORMAT, "robot": self.robot, "frame": self.frame, "dimension": self.dim,
                "quantity": "CoM position in the end-effector frame (m)",
                "weights": self.weights.tolist(), "means": self.means.tolist(),
                "covariances": self.covariances.tolist(), "fit": self.fit}

    @classmethod
    def from_dict(cls, d, where="model") -> "FeasibilityModel":
        if not isinstance(d, dict):
            raise FeasibilityModelError(f"{where}: a feasibility model is a JSON object")
        if d.get("format") != FORMAT:
            raise FeasibilityModelError(f"{where}: format must be {FORMAT!r}, got {d.get('format')!r}")
        for key in ("weights", "means", "covariances"):
            if key not in d:
                raise FeasibilityModelError(f"{where}: missing field '{key}'")
        try:
            return cls(d["weights"], d["means"], d["covariances"], d.get("robot", ""), d.get("frame", ""),
                       d.get("fit"))
        except FeasibilityModelError as e:
            raise FeasibilityModelError(f"{where}: {e}") from None

    def save(self, path):
        """Writes the model as JSON atomically (temporary file in the target folder, then rename)."""
        from .._files import atomic_write_json

        path = os.fspath(path)
        try:
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        except OSError as e:
            raise FeasibilityModelError(f"can't create the folder of '{path}': {e.strerror or e}") from e
        return atomic_write_json(path, self.to_dict(), FeasibilityModelError, "model")

    @classmethod
    def load_file(cls, path) -> "FeasibilityModel":
        path = os.fspath(path)
        try:
            with open(path) as f:
                d = json.load(f)
        except OSError as e:
            raise FeasibilityModelError(f"can't read feasibility model '{path}': {e.strerror or e}") from e
        except ValueError as e:
            raise FeasibilityModelError(f"'{path}' is not valid JSON: {e}") from e
        return cls.from_dict(d, f"'{path}'")


def feasibility_cost(models, c, placements):
    """−Σᵢ log pᵢ(Rᵢᵀ (c − pᵢ)) over the end-effectors in contact, its gradient in c and the PSD
    Hessian approximation Σᵢ Rᵢ Hᵢ Rᵢᵀ. models: list of FeasibilityModel; placements: their 4×4
    world placements (e.g. a contact sequence phase's contacts)."""
    c = np.asarray(c, dtype=float)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise ValueError(f"c must be a finite 3-vector, got {c!r}")
    if len(models) != len(placements):
        raise ValueError(f"models and placements must have the same length ({len(models)} ≠ {len(placements)})")
    cost, grad, hess = 0.0, np.zeros(3), np.zeros((3, 3))
    for m, M in zip(models, placements):
        M = np.asarray(M, dtype=float)
        if M.shape != (4, 4):
            raise ValueError(f"placements must be 4×4, got shape {M.shape}")
        R, p = M[:3, :3], M[:3, 3]
        local = R.T @ (c - p)
        cost -= m.log_density(local)
        grad -= R @ m.gradient(local)
        hess += R @ m.cost_hessian_approximation(local) @ R.T
    return cost, grad, hess
