// Residuals r(x, u) with Jacobians Rx, Ru. A cost is a residual seen through an activation.
#pragma once

#include "locomo/core/state.hpp"

namespace locomo {

/// Data computed once per node and read by every residual of it (e.g. Pinocchio's Data).
/// Dynamics models derive from it; the core's models share nothing.
struct DataCollector {
  virtual ~DataCollector() = default;
};

/// Where a cost term adds its Gauss–Newton terms (the cost sum's derivatives) and its scratch space.
struct GaussNewtonTerms {
  VecOut Lx, Lu;
  MatOut Lxx, Lxu, Luu;
  MatOut scratch_x;  // nr × ndx
};

struct ResidualData {
  ResidualData(int nr, int ndx, int nu, DataCollector* shared)
      : r(VectorXd::Zero(nr)), Rx(MatrixXd::Zero(nr, ndx)), Ru(MatrixXd::Zero(nr, nu)), shared(shared) {}
  virtual ~ResidualData() = default;
  VectorXd r;
  MatrixXd Rx, Ru;
  DataCollector* shared;  // not owned
  std::uint64_t residual_id = 0;  // the residual that created it (Residual::owns)
};

class Residual {
 public:
  /// A residual of dimension nr on `state` with nu controls; it declares which of q, v, u it depends on.
  Residual(std::shared_ptr<State> state, int nr, int nu, bool q_dependent, bool v_dependent, bool u_dependent);
  virtual ~Residual() = default;

  virtual void calc(ResidualData& data, const VecRef& x, const VecRef& u) const = 0;
  virtual void calcDiff(ResidualData& data, const VecRef& x, const VecRef& u) const = 0;
  /// Terminal node: no control; evaluated at u = 0.
  void calc(ResidualData& data, const VecRef& x) const { calc(data, x, u_zero_); }
  void calcDiff(ResidualData& data, const VecRef& x) const { calcDiff(data, x, u_zero_); }
  /// The residual's data (marked as this residual's: owns).
  std::shared_ptr<ResidualData> createData(DataCollector* shared) const {
    auto d = makeData(shared);
    d->residual_id = id_.value;
    return d;
  }
  bool owns(const ResidualData& data) const { return data.residual_id == id_.value; }
  /// Held by the solves that use this residual (set_reference throws meanwhile).
  const UseCount& uses() const { return uses_; }
  /// True when the residual adds its own Gauss–Newton terms under a diagonal activation Hessian
  /// (addDiagonalGaussNewton) through the structure of its Jacobians; the cost sum otherwise stacks the
  /// rows of the dense Jacobians (CostSum::calcDiff).
  virtual bool has_structured_gauss_newton() const { return false; }
  /// Lx += w Rxᵀ Ar, Lxx += w Rxᵀ Arr Rx and the same in (x, u) and u, for a diagonal Arr (scratch:
  /// nr × ndx). Only called when has_structured_gauss_newton().
  virtual void addDiagonalGaussNewton(const ResidualData&, double /*w*/, const VecRef& /*Ar*/, const MatrixXd& /*Arr*/,
                                      GaussNewtonTerms /*out*/) const {}

  const std::shared_ptr<State>& state() const { return state_; }
  int nr() const { return nr_; }
  int nu() const { return nu_; }
  bool q_dependent() const { return q_dependent_; }
  bool v_dependent() const { return v_dependent_; }
  bool u_dependent() const { return u_dependent_; }

 protected:
  virtual std::shared_ptr<ResidualData> makeData(DataCollector* shared) const;
  ObjectId id_;
  UseCount uses_;

  std::shared_ptr<State> state_;
  int nr_, nu_;
  bool q_dependent_, v_dependent_, u_dependent_;
  VectorXd u_zero_;
};

/// r = x ⊖ x_ref (through the state's diff), Rx = Jdiff w.r.t. x.
class ResidualState : public Residual {
 public:
  ResidualState(std::shared_ptr<State> state, const VecRef& reference, int nu);
  const VectorXd& reference() const { return reference_; }
  void set_reference(const VecRef& reference);
  void calc(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  std::shared_ptr<ResidualData> makeData(DataCollector* shared) const override;
  /// Rx = blockdiag(D, I) (State::dense_jacobian_block): only D enters the products.
  bool has_structured_gauss_newton() const override { return true; }
  void addDiagonalGaussNewton(const ResidualData& data, double w, const VecRef& Ar, const MatrixXd& Arr,
                              GaussNewtonTerms out) const override;

 private:
  VectorXd reference_;
};

/// r = u − u_ref.
class ResidualControl : public Residual {
 public:
  ResidualControl(std::shared_ptr<State> state, const VecRef& reference);
  const VectorXd& reference() const { return reference_; }
  void set_reference(const VecRef& reference);
  void calc(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  void calcDiff(ResidualData& data, const VecRef& x, const VecRef& u) const override;
  std::shared_ptr<ResidualData> makeData(DataCollector* shared) const override;
  /// Ru = I: Lu += w Ar, Luu += w Arr.
  bool has_structured_gauss_newton() const override { return true; }
  void addDiagonalGaussNewton(const ResidualData& data, double w, const VecRef& Ar, const MatrixXd& Arr,
                              GaussNewtonTerms out) const override;

 private:
  VectorXd reference_;
};

}  // namespace locomo
