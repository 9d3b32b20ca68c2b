// Gaussian-mixture negative log-density activation (the learned feasibility cost, thesis ch. 2).
#include "locomo/centroidal/activation_gmm.hpp"

#include <Eigen/Cholesky>
#include <cmath>

namespace locomo {

ActivationGMMNegLogDensity::ActivationGMMNegLogDensity(const VecRef& weights, const MatRef& means,
                                                       const std::vector<MatrixXd>& covariances)
    : Activation(int(means.cols())), weights_(weights), means_(means), covariances_(covariances) {
  const Eigen::Index K = weights.size(), d = means.cols();
  if (K < 1 || K > kMaxComponents)
    throw std::invalid_argument("weights: the mixture needs 1 to " + std::to_string(kMaxComponents) +
                                " components, got " + std::to_string(K));
  if (d < 1 || d > kMaxDimension)
    throw std::invalid_argument("means: dimension must be 1 to " + std::to_string(kMaxDimension) + ", got " +
                                std::to_string(d));
  check_size("means (rows, one per component)", means.rows(), K);
  check_size("covariances (one per component)", Eigen::Index(covariances.size()), K);
  check_finite("weights", weights);
  check_finite("means", means);
  if ((weights.array() <= 0.).any()) throw std::invalid_argument("weights must be > 0");
  if (std::abs(weights.sum() - 1.) > 1e-6)
    throw std::invalid_argument("weights must sum to 1 (to 1e-6), got " + std::to_string(weights.sum()));
  log_constants_.resize(K);
  for (Eigen::Index i = 0; i < K; ++i) {
    const MatrixXd& S = covariances[std::size_t(i)];
    const std::string name = "covariances[" + std::to_string(i) + "]";
    if (S.rows() != d || S.cols() != d)
      throw std::invalid_argument(name + " has shape " + std::to_string(S.rows()) + "×" + std::to_string(S.cols()) +
                                  ", expected " + std::to_string(d) + "×" + std::to_string(d));
    check_finite(name, S);
    if (!S.isApprox(S.transpose(), 1e-9)) throw std::invalid_argument(name + " is not symmetric");
    Eigen::LLT<MatrixXd> llt(S);
    if (llt.info() != Eigen::Success) throw std::invalid_argument(name + " is not positive definite");
    const MatrixXd L = llt.matrixL();
    const MatrixXd Linv = L.triangularView<Eigen::Lower>().solve(MatrixXd::Identity(d, d));
    inverse_factors_.push_back(Linv);
    precisions_.push_back(Linv.transpose() * Linv);
    const double log_det = 2. * L.diagonal().array().log().sum();
    log_constants_[i] = std::log(weights[i]) - 0.5 * (double(d) * std::log(2. * M_PI) + log_det);
  }
}

double ActivationGMMNegLogDensity::log_terms(const VecRef& r, Terms& terms) const {
  const Eigen::Index K = weights_.size();
  terms.resize(K);
  Vec dr(nr_), z(nr_);
  for (Eigen::Index i = 0; i < K; ++i) {
    dr = r - means_.row(i).transpose();
    z.noalias() = inverse_factors_[std::size_t(i)] * dr;
    terms[i] = log_constants_[i] - 0.5 * z.squaredNorm();
  }
  const double top = terms.maxCoeff();  // log-sum-exp: log Σ exp(l_i) = top + log Σ exp(l_i − top)
  return top + std::log((terms.array() - top).exp().sum());
}

void ActivationGMMNegLogDensity::calc(ActivationData& data, const VecRef& r) const {
  Terms terms;
  data.a = -log_terms(r, terms);
}

void ActivationGMMNegLogDensity::calcDiff(ActivationData& data, const VecRef& r) const {
  Terms rho;
  const double lse = log_terms(r, rho);
  rho = (rho.array() - lse).exp();  // responsibilities ρ_i
  data.Ar.setZero();
  data.Arr.setZero();
  Vec dr(nr_);
  for (Eigen::Index i = 0; i < rho.size(); ++i) {
    const MatrixXd& P = precisions_[std::size_t(i)];
    dr = r - means_.row(i).transpose();
    data.Ar.noalias() += rho[i] * (P * dr);   // Σ ρ_i Σ_i⁻¹ (r − μ_i)
    data.Arr.noalias() += rho[i] * P;         // Σ ρ_i Σ_i⁻¹ (see the header: the −Cov_ρ(g) term dropped)
  }
}

}  // namespace locomo
