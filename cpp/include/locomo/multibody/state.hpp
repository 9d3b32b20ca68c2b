// Multibody state x = (q, v): q on the configuration manifold (SE(3) × joints for a floating base),
// v ∈ R^nv. ⊕/⊖ and their Jacobians come from Pinocchio's integrate/difference/dIntegrate/dDifference.
#pragma once

#include "locomo/core/state.hpp"
#include "locomo/multibody/robot.hpp"

namespace locomo {

class StateMultibody : public State {
 public:
  explicit StateMultibody(std::shared_ptr<Robot> robot);
  const std::shared_ptr<Robot>& robot() const { return robot_; }
  const pinocchio::Model& model() const { return robot_->model(); }

  VectorXd zero() const override;  // (neutral configuration, 0)
  VectorXd rand() const override;  // random q within limits (base within ±1 m), v ~ U(−1, 1)
  VectorXd rand(std::uint64_t seed) const override;  // the same distribution, seeded (q normalized)
  bool compatible_with(const State& other) const override;  // the same robot model
  /// A WorkspaceMultibody: one Pinocchio Data of the robot (data.hpp).
  std::unique_ptr<Workspace> createWorkspace() const override;
  std::string describe() const override;
  void check_state(std::string_view name, const VecRef& x) const override;
  void integrate(const VecRef& x, const VecRef& dx, VecOut xout) const override;
  void diff(const VecRef& x0, const VecRef& x1, VecOut dxout) const override;
  void Jintegrate(const VecRef& x, const VecRef& dx, MatOut J, Argument wrt) const override;
  void Jdiff(const VecRef& x0, const VecRef& x1, MatOut J, Argument wrt) const override;
  bool split_tangent() const override { return true; }  // v ∈ R^nv, independent of q
  void JintegrateQ(const VecRef& x, const VecRef& dx, MatOut Jq, Argument wrt) const override;
  void JdiffQ(const VecRef& x0, const VecRef& x1, MatOut Jq, Argument wrt) const override;
  /// The joints up to the last one whose difference / integration Jacobians are not the identity (the
  /// free-flyer's SE(3) block; 1-dof joints, bounded or not, have unit Jacobians).
  int dense_jacobian_block() const override { return dense_jacobian_block_; }
  /// The free flyers' se(3) brackets, [(v₁, ω₁), (v₂, ω₂)] = (ω₁ × v₂ − ω₂ × v₁, ω₁ × ω₂) (Pinocchio's
  /// Motion::cross; its ⊕ is q · exp(v)). Other non-commutative joints (spherical, planar) are not
  /// corrected: RK4 stays of order 2 on them.
  bool commutative() const override { return free_flyers_.empty(); }
  void add_bracket(const VecRef& a, const VecRef& b, double alpha, VecOut out) const override;
  void add_ad(const VecRef& a, const MatRef& M, double alpha, MatOut out) const override;

 private:
  std::vector<int> free_flyers_;  // idx_v of every free-flyer joint
  std::shared_ptr<Robot> robot_;
  int dense_jacobian_block_ = 0;
  // The common legged-robot layout, whose ⊕, ⊖ and Jacobians skip Pinocchio's per-joint dispatch: a
  // free-flyer root and 1-dof joints (unit Jacobian blocks), all of them on R (plain sums, differences).
  bool free_flyer_then_1dof_ = false, free_flyer_then_vector_ = false;
};

/// Actuation τ = S u, S constant (nv × nu): a floating base leaves the 6 root coordinates unactuated,
/// a fully actuated robot has S = I.
class Actuation {
 public:
  Actuation(std::shared_ptr<StateMultibody> state, const MatRef& selection);
  static std::shared_ptr<Actuation> floatingBase(std::shared_ptr<StateMultibody> state);
  static std::shared_ptr<Actuation> full(std::shared_ptr<StateMultibody> state);
  int nu() const { return int(S_.cols()); }
  const MatrixXd& selection() const { return S_; }
  const std::shared_ptr<StateMultibody>& state() const { return state_; }
  void calc(VecOut tau, const VecRef& u) const { tau.noalias() = S_ * u; }
  /// S = [0; I]: u drives the last nu velocity coordinates (floating base, full actuation).
  bool selects_last_joints() const { return selects_last_joints_; }

 private:
  std::shared_ptr<StateMultibody> state_;
  MatrixXd S_;
  bool selects_last_joints_ = false;
};

}  // namespace locomo
