// BoxQP: the box-constrained QP of the Box-(F)DDP backward pass (projected Newton).
#include "locomo/core/solvers.hpp"

namespace locomo {

// ---------------------------------------------------------------- BoxQP
BoxQP::BoxQP(int n)
    : n_(n), free_(std::size_t(n), true), free_idx_(std::size_t(n), 0), Hff_(MatrixXd::Zero(n, n)), rhs_(),
      g_(VectorXd::Zero(n)), dx_(VectorXd::Zero(n)), Hz_(VectorXd::Zero(n)), x_try_(VectorXd::Zero(n)), gf_(VectorXd::Zero(n)) {}

void BoxQP::factorizeFree(const MatRef& H) {
  nfree_ = 0;
  for (int i = 0; i < n_; ++i)
    if (free_[std::size_t(i)]) free_idx_[std::size_t(nfree_++)] = i;
  for (int a = 0; a < nfree_; ++a)
    for (int b = 0; b < nfree_; ++b) Hff_(a, b) = H(free_idx_[std::size_t(a)], free_idx_[std::size_t(b)]);
}

bool BoxQP::solve(const MatRef& H, const VecRef& q, const VecRef& lb, const VecRef& ub, VecOut x) {
  auto value = [&](const VectorXd& z) {
    Hz_.noalias() = H * z;
    return 0.5 * z.dot(Hz_) + q.dot(z);
  };
  x = x.cwiseMax(lb).cwiseMin(ub);
  for (int it = 0; it < max_iter_; ++it) {
    g_.noalias() = H * x;
    g_ += q;
    // clamped: on a bound with the gradient pushing outwards
    for (int i = 0; i < n_; ++i)
      free_[std::size_t(i)] = !((x[i] <= lb[i] && g_[i] > 0.) || (x[i] >= ub[i] && g_[i] < 0.));
    factorizeFree(H);
    if (nfree_ == 0) return true;
    double gnorm = 0.;
    for (int a = 0; a < nfree_; ++a) gnorm = std::max(gnorm, std::abs(g_[free_idx_[std::size_t(a)]]));
    Eigen::Ref<MatrixXd> Hff(Hff_.topLeftCorner(nfree_, nfree_));
    Eigen::LLT<Eigen::Ref<MatrixXd>> llt(Hff);  // in place: Hff_ keeps the factor for feedback()
    if (llt.info() != Eigen::Success) return false;
    if (gnorm < 1e-12) return true;
    // Newton step on the free variables: dx_f = −H_ff⁻¹ g_f, projected line search (Armijo)
    for (int a = 0; a < nfree_; ++a) gf_[a] = g_[free_idx_[std::size_t(a)]];
    llt.solveInPlace(gf_.head(nfree_));
    dx_.setZero();
    for (int a = 0; a < nfree_; ++a) dx_[free_idx_[std::size_t(a)]] = -gf_[a];
    x_try_ = x;
    const double v0 = value(x_try_), slope = g_.dot(dx_);
    double step = 1.;
    bool improved = false;
    while (step > 1e-12) {
      x_try_ = (x + step * dx_).cwiseMax(lb).cwiseMin(ub);
      if (value(x_try_) - v0 <= 0.1 * step * slope) {
        improved = true;
        break;
      }
      step *= 0.5;
    }
    if (!improved) return true;  // stationary up to round-off
    const double change = (x_try_ - x).lpNorm<Eigen::Infinity>();
    x = x_try_;
    if (change < 1e-14) return true;
  }
  return true;
}

void BoxQP::feedback(const MatRef& B, MatOut X) {
  X.setZero();
  if (nfree_ == 0) return;
  if (rhs_.rows() < n_ || rhs_.cols() != B.cols()) rhs_.resize(n_, B.cols());  // once per size
  for (int a = 0; a < nfree_; ++a) rhs_.row(a) = B.row(free_idx_[std::size_t(a)]);
  // Hff_ holds the Cholesky factor L of H_ff (lower triangle) from solve()
  auto L = Hff_.topLeftCorner(nfree_, nfree_).triangularView<Eigen::Lower>();
  auto block = rhs_.topRows(nfree_);
  L.solveInPlace(block);
  L.transpose().solveInPlace(block);
  for (int a = 0; a < nfree_; ++a) X.row(free_idx_[std::size_t(a)]) = rhs_.row(a);
}

}  // namespace locomo
