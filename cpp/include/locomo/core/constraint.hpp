// Stage-wise hard constraints: a residual r(x, u) (any Residual) that must lie in a closed convex set S,
//   equality r = 0, box lb ≤ r ≤ ub, negative orthant r ≤ 0, or second-order cone ‖r₀…r_{n−2}‖ ≤ r_{n−1}
//   (the exact friction cone ‖f_t‖ ≤ μ f_n with r = (t₁ᵀf, t₂ᵀf, μ nᵀf)).
// A node's constraints are a ConstraintStack of named terms; the stack's rows are evaluated after the
// node's calc (they may read what its dynamics left in the shared data, as costs do) into ActionData::c,
// Cx, Cu. The constrained solver needs only these rows and the Euclidean projection onto S.
#pragma once

#include <vector>

#include "locomo/core/residual.hpp"

namespace locomo {

class ConstraintSet {
 public:
  explicit ConstraintSet(int dim);
  virtual ~ConstraintSet() = default;
  int dim() const { return dim_; }
  /// out = Π_S(z), the Euclidean projection (z and out may be the same vector).
  virtual void project(const VecRef& z, VecOut out) const = 0;
  /// Row i is an equality (the constrained solver gives such rows a stiffer penalty, as OSQP does).
  virtual bool is_equality(int /*i*/) const { return false; }
  /// ‖z − Π_S(z)‖∞ (0 inside the set), without allocating.
  virtual double distance(const VecRef& z) const = 0;
  virtual std::string describe() const = 0;

 protected:
  int dim_;
};

/// lb ≤ r ≤ ub row by row (±inf allowed; lb = ub: an equality row).
class BoxSet : public ConstraintSet {
 public:
  BoxSet(const VecRef& lb, const VecRef& ub);
  static std::shared_ptr<BoxSet> equality(int dim);          // r = 0
  static std::shared_ptr<BoxSet> negative_orthant(int dim);  // r ≤ 0
  void project(const VecRef& z, VecOut out) const override;
  bool is_equality(int i) const override { return lb_[i] == ub_[i]; }
  double distance(const VecRef& z) const override;
  std::string describe() const override;
  const VectorXd& lb() const { return lb_; }
  const VectorXd& ub() const { return ub_; }

 private:
  VectorXd lb_, ub_;
};

/// ‖(r₀, …, r_{n−2})‖₂ ≤ r_{n−1} (n ≥ 2). Projection (Boyd & Vandenberghe, Convex Optimization, §8.1.1
/// ex.): inside → r; ‖v‖ ≤ −s → 0; else (‖v‖ + s)/2 · (v/‖v‖, 1).
class SecondOrderCone : public ConstraintSet {
 public:
  explicit SecondOrderCone(int dim);
  void project(const VecRef& z, VecOut out) const override;
  double distance(const VecRef& z) const override;
  std::string describe() const override;
};

struct ConstraintTerm {
  std::string name;
  std::shared_ptr<Residual> residual;
  std::shared_ptr<ConstraintSet> set;
  bool active;
  int row;  // first row in the stack
};

struct ConstraintStackData {
  std::vector<std::shared_ptr<ResidualData>> residuals;  // same order as ConstraintStack::terms()
  std::uint64_t stack_id = 0;  // the stack that created it
  int nc = 0;                  // its rows then
};

class ConstraintStack {
 public:
  ConstraintStack(std::shared_ptr<State> state, int nu);

  /// Adds a term; names unique, residual sizes = the set's dimension, same state and nu as the stack.
  void add(const std::string& name, std::shared_ptr<Residual> residual, std::shared_ptr<ConstraintSet> set,
           bool active = true);
  /// An inactive term keeps its rows, with value 0, zero Jacobians and no constraint (its rows are free).
  void set_active(const std::string& name, bool active);
  bool has(const std::string& name) const;
  const ConstraintTerm& get(const std::string& name) const;
  const std::vector<ConstraintTerm>& terms() const { return terms_; }
  std::vector<std::string> names() const;
  int nc() const { return nc_; }

  /// c = the stacked residuals (c: nc rows).
  void calc(ConstraintStackData& data, const VecRef& x, const VecRef& u, VecOut c) const;
  /// Cx (nc × ndx), Cu (nc × nu): the stacked Jacobians (after calc at the same x, u).
  void calcDiff(ConstraintStackData& data, const VecRef& x, const VecRef& u, MatOut Cx, MatOut Cu) const;
  std::shared_ptr<ConstraintStackData> createData(DataCollector* shared) const;
  /// data was made by this stack with its current rows.
  bool fits(const ConstraintStackData& data) const { return data.stack_id == id_.value && data.nc == nc_; }

  /// out = Π_S(z) row block by row block (inactive terms: out = z).
  void project(const VecRef& z, VecOut out) const;
  /// Row i belongs to an active equality.
  bool is_equality_row(int i) const { return equality_rows_[std::size_t(i)]; }
  /// ‖c − Π_S(c)‖∞ and the term where it is largest (index into terms(), −1 if none is violated).
  double violation(const VecRef& c, int* worst_term = nullptr) const;

  const std::shared_ptr<State>& state() const { return state_; }
  int nu() const { return nu_; }
  std::uint64_t id() const { return id_.value; }
  /// The use counts of this stack and of its residuals (held by a solve: ShootingProblem::Lock).
  void collect_uses(std::vector<const UseCount*>& out) const;

 private:
  std::size_t index(const std::string& name) const;
  void update_rows();
  ObjectId id_;
  std::shared_ptr<State> state_;
  int nu_, nc_ = 0;
  std::vector<ConstraintTerm> terms_;
  std::vector<bool> equality_rows_;
  UseCount uses_;
};

}  // namespace locomo
