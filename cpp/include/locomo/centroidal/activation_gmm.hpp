// Negative log-density of a Gaussian mixture as an activation: the learned kinematic-feasibility cost
// of the centroidal planner (thesis ch. 2, "kinematic feasibility"; docs/feasibility.md).
#pragma once

#include <vector>

#include "locomo/core/activation.hpp"

namespace locomo {

/// a(r) = −log Σ_i w_i N(r; μ_i, Σ_i), by log-sum-exp over l_i = log w_i − ½ log det(2π Σ_i) − ½ ‖L_i⁻¹ (r − μ_i)‖²
/// (Σ_i = L_i L_iᵀ). With the responsibilities ρ_i = exp(l_i − LSE(l)) and g_i = Σ_i⁻¹ (r − μ_i):
///   Ar = Σ_i ρ_i g_i (exact),
///   ∇²a = Σ_i ρ_i Σ_i⁻¹ − (Σ_i ρ_i g_i g_iᵀ − Ar Arᵀ)  (exact; indefinite between components),
///   Arr = Σ_i ρ_i Σ_i⁻¹ ⪰ 0: the exact Hessian without the −Cov_ρ(g) ⪯ 0 term (Gauss–Newton-like,
///   exact for one component; FeasibilityModel.cost_hessian_approximation in Python).
/// Far from the data every l_i is very negative; the log-sum-exp keeps a, Ar, Arr finite.
class ActivationGMMNegLogDensity : public Activation {
 public:
  static constexpr int kMaxDimension = 6;
  static constexpr int kMaxComponents = 64;
  /// weights (K, > 0, normalized to sum 1 within 1e-6), means (K × d), covariances (K matrices d × d,
  /// symmetric positive definite). d ≤ kMaxDimension, K ≤ kMaxComponents.
  ActivationGMMNegLogDensity(const VecRef& weights, const MatRef& means, const std::vector<MatrixXd>& covariances);
  bool diagonal_hessian() const override { return false; }
  void calc(ActivationData& data, const VecRef& r) const override;
  void calcDiff(ActivationData& data, const VecRef& r) const override;
  int n_components() const { return int(weights_.size()); }
  const VectorXd& weights() const { return weights_; }
  const MatrixXd& means() const { return means_; }
  const std::vector<MatrixXd>& covariances() const { return covariances_; }

 private:
  using Vec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxDimension, 1>;
  using Terms = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxComponents, 1>;
  /// l_i for every component into `terms`; returns LSE(l).
  double log_terms(const VecRef& r, Terms& terms) const;
  VectorXd weights_;
  MatrixXd means_;
  std::vector<MatrixXd> covariances_;
  std::vector<MatrixXd> inverse_factors_;  // L_i⁻¹ (lower triangular)
  std::vector<MatrixXd> precisions_;       // Σ_i⁻¹
  VectorXd log_constants_;                 // log w_i − ½ log det(2π Σ_i)
};

}  // namespace locomo
