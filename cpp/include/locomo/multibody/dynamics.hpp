// Whole-body forward dynamics as DifferentialActionModels (a = f(q, v, u), τ = S u):
//   free:    a = ABA(q, v, τ); derivatives from computeABADerivatives (Carpentier & Mansard 2018).
//   contact: the KKT system of thesis eq. 3.15
//              [M  Jcᵀ] [ a ]   [τ − b]
//              [Jc  0 ] [−λ ] = [ −a0 ],   a0 = J̇c v + Baumgarte terms,
//            solved through the Schur complement (Jc M⁻¹ Jcᵀ + ρ I) λ = −(a0 + Jc M⁻¹ (τ − b)); ρ ≥ 0 is a
//            damping for rank-deficient Jc (it solves Jc a + a0 + ρ λ = 0). Derivatives (eq. 3.16): the
//            same system with right-hand side −[∂RNEA(q, v, a, λ)/∂x − S ∂u; ∂(Jc a + a0)/∂x], from
//            computeRNEADerivatives and the frame acceleration derivatives.
// Both compute in the workspace bound to their data (data.hpp, WorkspaceMultibody) and fill
// DataCollectorMultibody for the residuals of their costs.
#pragma once

#include "locomo/core/action.hpp"
#include "locomo/multibody/contacts.hpp"
#include "locomo/multibody/data.hpp"

namespace locomo {

class DifferentialActionModelFreeFwdDynamics;

struct DifferentialActionDataFreeFwdDynamics : public DifferentialActionData {
  explicit DifferentialActionDataFreeFwdDynamics(const DifferentialActionModelFreeFwdDynamics& model);
  // The Pinocchio work happens in the node's workspace (data.hpp); the node keeps what outlives a call
  Eigen::Vector3d com, vcom, acom;  // CoM position, velocity, acceleration at the last calc
  MatrixXd Minv;                    // M⁻¹ at the last calcDiff
  VectorXd tau;
  MatrixXd dtau_du;
  DataCollectorMultibody multibody;
};

class DifferentialActionModelFreeFwdDynamics : public DifferentialActionModel {
 public:
  DifferentialActionModelFreeFwdDynamics(std::shared_ptr<StateMultibody> state, std::shared_ptr<Actuation> actuation,
                                         std::shared_ptr<CostSum> costs = nullptr);
  std::shared_ptr<DifferentialActionData> createData() const override;
  const std::shared_ptr<StateMultibody>& multibody_state() const { return mstate_; }
  const std::shared_ptr<Actuation>& actuation() const { return actuation_; }

 protected:
  void calcDynamics(DifferentialActionData& data, const VecRef& x, const VecRef& u) const override;
  void calcDynamicsDiff(DifferentialActionData& data, const VecRef& x, const VecRef& u) const override;
  DataCollector* shared(DifferentialActionData& data) const override;

 private:
  std::shared_ptr<StateMultibody> mstate_;
  std::shared_ptr<Actuation> actuation_;
};

/// KKT buffers shared by contact and impulse dynamics, sized for every constraint of the set; the
/// active ones occupy the first nc rows.
struct ConstraintKKTData {
  ConstraintKKTData(int nv, int nc_total, int ncols);
  int nc = 0;                  // active rows at the last calc
  bool solved = false;         // false when the Schur complement was not positive definite
  MatrixXd Jc;                 // nc_total × nv
  MatrixXd W;                  // nv × nc_total: R Jcᵀ, so Jc M⁻¹ Jcᵀ = Wᵀ W
  MatrixXd Minv_factor;        // nv × nv: R = D^-1/2 U⁻¹ with M = U D Uᵀ (upper triangular), M⁻¹ = Rᵀ R
  VectorXd z;                  // nv: R (τ − b), then R (τ − b + Jcᵀ λ) (scratch in factorize_kkt)
  MatrixXd schur;              // nc_total × nc_total: its lower triangle holds the Cholesky factor
  VectorXd drift, lambda;      // nc_total
  MatrixXd dconstraint_dx;     // nc_total × ndx: ∂(constraint)/∂x
  MatrixXd rhs;                // nv × ncols: M⁻¹ times the derivative right-hand sides (last nc_total: M⁻¹Jcᵀ)
  MatrixXd Minv;               // nv × nv: M⁻¹, for the many right-hand sides of the derivatives
  MatrixXd Sinv;               // S⁻¹ = (Jc M⁻¹ Jcᵀ + ρ I)⁻¹
  MatrixXd schur_factor_inv;   // L⁻¹ with S = L Lᵀ, so S⁻¹ = L⁻ᵀ L⁻¹
  MatrixXd SinvJc;             // S⁻¹ Jc
  MatrixXd dlambda;            // nc_total × ncols; the active rows through active_dlambda
  std::vector<pinocchio::Force> fext;  // per joint (LOCAL): the contact forces λ of calc, for calcDiff
  MatrixXd dtau_dx;            // nv × 2nv: [∂RNEA/∂q, ∂RNEA/∂v], side by side for one product with M⁻¹

