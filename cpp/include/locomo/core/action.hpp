// Action models: one node of a shooting problem. A node = dynamics + costs (+ stage-wise constraints).
//   discrete:      x' = f(x, u), cost ℓ(x, u)                 (ActionModel)
//   differential:  a = f(q, v, u) (nv accelerations), ℓ(x, u) (DifferentialActionModel),
//                  turned into an ActionModel by an integrator.
// Hard constraints r(x, u) ∈ S of a node: its ConstraintStack (constraint.hpp), evaluated after the
// node's calc / calcDiff by ShootingProblem::calc / calcDiff into c, Cx, Cu; the DDP family ignores
// them, SolverCSQP reads them.
#pragma once

#include "locomo/core/constraint.hpp"
#include "locomo/core/cost.hpp"

namespace locomo {

class ActionModel;

struct ActionData {
  explicit ActionData(const ActionModel& model);
  virtual ~ActionData() = default;
  std::uint64_t model_id;  // ActionModel::id() of the model that created it (see owned_by)
  VectorXd xnext;
  double cost = 0.;
  MatrixXd Fx, Fu;
  VectorXd Lx, Lu;
  MatrixXd Lxx, Lxu, Luu;
  VectorXd c;         // constraint rows (ActionModel::calcConstraints), nc
  MatrixXd Cx, Cu;    // their Jacobians, nc × ndx and nc × nu
  std::shared_ptr<ConstraintStackData> constraints;  // null without constraints
  WorkspaceSlot workspace;  // where calc / calcDiff compute (workspace.hpp): bound by the caller, or own
};

class ActionModel {
 public:
  ActionModel(std::shared_ptr<State> state, int nu);
  virtual ~ActionModel() = default;

  /// Running node: xnext = f(x, u), cost = ℓ(x, u).
  virtual void calc(ActionData& data, const VecRef& x, const VecRef& u) const = 0;
  virtual void calcDiff(ActionData& data, const VecRef& x, const VecRef& u) const = 0;
  /// Terminal node: cost = ℓ_N(x), xnext = x (no control).
  virtual void calc(ActionData& data, const VecRef& x) const = 0;
  virtual void calcDiff(ActionData& data, const VecRef& x) const = 0;
  virtual std::shared_ptr<ActionData> createData() const { return std::make_shared<ActionData>(*this); }
  /// > 0 for a symplectic-Euler node (IntegratedActionModelEuler: its data is an
  /// IntegratedActionDataEuler): the time step, with which the DDP family exploits the structure of its
  /// Fx, Fu. 0 for every other model.
  virtual double symplectic_euler_dt() const { return 0.; }
  /// Unique per model object in this process (copies get their own): ties data to the model that made it.
  std::uint64_t id() const { return id_.value; }
  /// data was created by this model (createData), so calc may cast it to its own data type.
  bool owns(const ActionData& data) const { return data.model_id == id_.value; }
  /// ℓ(x, u) ≥ 0 and ℓ_N(x) ≥ 0 everywhere (a model must opt in). With every node nonnegative, the
  /// line search drops a trial as soon as its cost so far rules it out.
  virtual bool nonnegative_cost() const { return false; }

  /// Controls that keep x still (xnext = x); default: Gauss–Newton on ‖f(x, u) ⊖ x‖² from u = 0.
  virtual void quasiStatic(ActionData& data, VecOut u, const VecRef& x, int max_iter = 10,
                           double tolerance = 1e-9) const;

  const std::shared_ptr<State>& state() const { return state_; }
  int nu() const { return nu_; }

  /// The node's hard constraints (null: none). Their residuals read the same shared data as the costs.
  void set_constraints(std::shared_ptr<ConstraintStack> constraints);
  const std::shared_ptr<ConstraintStack>& constraints() const { return constraints_; }
  int nc() const { return constraints_ ? constraints_->nc() : 0; }
  /// data.c at (x, u), right after calc(data, x, u) with the same workspace bound (the residuals may
  /// read what calc left there); data.Cx, data.Cu the same after calcDiff. Terminal: u = 0.
  void calcConstraints(ActionData& data, const VecRef& x, const VecRef& u) const;
  void calcConstraintsDiff(ActionData& data, const VecRef& x, const VecRef& u) const;
  void calcConstraints(ActionData& data, const VecRef& x) const;
  void calcConstraintsDiff(ActionData& data, const VecRef& x) const;
  /// Sizes data's constraint rows to the current stack (a no-op when they fit; ShootingProblem does it for
  /// its nodes, so a solve allocates nothing).
  void fitConstraintData(ActionData& data) const;

  /// What a solve holds while it runs (this model, its costs, constraints, residuals, contact sets):
  /// their mutators throw meanwhile.
  virtual void collect_uses(std::vector<const UseCount*>& out) const;

  /// Control bounds lb ≤ u ≤ ub (default ±inf).
  void set_control_bounds(const VecRef& lb, const VecRef& ub);
  const VectorXd& u_lb() const { return u_lb_; }
  const VectorXd& u_ub() const { return u_ub_; }
  bool has_control_bounds() const { return has_control_bounds_; }

