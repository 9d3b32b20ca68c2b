// Constraint sets and the stack of a node's constraints (see constraint.hpp).
#include "locomo/core/constraint.hpp"

#include <algorithm>
#include <limits>

namespace locomo {

ConstraintSet::ConstraintSet(int dim) : dim_(dim) {
  if (dim < 1) throw std::invalid_argument("a constraint set needs dimension ≥ 1, got " + std::to_string(dim));
}

// ---------------------------------------------------------------- BoxSet
BoxSet::BoxSet(const VecRef& lb, const VecRef& ub) : ConstraintSet(int(lb.size())), lb_(lb), ub_(ub) {
  check_size("ub", ub.size(), lb.size());
  for (Eigen::Index i = 0; i < lb.size(); ++i) {
    if (std::isnan(lb[i]) || std::isnan(ub[i])) throw std::invalid_argument("lb and ub must not contain NaN");
    if (lb[i] > ub[i]) {
      std::ostringstream msg;
      msg << "lb[" << i << "] = " << lb[i] << " > ub[" << i << "] = " << ub[i];
      throw std::invalid_argument(msg.str());
    }
    if (lb[i] == std::numeric_limits<double>::infinity() || ub[i] == -std::numeric_limits<double>::infinity())
      throw std::invalid_argument("lb must be < +inf and ub > −inf (row " + std::to_string(i) + ")");
  }
}
std::shared_ptr<BoxSet> BoxSet::equality(int dim) {
  if (dim < 1) throw std::invalid_argument("dim must be ≥ 1, got " + std::to_string(dim));
  return std::make_shared<BoxSet>(VectorXd::Zero(dim), VectorXd::Zero(dim));
}
std::shared_ptr<BoxSet> BoxSet::negative_orthant(int dim) {
  if (dim < 1) throw std::invalid_argument("dim must be ≥ 1, got " + std::to_string(dim));
  return std::make_shared<BoxSet>(VectorXd::Constant(dim, -std::numeric_limits<double>::infinity()),
                                  VectorXd::Zero(dim));
}
void BoxSet::project(const VecRef& z, VecOut out) const { out = z.cwiseMax(lb_).cwiseMin(ub_); }
double BoxSet::distance(const VecRef& z) const {
  double d = 0.;
  for (Eigen::Index i = 0; i < z.size(); ++i) d = std::max({d, lb_[i] - z[i], z[i] - ub_[i]});
  return d;
}
std::string BoxSet::describe() const {
  bool eq = true;
  for (int i = 0; i < dim_; ++i) eq = eq && lb_[i] == ub_[i];
  return eq ? "equality (" + std::to_string(dim_) + ")" : "box (" + std::to_string(dim_) + ")";
}

// ---------------------------------------------------------------- SecondOrderCone
SecondOrderCone::SecondOrderCone(int dim) : ConstraintSet(dim) {
  if (dim < 2) throw std::invalid_argument("a second-order cone needs dimension ≥ 2, got " + std::to_string(dim));
}
void SecondOrderCone::project(const VecRef& z, VecOut out) const {
  const int n = dim_ - 1;
  const double s = z[n], norm = z.head(n).norm();
  if (norm <= s) {
    out = z;
  } else if (norm <= -s) {
    out.setZero();
  } else {
    const double a = 0.5 * (norm + s);
    out.head(n) = (a / norm) * z.head(n);
    out[n] = a;
  }
}
double SecondOrderCone::distance(const VecRef& z) const {
  const int n = dim_ - 1;
  const double s = z[n], norm = z.head(n).norm();
  if (norm <= s) return 0.;
  if (norm <= -s) return z.lpNorm<Eigen::Infinity>();
  const double a = 0.5 * (norm + s);
  return std::max(std::abs(1. - a / norm) * z.head(n).lpNorm<Eigen::Infinity>(), std::abs(s - a));
}
std::string SecondOrderCone::describe() const { return "second-order cone (" + std::to_string(dim_) + ")"; }

// ---------------------------------------------------------------- ConstraintStack
ConstraintStack::ConstraintStack(std::shared_ptr<State> state, int nu) : state_(std::move(state)), nu_(nu) {
  if (!state_) throw std::invalid_argument("ConstraintStack: state is null");
  if (nu < 0) throw std::invalid_argument("ConstraintStack: nu must be ≥ 0, got " + std::to_string(nu));
}

void ConstraintStack::add(const std::string& name, std::shared_ptr<Residual> residual,
                          std::shared_ptr<ConstraintSet> set, bool active) {
  uses_.check_unused("add a constraint");
  if (name.empty()) throw std::invalid_argument("a constraint needs a name");
  if (has(name)) throw std::invalid_argument("a constraint named '" + name + "' exists already");
  if (!residual) throw std::invalid_argument("constraint '" + name + "': residual is null");
  if (!set) throw std::invalid_argument("constraint '" + name + "': set is null");
  state_->check_compatible("constraint '" + name + "': the residual", *residual->state());
  if (residual->nu() != nu_)
    throw std::invalid_argument("constraint '" + name + "': the residual has nu = " + std::to_string(residual->nu()) +
                                ", the stack " + std::to_string(nu_));
  if (residual->nr() != set->dim())
    throw std::invalid_argument("constraint '" + name + "': the residual has " + std::to_string(residual->nr()) +
                                " rows, the set (" + set->describe() + ") " + std::to_string(set->dim()));
  terms_.push_back({name, std::move(residual), std::move(set), active, nc_});
  update_rows();
}

void ConstraintStack::update_rows() {
  nc_ = 0;
  equality_rows_.clear();
  for (auto& t : terms_) {
    t.row = nc_;
    nc_ += t.set->dim();
    for (int i = 0; i < t.set->dim(); ++i) equality_rows_.push_back(t.active && t.set->is_equality(i));
  }
}

std::size_t ConstraintStack::index(const std::string& name) const {
  for (std::size_t i = 0; i < terms_.size(); ++i)
    if (terms_[i].name == name) return i;
  std::string known;
  for (const auto& t : terms_) known += (known.empty() ? "" : ", ") + t.name;
  throw std::invalid_argument("no constraint named '" + name + "' (known: " + (known.empty() ? "none" : known) + ")");
}
void ConstraintStack::set_active(const std::string& name, bool active) {
  uses_.check_unused("change a constraint");
  terms_[index(name)].active = active;
  update_rows();
}
bool ConstraintStack::has(const std::string& name) const {
  return std::any_of(terms_.begin(), terms_.end(), [&](const ConstraintTerm& t) { return t.name == name; });
}
const ConstraintTerm& ConstraintStack::get(const std::string& name) const { return terms_[index(name)]; }
std::vector<std::string> ConstraintStack::names() const {
  std::vector<std::string> out;
  for (const auto& t : terms_) out.push_back(t.name);
  return out;
}

std::shared_ptr<ConstraintStackData> ConstraintStack::createData(DataCollector* shared) const {
  auto d = std::make_shared<ConstraintStackData>();
  for (const auto& t : terms_) d->residuals.push_back(t.residual->createData(shared));
  d->stack_id = id_.value;
  d->nc = nc_;
  return d;
}

void ConstraintStack::calc(ConstraintStackData& d, const VecRef& x, const VecRef& u, VecOut c) const {
  for (std::size_t i = 0; i < terms_.size(); ++i) {
    const auto& t = terms_[i];
    if (!t.active) {
      c.segment(t.row, t.set->dim()).setZero();
      continue;
    }
    t.residual->calc(*d.residuals[i], x, u);
    c.segment(t.row, t.set->dim()) = d.residuals[i]->r;
  }
}

void ConstraintStack::calcDiff(ConstraintStackData& d, const VecRef& x, const VecRef& u, MatOut Cx, MatOut Cu) const {
  for (std::size_t i = 0; i < terms_.size(); ++i) {
    const auto& t = terms_[i];
    const int n = t.set->dim();
    if (!t.active) {
      Cx.middleRows(t.row, n).setZero();
      Cu.middleRows(t.row, n).setZero();
      continue;
    }
    t.residual->calcDiff(*d.residuals[i], x, u);
    Cx.middleRows(t.row, n) = d.residuals[i]->Rx;
    if (Cu.cols() > 0) Cu.middleRows(t.row, n) = d.residuals[i]->Ru;
  }
}

void ConstraintStack::project(const VecRef& z, VecOut out) const {
  for (const auto& t : terms_) {
    const int n = t.set->dim();
    if (t.active)
      t.set->project(z.segment(t.row, n), out.segment(t.row, n));
    else
      out.segment(t.row, n) = z.segment(t.row, n);
  }
}

double ConstraintStack::violation(const VecRef& c, int* worst_term) const {
  double worst = 0.;
  if (worst_term) *worst_term = -1;
  for (std::size_t i = 0; i < terms_.size(); ++i) {
    const auto& t = terms_[i];
    if (!t.active) continue;
    const double v = t.set->distance(c.segment(t.row, t.set->dim()));
    if (v > worst) {
      worst = v;
      if (worst_term) *worst_term = int(i);
    }
  }
  return worst;
}

void ConstraintStack::collect_uses(std::vector<const UseCount*>& out) const {
  out.push_back(&uses_);
  for (const auto& t : terms_) out.push_back(&t.residual->uses());
}

}  // namespace locomo
