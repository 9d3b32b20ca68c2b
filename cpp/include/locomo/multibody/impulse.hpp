// Impact (impulse) dynamics: an instantaneous velocity jump when contacts are made, q unchanged:
//   [M  Jcᵀ] [ v⁺]   [  M v⁻  ]
//   [Jc  0 ] [−Λ ] = [−e Jc v⁻],   e = restitution ∈ [0, 1],
// solved through the Schur complement (Jc M⁻¹ Jcᵀ + ρ I) Λ = −(1 + e) Jc v⁻, v⁺ = v⁻ + M⁻¹ Jcᵀ Λ.
// Derivatives: the same KKT system with right-hand side
//   −[∂(M(q) Δv − Jc(q)ᵀ Λ)/∂q;  ∂(Jc(q) (v⁺ + e v⁻))/∂q]  for q and  [M; −e Jc]  for v⁻,
// where the first term is computeRNEADerivatives(q, 0, Δv, Λ) on a gravity-free copy of the model
// (Crocoddyl's ActionModelImpulseFwdDynamics uses the same zero-velocity trick).
// The node is an ActionModel with nu = 0: xnext = (q, v⁺). Its costs are evaluated at the node state
// x = (q, v⁻) (as in Crocoddyl); the Pinocchio data left for them describe x (velocity v⁻, zero
// acceleration), and the `contacts` of DataCollectorMultibody hold the impulses Λ.
#pragma once

#include "locomo/core/action.hpp"
#include "locomo/multibody/dynamics.hpp"

namespace locomo {

/// An impulse constraint on a frame: its linear velocity (3D) or spatial velocity (6D), in the LOCAL
/// frame or with world axes (LOCAL_WORLD_ALIGNED, then the impulse Λ too).
class ImpulseModel : public FrameConstraintModel {
 public:
  /// Jc (dimension × nv) after the joint Jacobians are computed.
  void calc(FrameConstraintData& d, pinocchio::Data& pin, MatOut Jc) const;
  /// ∂(Jc(q) w)/∂q (dimension × nv), with the kinematic derivatives computed at velocity w.
  void calcDiff(FrameConstraintData& d, pinocchio::Data& pin, MatOut dvel_dq) const;

 protected:
  ImpulseModel(std::shared_ptr<StateMultibody> state, const std::string& frame, int dimension,
               pinocchio::ReferenceFrame reference_frame);
};

class ImpulseModel3D : public ImpulseModel {
 public:
  ImpulseModel3D(std::shared_ptr<StateMultibody> state, const std::string& frame,
                 pinocchio::ReferenceFrame reference_frame = pinocchio::LOCAL)
      : ImpulseModel(std::move(state), frame, 3, reference_frame) {}
};

class ImpulseModel6D : public ImpulseModel {
 public:
  ImpulseModel6D(std::shared_ptr<StateMultibody> state, const std::string& frame,
                 pinocchio::ReferenceFrame reference_frame = pinocchio::LOCAL)
      : ImpulseModel(std::move(state), frame, 6, reference_frame) {}
};

class ImpulseSet : public NamedConstraintSet<ImpulseModel> {
 public:
  explicit ImpulseSet(std::shared_ptr<StateMultibody> state)
      : NamedConstraintSet<ImpulseModel>(std::move(state), -1, "impulse") {}
};

class ActionModelImpulseFwdDynamics;

struct ActionDataImpulseFwdDynamics : public ActionData {
  explicit ActionDataImpulseFwdDynamics(const ActionModelImpulseFwdDynamics& model);
  // Pinocchio work in the node's workspace (data.hpp), as for contact dynamics
  Eigen::Vector3d com, vcom, acom;  // CoM position, velocity, acceleration at the last calc
  ConstraintKKTData kkt;
  VectorXd zero_nv, dv, w;  // Δv = v⁺ − v⁻, w = v⁺ + e v⁻
  VectorXd tau;             // empty (nu = 0)
  MatrixXd dtau_du;         // nv × 0
  std::vector<FrameConstraintData> constraint_datas;
  std::vector<ContactForceData> contacts;  // impulses Λ (N·s, local frame) and their derivatives
  DataCollectorMultibody multibody;
  std::shared_ptr<CostSumData> costs;      // null without costs
};

class ActionModelImpulseFwdDynamics : public ActionModel {
 public:
  ActionModelImpulseFwdDynamics(std::shared_ptr<StateMultibody> state, std::shared_ptr<ImpulseSet> impulses,
                                std::shared_ptr<CostSum> costs = nullptr, double restitution = 0.,
                                double damping = 0.);
  void calc(ActionData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ActionData& data, const VecRef& x, const VecRef& u) const override;
  void calc(ActionData& data, const VecRef& x) const override;
  void calcDiff(ActionData& data, const VecRef& x) const override;
  std::shared_ptr<ActionData> createData() const override;
  bool nonnegative_cost() const override { return !costs_ || costs_->nonnegative(); }
  /// Nothing to solve (nu = 0).
  void quasiStatic(ActionData& data, VecOut u, const VecRef& x, int max_iter = 10,
                   double tolerance = 1e-9) const override;

  const std::shared_ptr<StateMultibody>& multibody_state() const { return mstate_; }
  const std::shared_ptr<ImpulseSet>& impulses() const { return impulses_; }
  const std::shared_ptr<CostSum>& costs() const { return costs_; }
  double restitution() const { return restitution_; }
  double damping() const { return damping_; }
  void collect_uses(std::vector<const UseCount*>& out) const override {
    ActionModel::collect_uses(out);
    out.push_back(&impulses_->uses());
    if (costs_) costs_->collect_uses(out);
  }

 protected:
  DataCollector* constraint_shared(ActionData& data) const override;

 private:
  void calcImpulse(ActionDataImpulseFwdDynamics& d, const VecRef& x) const;
  void calcImpulseDiff(ActionDataImpulseFwdDynamics& d, const VecRef& x) const;

  std::shared_ptr<StateMultibody> mstate_;
  std::shared_ptr<ImpulseSet> impulses_;
  std::shared_ptr<CostSum> costs_;
  double restitution_, damping_;
  pinocchio::Model model_no_gravity_;
  VectorXd u_none_;
};

}  // namespace locomo