  /// The first rows × cols entries of a buffer as one contiguous matrix (leading dimension `rows`):
  /// products into it are single passes, where a block of the full-size buffer is written column by
  /// column (one memset per column, for instance).
  static Eigen::Map<MatrixXd> contiguous(MatrixXd& buffer, int rows, int cols) { return {buffer.data(), rows, cols}; }
  /// ∂λ of the active constraints (nc × cols), contiguous.
  Eigen::Map<MatrixXd> active_dlambda(int cols) { return contiguous(dlambda, nc, cols); }
  Eigen::Map<const MatrixXd> active_dlambda(int cols) const { return {dlambda.data(), nc, cols}; }
};

class DifferentialActionModelContactFwdDynamics;

struct DifferentialActionDataContactFwdDynamics : public DifferentialActionData {
  explicit DifferentialActionDataContactFwdDynamics(const DifferentialActionModelContactFwdDynamics& model);
  // The Pinocchio work happens in the node's workspace (data.hpp), which the residuals read through
  // `multibody` during calc / calcDiff; the node keeps only what outlives them.
  Eigen::Vector3d com, vcom, acom;  // CoM position, velocity, acceleration at the last calc
  VectorXd tau;
  MatrixXd dtau_du;
  ConstraintKKTData kkt;
  std::vector<pinocchio::Motion> joint_dacc;          // per joint: world spatial acceleration due to a
  std::vector<FrameConstraintData> constraint_datas;  // one per contact of the set (same order)
  std::vector<ContactForceData> contacts;             // one per contact of the set (same order)
  DataCollectorMultibody multibody;
};

class DifferentialActionModelContactFwdDynamics : public DifferentialActionModel {
 public:
  DifferentialActionModelContactFwdDynamics(std::shared_ptr<StateMultibody> state,
                                            std::shared_ptr<Actuation> actuation, std::shared_ptr<ContactSet> contacts,
                                            std::shared_ptr<CostSum> costs = nullptr, double damping = 0.);
  std::shared_ptr<DifferentialActionData> createData() const override;
  const std::shared_ptr<StateMultibody>& multibody_state() const { return mstate_; }
  const std::shared_ptr<Actuation>& actuation() const { return actuation_; }
  const std::shared_ptr<ContactSet>& contacts() const { return contacts_; }
  double damping() const { return damping_; }
  void collect_uses(std::vector<const UseCount*>& out) const override {
    DifferentialActionModel::collect_uses(out);
    out.push_back(&contacts_->uses());
  }

 protected:
  void calcDynamics(DifferentialActionData& data, const VecRef& x, const VecRef& u) const override;
  void calcDynamicsDiff(DifferentialActionData& data, const VecRef& x, const VecRef& u) const override;
  /// Terminal node (no control, hence no contact forces): only the kinematics of the shared-data
  /// contract at (q, v), with zero contact forces — as Crocoddyl's terminal contact nodes.
  void calcTerminal(DifferentialActionData& data, const VecRef& x) const override;
  void calcTerminalDiff(DifferentialActionData& data, const VecRef& x) const override;
  DataCollector* shared(DifferentialActionData& data) const override;

 private:
  std::shared_ptr<StateMultibody> mstate_;
  std::shared_ptr<Actuation> actuation_;
  std::shared_ptr<ContactSet> contacts_;
  double damping_;
};

}  // namespace locomo
