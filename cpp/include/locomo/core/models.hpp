// Small analytical models: the unicycle, a discrete LQR and a cart-pole (differential).
#pragma once

#include "locomo/core/action.hpp"

namespace locomo {

/// Unicycle x = (px, py, θ), u = (v, ω): x' = x + dt (v cos θ, v sin θ, ω),
/// cost ½ wx² ‖x‖² + ½ wu² ‖u‖² (terminal: ½ wx² ‖x‖²).
class ActionModelUnicycle : public ActionModel {
 public:
  explicit ActionModelUnicycle(double dt = 0.1, double state_weight = 10., double control_weight = 1.);
  void calc(ActionData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ActionData& data, const VecRef& x, const VecRef& u) const override;
  void calc(ActionData& data, const VecRef& x) const override;
  void calcDiff(ActionData& data, const VecRef& x) const override;
  bool nonnegative_cost() const override { return true; }
  double dt() const { return dt_; }

 private:
  double dt_, wx_, wu_;
};

/// Discrete LQR: x' = A x + B u + f, cost ½xᵀQx + ½uᵀRu + xᵀNu + qᵀx + rᵀu (terminal: x-terms only).
class ActionModelLQR : public ActionModel {
 public:
  ActionModelLQR(const MatRef& A, const MatRef& B, const MatRef& Q, const MatRef& R, const MatRef& N,
                 const VecRef& f, const VecRef& q, const VecRef& r);
  /// A random stable, controllable instance (fixed seed) with Q, R positive definite.
  static std::shared_ptr<ActionModelLQR> random(int nx, int nu, unsigned seed = 0);
  void calc(ActionData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ActionData& data, const VecRef& x, const VecRef& u) const override;
  void calc(ActionData& data, const VecRef& x) const override;
  void calcDiff(ActionData& data, const VecRef& x) const override;
  const MatrixXd& A() const { return A_; }
  const MatrixXd& B() const { return B_; }

 private:
  MatrixXd A_, B_, Q_, R_, N_;
  VectorXd f_, q_, r_;
};

/// Cart-pole: x = (p, θ, ṗ, θ̇), u = horizontal force f (θ = 0 hanging down):
///   μ = m_c + m_p sin²θ,  p̈ = (f + m_p sinθ (l θ̇² + g cosθ)) / μ,
///   θ̈ = −(f cosθ + m_p l θ̇² sinθ cosθ + (m_c + m_p) g sinθ) / (l μ).
class DifferentialActionModelCartpole : public DifferentialActionModel {
 public:
  DifferentialActionModelCartpole(std::shared_ptr<CostSum> costs, double cart_mass = 1., double pole_mass = 0.1,
                                  double pole_length = 0.5, double gravity = 9.81);
  /// Costs on the state (to `target`) and the force; terminal = state term only.
  static std::shared_ptr<DifferentialActionModelCartpole> withDefaultCosts(const VecRef& target, bool terminal);

 protected:
  void calcDynamics(DifferentialActionData& data, const VecRef& x, const VecRef& u) const override;
  void calcDynamicsDiff(DifferentialActionData& data, const VecRef& x, const VecRef& u) const override;

 private:
  double mc_, mp_, l_, g_;
};

}  // namespace locomo
