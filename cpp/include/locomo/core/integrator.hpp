// Integrators: turn a DifferentialActionModel (a = f(q, v, u)) into a discrete ActionModel.
//   Symplectic Euler: v' = v + a dt, q' = q ⊕ v' dt, i.e. x' = x ⊕ [v dt + a dt²; a dt], cost ℓ dt.
//   RK4: kᵢ = [vᵢ; aᵢ] at yᵢ, y₁ = x, y₂ = x ⊕ k₁ dt/2, y₃ = x ⊕ k₂ dt/2, y₄ = x ⊕ k₃ dt,
//        x' = x ⊕ dt/6 (k₁ + 2k₂ + 2k₃ + k₄), cost dt/6 (ℓ₁ + 2ℓ₂ + 2ℓ₃ + ℓ₄).
// Derivatives are the exact chain rule through the state's Jintegrate (Gauss–Newton Hessians).
// The differential data compute in the node's workspace: each call binds it to them (workspace.hpp).
#pragma once

#include <array>

#include "locomo/core/action.hpp"

namespace locomo {

class IntegratedActionModel : public ActionModel {
 public:
  IntegratedActionModel(std::shared_ptr<DifferentialActionModel> differential, double dt);
  const std::shared_ptr<DifferentialActionModel>& differential() const { return differential_; }
  double dt() const { return dt_; }
  void collect_uses(std::vector<const UseCount*>& out) const override;
  /// Positive weights (dt, RK4's) of the differential model's costs.
  bool nonnegative_cost() const override { return differential_->nonnegative_cost(); }

 protected:
  std::shared_ptr<DifferentialActionModel> differential_;
  double dt_;
};

struct IntegratedActionDataEuler : public ActionData {
  explicit IntegratedActionDataEuler(const IntegratedActionModel& model);
  std::shared_ptr<DifferentialActionData> differential;
  VectorXd dx;
  MatrixXd Jx, Jdx, dx_dx, dx_du;  // Jintegrate w.r.t. x and dx; ∂dx/∂x, ∂dx/∂u (empty for split tangents)
  MatrixXd Jx_q, Jdx_q;            // split (q, v) tangents: only the q blocks of Jx, Jdx (the rest is [0, I])
};

class IntegratedActionModelEuler : public IntegratedActionModel {
 public:
  IntegratedActionModelEuler(std::shared_ptr<DifferentialActionModel> differential, double dt);
  double symplectic_euler_dt() const override { return dt_; }
  void calc(ActionData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ActionData& data, const VecRef& x, const VecRef& u) const override;
  void calc(ActionData& data, const VecRef& x) const override;
  void calcDiff(ActionData& data, const VecRef& x) const override;
  std::shared_ptr<ActionData> createData() const override;

 protected:
  DataCollector* constraint_shared(ActionData& data) const override;
};

struct IntegratedActionDataRK4 : public ActionData {
  explicit IntegratedActionDataRK4(const IntegratedActionModel& model);
  std::array<std::shared_ptr<DifferentialActionData>, 4> stage;
  std::array<VectorXd, 4> y, k;                 // stage points and tangent velocities
  std::array<MatrixXd, 4> dy_dx, dy_du, dk_dx, dk_du;
  VectorXd dx, hk;
  MatrixXd Jx, Jdx, tmp_x, tmp_u, LxxYx, LxxYu;  // scratch
};

class IntegratedActionModelRK4 : public IntegratedActionModel {
 public:
  IntegratedActionModelRK4(std::shared_ptr<DifferentialActionModel> differential, double dt);
  void calc(ActionData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ActionData& data, const VecRef& x, const VecRef& u) const override;
  void calc(ActionData& data, const VecRef& x) const override;
  void calcDiff(ActionData& data, const VecRef& x) const override;
  std::shared_ptr<ActionData> createData() const override;

 protected:
  DataCollector* constraint_shared(ActionData& data) const override;
  void restoreConstraintWorkspace(ActionData& data, const VecRef& x, const VecRef& u, bool diff) const override;
};

}  // namespace locomo
