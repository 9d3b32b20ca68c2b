// Integrators: turn a DifferentialActionModel (a = f(q, v, u)) into a discrete ActionModel.
//   Symplectic Euler: v' = v + a dt, q' = q ⊕ v' dt, i.e. x' = x ⊕ [v dt + a dt²; a dt], cost ℓ dt.
//   RK4: kᵢ = [vᵢ; aᵢ] at yᵢ, y₁ = x, y₂ = x ⊕ k₁ dt/2, y₃ = x ⊕ (k₂ dt/2 + dt²/8 [k₁, k₂]), y₄ = x ⊕ k₃ dt,
//        x' = x ⊕ (dt/6 (k₁ + 2k₂ + 2k₃ + k₄) + dt²/12 [k₁, k₄]), cost dt/6 (ℓ₁ + 2ℓ₂ + 2ℓ₃ + ℓ₄):
//        Munthe-Kaas' RKMK4 with its two commutators (Iserles, Munthe-Kaas, Nørsett & Zanna, Acta
//        Numerica 2000, §5; the brackets' sign for Pinocchio's q ⊕ v = q · exp(v)), of order 4 on a
//        free flyer's SE(3); on vector spaces the brackets vanish (classical RK4). Without them, RK4
//        on SE(3) is of order 2 (Crocoddyl's, tests/test_multibody_dynamics.py);
//        with `steps` > 1, that many RK4 steps of dt/steps per node, the control held (the integrator
//        steps inside a shooting interval of direct multiple shooting, Bock & Plitt 1984).
// Derivatives are the exact chain rule through the state's Jintegrate (Gauss–Newton Hessians).
// The differential data compute in the node's workspace: each call binds it to them (workspace.hpp).
#pragma once

#include <array>
#include <vector>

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
  IntegratedActionDataRK4(const IntegratedActionModel& model, int steps);
  std::array<std::shared_ptr<DifferentialActionData>, 4> stage;
  std::array<VectorXd, 4> y, k;                 // stage points and tangent velocities
  std::array<MatrixXd, 4> dy_dx, dy_du, dk_dx, dk_du;
  VectorXd dx, hk;
  MatrixXd Jx, Jdx, tmp_x, tmp_u, LxxYx, LxxYu;  // scratch
  MatrixXd dU_dx, dU_du;  // the third stage's tangent U₃ = h/2 k₂ + h²/8 [k₁, k₂]: its Jacobians
  // steps > 1: the steps' start points s₀ = x … s_{n-1}, one step's derivatives, and the chain
  // ∂sⱼ/∂x, ∂sⱼ/∂u accumulated over the steps (empty for one step)
  std::vector<VectorXd> s;
  VectorXd step_next, step_Lx, step_Lu;
  MatrixXd step_Fx, step_Fu, step_Lxx, step_Lxu, step_Luu, Sx, Su, next_Sx, next_Su, LxxSx, LxxSu;
};

class IntegratedActionModelRK4 : public IntegratedActionModel {
 public:
  /// `steps` RK4 steps of dt / steps per node (1 ≤ steps ≤ 1000).
  IntegratedActionModelRK4(std::shared_ptr<DifferentialActionModel> differential, double dt, int steps = 1);
  int steps() const { return steps_; }
  void calc(ActionData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ActionData& data, const VecRef& x, const VecRef& u) const override;
  void calc(ActionData& data, const VecRef& x) const override;
  void calcDiff(ActionData& data, const VecRef& x) const override;
  std::shared_ptr<ActionData> createData() const override;

 protected:
  DataCollector* constraint_shared(ActionData& data) const override;
  void restoreConstraintWorkspace(ActionData& data, const VecRef& x, const VecRef& u, bool diff) const override;

 private:
  int steps_;
  /// One RK4 step of h from x: d.xnext, d.cost (calc) and d.Fx … d.Luu (calcDiff, after calc at x).
  void stepCalc(IntegratedActionDataRK4& d, const VecRef& x, const VecRef& u, double h, VectorXd& xnext,
                double& cost) const;
  void stepCalcDiff(IntegratedActionDataRK4& d, const VecRef& x, const VecRef& u, double h, MatrixXd& Fx,
                    MatrixXd& Fu, VectorXd& Lx, VectorXd& Lu, MatrixXd& Lxx, MatrixXd& Lxu, MatrixXd& Luu) const;
};

}  // namespace locomo
