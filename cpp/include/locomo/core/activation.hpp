// Activations a(r): turn a residual r into a scalar cost with gradient Ar and Hessian Arr
// (Crocoddyl's table of activations; thesis table 4.1).
#pragma once

#include "locomo/core/fwd.hpp"

namespace locomo {

struct ActivationData {
  explicit ActivationData(int nr) : a(0.), Ar(VectorXd::Zero(nr)), Arr(MatrixXd::Zero(nr, nr)) {}
  double a;
  VectorXd Ar;
  MatrixXd Arr;
};

class Activation {
 public:
  explicit Activation(int nr);
  virtual ~Activation() = default;
  int nr() const { return nr_; }
  /// Arr is diagonal for every activation that says so: costs then skip the dense product.
  virtual bool diagonal_hessian() const { return true; }
  /// a(r) ≥ 0 for every r (all of locomo's activations; a subclass must opt in).
  virtual bool nonnegative() const { return false; }
  virtual void calc(ActivationData& data, const VecRef& r) const = 0;
  virtual void calcDiff(ActivationData& data, const VecRef& r) const = 0;
  std::shared_ptr<ActivationData> createData() const { return std::make_shared<ActivationData>(nr_); }

 protected:
  int nr_;
};

/// a = ½‖r‖²
class ActivationQuadratic : public Activation {
 public:
  explicit ActivationQuadratic(int nr);
  bool nonnegative() const override { return true; }
  void calc(ActivationData& data, const VecRef& r) const override;
  void calcDiff(ActivationData& data, const VecRef& r) const override;
};

/// a = ½ Σ wᵢ rᵢ², w ≥ 0
class ActivationWeightedQuadratic : public Activation {
 public:
  explicit ActivationWeightedQuadratic(const VecRef& weights);
  bool nonnegative() const override { return true; }
  const VectorXd& weights() const { return weights_; }
  void calc(ActivationData& data, const VecRef& r) const override;
  void calcDiff(ActivationData& data, const VecRef& r) const override;

 private:
  VectorXd weights_;
};

/// a = ½‖min(r − lb, 0)‖² + ½‖max(r − ub, 0)‖²: zero inside [lb, ub], quadratic outside.
class ActivationQuadraticBarrier : public Activation {
 public:
  ActivationQuadraticBarrier(const VecRef& lb, const VecRef& ub);
  bool nonnegative() const override { return true; }
  const VectorXd& lb() const { return lb_; }
  const VectorXd& ub() const { return ub_; }
  void calc(ActivationData& data, const VecRef& r) const override;
  void calcDiff(ActivationData& data, const VecRef& r) const override;

 private:
  VectorXd lb_, ub_;
};

/// Weighted quadratic barrier: a = ½ Σ wᵢ (violation of [lbᵢ, ubᵢ])².
class ActivationWeightedQuadraticBarrier : public Activation {
 public:
  ActivationWeightedQuadraticBarrier(const VecRef& lb, const VecRef& ub, const VecRef& weights);
  bool nonnegative() const override { return true; }
  void calc(ActivationData& data, const VecRef& r) const override;
  void calcDiff(ActivationData& data, const VecRef& r) const override;

 private:
  VectorXd lb_, ub_, weights_;
};

/// Smooth abs: a = sqrt(eps + ‖r‖²), a smooth 2-norm (eps = 1 by default).
class ActivationSmoothAbs : public Activation {
 public:
  explicit ActivationSmoothAbs(int nr, double eps = 1.);
  bool nonnegative() const override { return true; }
  bool diagonal_hessian() const override { return false; }
  void calc(ActivationData& data, const VecRef& r) const override;
  void calcDiff(ActivationData& data, const VecRef& r) const override;

 private:
  double eps_;
};

}  // namespace locomo
