// Residuals of the centroidal model (thesis ch. 2): the CoM seen from a contact frame (the input of
// the learned kinematic-feasibility density) and linear maps of one contact's force (friction cones).
#pragma once

#include "locomo/centroidal/contacts.hpp"
#include "locomo/core/residual.hpp"

namespace locomo {

/// A residual tied to one contact of a CentroidalContactSet (the model checks it is its own set).
class ResidualCentroidal : public Residual {
 public:
  ResidualCentroidal(std::shared_ptr<State> state, std::shared_ptr<CentroidalContactSet> contacts,
                     const std::string& frame, int nr, bool q_dependent, bool u_dependent);
  const std::shared_ptr<CentroidalContactSet>& contacts() const { return contacts_; }
  const std::string& frame() const { return contact().frame; }
  const CentroidalContact& contact() const { return contacts_->contacts()[index_]; }

 protected:
  std::shared_ptr<CentroidalContactSet> contacts_;
  std::size_t index_;
};

/// r = R_kᵀ (c − p_k): the CoM in contact k's frame (3 rows), Rx = [R_kᵀ 0 0] (constant).
class ResidualCoMInContactFrame : public ResidualCentroidal {
 public:
  ResidualCoMInContactFrame(std::shared_ptr<State> state, std::shared_ptr<CentroidalContactSet> contacts,
                            const std::string& frame);
  void calc(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ResidualData& data, const VecRef& x, const VecRef& u) const override;

 protected:
  std::shared_ptr<ResidualData> makeData(DataCollector* shared) const override;
};

/// r = A w_k, w_k the first A.cols() (3, or 6 for a surface contact) entries of contact k's controls.
/// With A = diag(1, 1, μ) R_kᵀ (friction_cone): r = (t₁ᵀ f, t₂ᵀ f, μ nᵀ f), and the second-order cone
/// ‖(r₀, r₁)‖ ≤ r₂ is exactly Coulomb's |f_t| ≤ μ f_n. With the rows of FrictionCone / WrenchCone (their
/// rotation = R_k): the linearized cone, A w ∈ [lb, ub], to penalize with ActivationQuadraticBarrier.
class ResidualContactForceLinear : public ResidualCentroidal {
 public:
  ResidualContactForceLinear(std::shared_ptr<State> state, std::shared_ptr<CentroidalContactSet> contacts,
                             const std::string& frame, const MatRef& A);
  /// The exact cone's residual (t₁ᵀ f, t₂ᵀ f, μ nᵀ f) in contact k's frame.
  static std::shared_ptr<ResidualContactForceLinear> friction_cone(
      std::shared_ptr<State> state, std::shared_ptr<CentroidalContactSet> contacts, const std::string& frame,
      double mu);
  const MatrixXd& A() const { return A_; }
  void calc(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ResidualData& data, const VecRef& x, const VecRef& u) const override;

 protected:
  std::shared_ptr<ResidualData> makeData(DataCollector* shared) const override;

 private:
  MatrixXd A_;
  int offset_;
};

}  // namespace locomo
