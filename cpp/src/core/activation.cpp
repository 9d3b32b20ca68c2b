// Activations: quadratic, weighted, barriers, smooth absolute value.
#include <cmath>

#include "bounds.hpp"
#include "locomo/core/activation.hpp"

namespace locomo {

// ---------------------------------------------------------------- Activations
Activation::Activation(int nr) : nr_(nr) {
  if (nr < 0) throw std::invalid_argument("activation: residual size must be ≥ 0");
}

ActivationQuadratic::ActivationQuadratic(int nr) : Activation(nr) {}
void ActivationQuadratic::calc(ActivationData& d, const VecRef& r) const { d.a = 0.5 * r.squaredNorm(); }
void ActivationQuadratic::calcDiff(ActivationData& d, const VecRef& r) const {
  d.Ar = r;
  d.Arr.diagonal().setOnes();
}

ActivationWeightedQuadratic::ActivationWeightedQuadratic(const VecRef& w) : Activation(int(w.size())), weights_(w) {
  check_finite("weights", w);
  if ((w.array() < 0.).any()) throw std::invalid_argument("weights must be ≥ 0");
}
void ActivationWeightedQuadratic::calc(ActivationData& d, const VecRef& r) const {
  check_size("residual", r.size(), nr_);
  d.a = 0.5 * r.dot(weights_.cwiseProduct(r));
}
void ActivationWeightedQuadratic::calcDiff(ActivationData& d, const VecRef& r) const {
  d.Ar = weights_.cwiseProduct(r);
  d.Arr.diagonal() = weights_;
}

ActivationQuadraticBarrier::ActivationQuadraticBarrier(const VecRef& lb, const VecRef& ub)
    : Activation(int(lb.size())), lb_(lb), ub_(ub) {
  check_bounds(lb, ub);
}
void ActivationQuadraticBarrier::calc(ActivationData& d, const VecRef& r) const {
  d.a = 0.5 * (r - lb_).cwiseMin(0.).squaredNorm() + 0.5 * (r - ub_).cwiseMax(0.).squaredNorm();
}
void ActivationQuadraticBarrier::calcDiff(ActivationData& d, const VecRef& r) const {
  d.Ar = (r - lb_).cwiseMin(0.) + (r - ub_).cwiseMax(0.);
  for (int i = 0; i < nr_; ++i) d.Arr(i, i) = (r[i] < lb_[i] || r[i] > ub_[i]) ? 1. : 0.;
}

ActivationWeightedQuadraticBarrier::ActivationWeightedQuadraticBarrier(const VecRef& lb, const VecRef& ub,
                                                                       const VecRef& w)
    : Activation(int(lb.size())), lb_(lb), ub_(ub), weights_(w) {
  check_bounds(lb, ub);
  check_size("weights", w.size(), lb.size());
  if ((w.array() < 0.).any() || !w.allFinite()) throw std::invalid_argument("weights must be finite and ≥ 0");
}
void ActivationWeightedQuadraticBarrier::calc(ActivationData& d, const VecRef& r) const {
  d.a = 0.;
  for (int i = 0; i < nr_; ++i) {
    const double viol = std::min(r[i] - lb_[i], 0.) + std::max(r[i] - ub_[i], 0.);
    d.a += 0.5 * weights_[i] * viol * viol;
  }
}
void ActivationWeightedQuadraticBarrier::calcDiff(ActivationData& d, const VecRef& r) const {
  for (int i = 0; i < nr_; ++i) {
    const double viol = std::min(r[i] - lb_[i], 0.) + std::max(r[i] - ub_[i], 0.);
    d.Ar[i] = weights_[i] * viol;
    d.Arr(i, i) = (r[i] < lb_[i] || r[i] > ub_[i]) ? weights_[i] : 0.;
  }
}

ActivationSmoothAbs::ActivationSmoothAbs(int nr, double eps) : Activation(nr), eps_(eps) {
  if (!(eps > 0.)) throw std::invalid_argument("ActivationSmoothAbs: eps must be > 0");
}
void ActivationSmoothAbs::calc(ActivationData& d, const VecRef& r) const { d.a = std::sqrt(eps_ + r.squaredNorm()); }
void ActivationSmoothAbs::calcDiff(ActivationData& d, const VecRef& r) const {
  // a = s, Ar = r / s, Arr = I / s − r rᵀ / s³
  const double s = std::sqrt(eps_ + r.squaredNorm());
  d.Ar = r / s;
  d.Arr.noalias() = -(r * r.transpose()) / (s * s * s);
  d.Arr.diagonal().array() += 1. / s;
}

}  // namespace locomo
