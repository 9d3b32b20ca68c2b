// Centroidal dynamics as a discrete action model (thesis ch. 2; Orin, Goswami & Lee 2013):
//   x = (c, ċ, L) ∈ R⁹: CoM, its velocity, angular momentum about the CoM;
//   u = the stacked world-frame forces (and, for surface contacts, torques) of the phase's contacts;
//   m c̈ = Σ_k f_k + m g,   L̇ = Σ_k (p_k − c) × f_k + τ_k,
// integrated by symplectic Euler: ċ' = ċ + dt c̈, c' = c + dt ċ', L' = L + dt L̇.
// Running cost dt · ℓ(x, u) (a CostSum, as IntegratedActionModelEuler weighs its costs), terminal ℓ_N(x).
#pragma once

#include "locomo/centroidal/contacts.hpp"
#include "locomo/core/action.hpp"

namespace locomo {

struct ActionDataCentroidal : public ActionData {
  explicit ActionDataCentroidal(const ActionModel& model);
  std::shared_ptr<CostSumData> costs;  // null without costs
};

class ActionModelCentroidal : public ActionModel {
 public:
  /// state: a StateVector(9, 6); costs may be null; their residuals built on contacts must use this
  /// same contact set. gravity: the acceleration g (default (0, 0, −9.81)).
  ActionModelCentroidal(std::shared_ptr<State> state, std::shared_ptr<CentroidalContactSet> contacts,
                        double mass, double dt, std::shared_ptr<CostSum> costs,
                        const Eigen::Vector3d& gravity = Eigen::Vector3d(0., 0., -9.81));
  void calc(ActionData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ActionData& data, const VecRef& x, const VecRef& u) const override;
  void calc(ActionData& data, const VecRef& x) const override;
  void calcDiff(ActionData& data, const VecRef& x) const override;
  std::shared_ptr<ActionData> createData() const override;
  void collect_uses(std::vector<const UseCount*>& out) const override;
  bool nonnegative_cost() const override { return !costs_ || costs_->nonnegative(); }

  const std::shared_ptr<CentroidalContactSet>& contacts() const { return contacts_; }
  const std::shared_ptr<CostSum>& costs() const { return costs_; }
  double mass() const { return mass_; }
  double dt() const { return dt_; }
  const Eigen::Vector3d& gravity() const { return gravity_; }

 private:
  std::shared_ptr<CentroidalContactSet> contacts_;
  double mass_, dt_;
  std::shared_ptr<CostSum> costs_;
  Eigen::Vector3d gravity_;
  VectorXd u_zero_;
};

}  // namespace locomo