 protected:
  /// The data the constraints' residuals read (the dynamics' shared data; null for the core models).
  virtual DataCollector* constraint_shared(ActionData&) const { return nullptr; }
  /// Puts back in the node's workspace what the constraints read at (x, u), when calc / calcDiff left
  /// another point there (RK4: its last stage); diff: after calcDiff.
  virtual void restoreConstraintWorkspace(ActionData&, const VecRef& /*x*/, const VecRef& /*u*/, bool /*diff*/) const {}
  ObjectId id_;
  UseCount uses_;
  std::shared_ptr<State> state_;
  int nu_;
  VectorXd u_lb_, u_ub_, u_zero_;
  bool has_control_bounds_ = false;
  std::shared_ptr<ConstraintStack> constraints_;
};

class DifferentialActionModel;

struct DifferentialActionData {
  explicit DifferentialActionData(const DifferentialActionModel& model);
  virtual ~DifferentialActionData() = default;
  std::uint64_t model_id;  // DifferentialActionModel::id() of the model that created it
  VectorXd xout;      // accelerations (nv)
  MatrixXd Fx, Fu;    // ∂a/∂x (nv × ndx), ∂a/∂u (nv × nu)
  double cost = 0.;
  VectorXd Lx, Lu;
  MatrixXd Lxx, Lxu, Luu;
  std::shared_ptr<CostSumData> costs;  // null without costs
  WorkspaceSlot workspace;  // bound by the integrator to its node's workspace (workspace.hpp)
};

/// Continuous-time second-order dynamics a = f(q, v, u) plus a running cost ℓ(x, u) from a CostSum.
/// Subclasses implement the dynamics; the base evaluates the costs after them (they may read the
/// shared data the dynamics filled, see createData).
class DifferentialActionModel {
 public:
  DifferentialActionModel(std::shared_ptr<State> state, int nu, std::shared_ptr<CostSum> costs);
  virtual ~DifferentialActionModel() = default;

  void calc(DifferentialActionData& data, const VecRef& x, const VecRef& u) const;
  void calcDiff(DifferentialActionData& data, const VecRef& x, const VecRef& u) const;
  /// Terminal: only the costs at u = 0, after calcTerminal (what the residuals read).
  void calc(DifferentialActionData& data, const VecRef& x) const;
  void calcDiff(DifferentialActionData& data, const VecRef& x) const;
  virtual std::shared_ptr<DifferentialActionData> createData() const;

  const std::shared_ptr<State>& state() const { return state_; }
  const std::shared_ptr<CostSum>& costs() const { return costs_; }
  std::uint64_t id() const { return id_.value; }
  bool owns(const DifferentialActionData& data) const { return data.model_id == id_.value; }
  virtual void collect_uses(std::vector<const UseCount*>& out) const;
  /// The data the residuals of this model read (what its dynamics fill), for the node's constraints.
  DataCollector* shared_data(DifferentialActionData& data) const { return shared(data); }
  /// The cost is the CostSum's alone.
  bool nonnegative_cost() const { return !costs_ || costs_->nonnegative(); }
  int nu() const { return nu_; }
  void set_control_bounds(const VecRef& lb, const VecRef& ub);
  const VectorXd& u_lb() const { return u_lb_; }
  const VectorXd& u_ub() const { return u_ub_; }
  bool has_control_bounds() const { return has_control_bounds_; }

 protected:
  virtual void calcDynamics(DifferentialActionData& data, const VecRef& x, const VecRef& u) const = 0;
  virtual void calcDynamicsDiff(DifferentialActionData& data, const VecRef& x, const VecRef& u) const = 0;
  /// What a terminal node computes before its costs: by default the dynamics at u = 0. Models whose
  /// dynamics mean nothing without controls (contact forces) override it to fill only what residuals read.
  virtual void calcTerminal(DifferentialActionData& data, const VecRef& x) const { calcDynamics(data, x, u_zero_); }
  virtual void calcTerminalDiff(DifferentialActionData& data, const VecRef& x) const {
    calcDynamicsDiff(data, x, u_zero_);
  }
  /// Data the residuals of this model read (null for the core models).
  virtual DataCollector* shared(DifferentialActionData&) const { return nullptr; }
  /// Creates the cost data once `data` is fully constructed (subclasses' createData call it last).
  void attachCostData(DifferentialActionData& data) const;
  void calcCosts(DifferentialActionData& data, const VecRef& x, const VecRef& u) const;
  void calcCostsDiff(DifferentialActionData& data, const VecRef& x, const VecRef& u) const;

  ObjectId id_;
  UseCount uses_;
  std::shared_ptr<State> state_;
  int nu_;
  std::shared_ptr<CostSum> costs_;
  VectorXd u_zero_, u_lb_, u_ub_;
  bool has_control_bounds_ = false;
};

}  // namespace locomo
