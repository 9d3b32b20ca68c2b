// ActionModel and DifferentialActionModel: constraints, control bounds, costs, quasi-static controls.
#include <Eigen/Cholesky>
#include <limits>

#include "bounds.hpp"
#include "locomo/core/action.hpp"

namespace locomo {

// ---------------------------------------------------------------- ActionModel
ActionData::ActionData(const ActionModel& m)
    : model_id(m.id()), xnext(m.state()->zero()), Fx(MatrixXd::Zero(m.state()->ndx(), m.state()->ndx())),
      Fu(MatrixXd::Zero(m.state()->ndx(), m.nu())), Lx(VectorXd::Zero(m.state()->ndx())), Lu(VectorXd::Zero(m.nu())),
      Lxx(MatrixXd::Zero(m.state()->ndx(), m.state()->ndx())), Lxu(MatrixXd::Zero(m.state()->ndx(), m.nu())),
      Luu(MatrixXd::Zero(m.nu(), m.nu())) {}

ActionModel::ActionModel(std::shared_ptr<State> state, int nu) : state_(std::move(state)), nu_(nu) {
  if (!state_) throw std::invalid_argument("action model: state is null");
  if (nu < 0) throw std::invalid_argument("action model: nu must be ≥ 0");
  u_lb_ = VectorXd::Constant(nu, -std::numeric_limits<double>::infinity());
  u_ub_ = VectorXd::Constant(nu, std::numeric_limits<double>::infinity());
  u_zero_ = VectorXd::Zero(nu);
}

void ActionModel::set_constraints(std::shared_ptr<ConstraintStack> constraints) {
  uses_.check_unused("set the constraints");
  if (constraints) {
    state_->check_compatible("the constraints", *constraints->state());
    check_size("constraints nu", constraints->nu(), nu_);
  }
  constraints_ = std::move(constraints);
}

void ActionModel::fitConstraintData(ActionData& d) const {
  const int nc = this->nc(), ndx = state_->ndx();
  if (!constraints_) {
    d.constraints.reset();
  } else if (!d.constraints || !constraints_->fits(*d.constraints)) {
    d.constraints = constraints_->createData(constraint_shared(d));
  }
  if (d.c.size() != nc) d.c = VectorXd::Zero(nc);
  if (d.Cx.rows() != nc || d.Cx.cols() != ndx) d.Cx = MatrixXd::Zero(nc, ndx);
  if (d.Cu.rows() != nc || d.Cu.cols() != nu_) d.Cu = MatrixXd::Zero(nc, nu_);
}

void ActionModel::calcConstraints(ActionData& d, const VecRef& x, const VecRef& u) const {
  if (!constraints_) return;
  fitConstraintData(d);
  restoreConstraintWorkspace(d, x, u, false);
  constraints_->calc(*d.constraints, x, u, d.c);
}
void ActionModel::calcConstraintsDiff(ActionData& d, const VecRef& x, const VecRef& u) const {
  if (!constraints_) return;
  fitConstraintData(d);
  restoreConstraintWorkspace(d, x, u, true);
  constraints_->calcDiff(*d.constraints, x, u, d.Cx, d.Cu);
}
void ActionModel::calcConstraints(ActionData& d, const VecRef& x) const {
  if (!constraints_) return;
  fitConstraintData(d);
  constraints_->calc(*d.constraints, x, u_zero_, d.c);
}
void ActionModel::calcConstraintsDiff(ActionData& d, const VecRef& x) const {
  if (!constraints_) return;
  fitConstraintData(d);
  constraints_->calcDiff(*d.constraints, x, u_zero_, d.Cx, d.Cu);
}

void ActionModel::collect_uses(std::vector<const UseCount*>& out) const {
  out.push_back(&uses_);
  if (constraints_) constraints_->collect_uses(out);
}
void DifferentialActionModel::collect_uses(std::vector<const UseCount*>& out) const {
  out.push_back(&uses_);
  if (costs_) costs_->collect_uses(out);
}

void ActionModel::set_control_bounds(const VecRef& lb, const VecRef& ub) {
  uses_.check_unused("set control bounds");
  check_size("u_lb", lb.size(), nu_);
  check_size("u_ub", ub.size(), nu_);
  check_bounds(lb, ub);
  u_lb_ = lb;
  u_ub_ = ub;
  has_control_bounds_ = lb.array().isFinite().any() || ub.array().isFinite().any();
}

void ActionModel::quasiStatic(ActionData& data, VecOut u, const VecRef& x, int max_iter, double tolerance) const {
  // Gauss–Newton on r(u) = f(x, u) ⊖ x: u ← u − (Fuᵀ Jd Fu)⁻¹ ... with Jd = ∂(· ⊖ x)/∂·, damped.
  u.setZero();
  if (nu_ == 0) return;
  VectorXd r(state_->ndx());
  MatrixXd Jd(state_->ndx(), state_->ndx()), Ju(state_->ndx(), nu_);
  for (int it = 0; it < max_iter; ++it) {
    calc(data, x, u);
    state_->diff(x, data.xnext, r);
    if (r.lpNorm<Eigen::Infinity>() < tolerance) break;
    calcDiff(data, x, u);
    state_->Jdiff(x, data.xnext, Jd, Argument::second);
    Ju.noalias() = Jd * data.Fu;
    MatrixXd H = Ju.transpose() * Ju;
    H.diagonal().array() += 1e-9;
    u -= H.ldlt().solve(Ju.transpose() * r);
  }
}

// ---------------------------------------------------------------- DifferentialActionModel
DifferentialActionData::DifferentialActionData(const DifferentialActionModel& m)
    : model_id(m.id()), xout(VectorXd::Zero(m.state()->nv())), Fx(MatrixXd::Zero(m.state()->nv(), m.state()->ndx())),
      Fu(MatrixXd::Zero(m.state()->nv(), m.nu())), Lx(VectorXd::Zero(m.state()->ndx())), Lu(VectorXd::Zero(m.nu())),
      Lxx(MatrixXd::Zero(m.state()->ndx(), m.state()->ndx())), Lxu(MatrixXd::Zero(m.state()->ndx(), m.nu())),
      Luu(MatrixXd::Zero(m.nu(), m.nu())) {}

DifferentialActionModel::DifferentialActionModel(std::shared_ptr<State> state, int nu, std::shared_ptr<CostSum> costs)
    : state_(std::move(state)), nu_(nu), costs_(std::move(costs)), u_zero_(VectorXd::Zero(nu)) {
  if (!state_) throw std::invalid_argument("differential action model: state is null");
  if (state_->ndx() != 2 * state_->nv())
    throw std::invalid_argument("differential action model needs a second-order state (ndx = 2 nv)");
  if (nu < 0) throw std::invalid_argument("differential action model: nu must be ≥ 0");
  if (costs_) {
    state_->check_compatible("the costs", *costs_->state());
    check_size("costs nu", costs_->nu(), nu);
  }
  u_lb_ = VectorXd::Constant(nu, -std::numeric_limits<double>::infinity());
  u_ub_ = VectorXd::Constant(nu, std::numeric_limits<double>::infinity());
}

void DifferentialActionModel::set_control_bounds(const VecRef& lb, const VecRef& ub) {
  uses_.check_unused("set control bounds");
  check_size("u_lb", lb.size(), nu_);
  check_size("u_ub", ub.size(), nu_);
  check_bounds(lb, ub);
  u_lb_ = lb;
  u_ub_ = ub;
  has_control_bounds_ = lb.array().isFinite().any() || ub.array().isFinite().any();
}

std::shared_ptr<DifferentialActionData> DifferentialActionModel::createData() const {
  auto d = std::make_shared<DifferentialActionData>(*this);
  attachCostData(*d);
  return d;
}
void DifferentialActionModel::attachCostData(DifferentialActionData& d) const {
  if (costs_) d.costs = costs_->createData(shared(d));
}

void DifferentialActionModel::calcCosts(DifferentialActionData& d, const VecRef& x, const VecRef& u) const {
  d.cost = 0.;
  if (!costs_) return;
  costs_->calc(*d.costs, x, u);
  d.cost = d.costs->cost;
}
void DifferentialActionModel::calcCostsDiff(DifferentialActionData& d, const VecRef& x, const VecRef& u) const {
  if (!costs_) return;
  costs_->calcDiff(*d.costs, x, u, {d.Lx, d.Lu, d.Lxx, d.Lxu, d.Luu});
}
void DifferentialActionModel::calc(DifferentialActionData& d, const VecRef& x, const VecRef& u) const {
  calcDynamics(d, x, u);
  calcCosts(d, x, u);
}
void DifferentialActionModel::calcDiff(DifferentialActionData& d, const VecRef& x, const VecRef& u) const {
  calcDynamicsDiff(d, x, u);
  calcCostsDiff(d, x, u);
}
void DifferentialActionModel::calc(DifferentialActionData& d, const VecRef& x) const {
  calcTerminal(d, x);
  calcCosts(d, x, u_zero_);
}
void DifferentialActionModel::calcDiff(DifferentialActionData& d, const VecRef& x) const {
  calcTerminalDiff(d, x);
  calcCostsDiff(d, x, u_zero_);
}

}  // namespace locomo
