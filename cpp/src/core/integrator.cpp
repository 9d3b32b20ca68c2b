// Core models: states, activations, residuals, costs, actions, integrators, problem, toy models.
#include <Eigen/Cholesky>
#if defined(__linux__)
#include <sys/mman.h>
#include <unistd.h>
#endif
#include <algorithm>
#include <cmath>
#include <random>

#include "locomo/core/activation.hpp"
#include "locomo/core/cost.hpp"
#include "locomo/core/integrator.hpp"
#include "locomo/core/linalg.hpp"
#include "locomo/core/memory.hpp"
#include "locomo/core/models.hpp"
#include "locomo/core/parallel.hpp"
#include "locomo/core/problem.hpp"

namespace locomo {

// ---------------------------------------------------------------- StateVector
StateVector::StateVector(int nx, int nv) : State(0, 0, nx) {
  if (nx <= 0) throw std::invalid_argument("StateVector: nx must be positive, got " + std::to_string(nx));
  if (nv < 0) nv = nx / 2;
  if (nv > nx) throw std::invalid_argument("StateVector: nv must be ≤ nx");
  nq_ = nx - nv;
  nv_ = nv;
  nx_ = nx;
}
VectorXd StateVector::zero() const { return VectorXd::Zero(nx_); }
VectorXd StateVector::rand() const { return VectorXd::Random(nx_); }
VectorXd StateVector::rand(std::uint64_t seed) const {
  std::mt19937_64 generator(seed);
  std::uniform_real_distribution<double> uniform(-1., 1.);
  VectorXd x(nx_);
  for (Eigen::Index i = 0; i < nx_; ++i) x[i] = uniform(generator);
  return x;
}
bool State::compatible_with(const State& other) const {
  return typeid(*this) == typeid(other) && nq_ == other.nq_ && nv_ == other.nv_ && ndx_ == other.ndx_;
}
std::string State::describe() const {
  return std::string("state (nx ") + std::to_string(nx_) + ", ndx " + std::to_string(ndx_) + ")";
}
void State::check_compatible(std::string_view part, const State& other) const {
  if (!compatible_with(other))
    throw std::invalid_argument(std::string(part) + " is built on " + other.describe() + ", not on " + describe() +
                                ": parts of one problem must share one state");
}
void StateVector::integrate(const VecRef& x, const VecRef& dx, VecOut xout) const { xout = x + dx; }
void StateVector::diff(const VecRef& x0, const VecRef& x1, VecOut dxout) const { dxout = x1 - x0; }
void State::JintegrateQ(const VecRef&, const VecRef&, MatOut, Argument) const {
  throw std::logic_error("JintegrateQ: the state's tangent does not split into (q, v)");
}
void State::JdiffQ(const VecRef&, const VecRef&, MatOut, Argument) const {
  throw std::logic_error("JdiffQ: the state's tangent does not split into (q, v)");
}

void StateVector::Jintegrate(const VecRef&, const VecRef&, MatOut J, Argument) const { J.setIdentity(); }
void StateVector::JintegrateQ(const VecRef&, const VecRef&, MatOut Jq, Argument) const { Jq.setIdentity(); }
void StateVector::JdiffQ(const VecRef&, const VecRef&, MatOut Jq, Argument wrt) const {
  Jq.setIdentity();
  if (wrt == Argument::first) Jq *= -1.;
}
void StateVector::Jdiff(const VecRef&, const VecRef&, MatOut J, Argument wrt) const {
  J.setIdentity();
  if (wrt == Argument::first) J *= -1.;
}

// ---------------------------------------------------------------- Activations
Activation::Activation(int nr) : nr_(nr) {
  if (nr < 0) throw std::invalid_argument("activation: residual size must be ≥ 0");
}

ActivationQuadratic::ActivationQuadratic(int nr) : Activation(nr) {}
void ActivationQuadratic::calc(ActivationData& d, const VecRef& r) const { d.a = 0.5 * r.squaredNorm(); }
void ActivationQuadratic::calcDiff(ActivationData& d, const VecRef& r) const {
  d.Ar = r;
  d.Arr.diagonal().setOnes();
}

ActivationWeightedQuadratic::ActivationWeightedQuadratic(const VecRef& w) : Activation(int(w.size())), weights_(w) {
  check_finite("weights", w);
  if ((w.array() < 0.).any()) throw std::invalid_argument("weights must be ≥ 0");
}
void ActivationWeightedQuadratic::calc(ActivationData& d, const VecRef& r) const {
  check_size("residual", r.size(), nr_);
  d.a = 0.5 * r.dot(weights_.cwiseProduct(r));
}
void ActivationWeightedQuadratic::calcDiff(ActivationData& d, const VecRef& r) const {
  d.Ar = weights_.cwiseProduct(r);
  d.Arr.diagonal() = weights_;
}

static void check_bounds(const VecRef& lb, const VecRef& ub) {
  check_size("ub", ub.size(), lb.size());
  if (lb.hasNaN() || ub.hasNaN()) throw std::invalid_argument("bounds contain NaN");
  for (Eigen::Index i = 0; i < lb.size(); ++i)
    if (lb[i] > ub[i]) {
      std::ostringstream msg;
      msg << "lb > ub at index " << i << ": " << lb[i] << " > " << ub[i];
      throw std::invalid_argument(msg.str());
    }
}

ActivationQuadraticBarrier::ActivationQuadraticBarrier(const VecRef& lb, const VecRef& ub)
    : Activation(int(lb.size())), lb_(lb), ub_(ub) {
  check_bounds(lb, ub);
}
void ActivationQuadraticBarrier::calc(ActivationData& d, const VecRef& r) const {
  d.a = 0.5 * (r - lb_).cwiseMin(0.).squaredNorm() + 0.5 * (r - ub_).cwiseMax(0.).squaredNorm();
}
void ActivationQuadraticBarrier::calcDiff(ActivationData& d, const VecRef& r) const {
  d.Ar = (r - lb_).cwiseMin(0.) + (r - ub_).cwiseMax(0.);
  for (int i = 0; i < nr_; ++i) d.Arr(i, i) = (r[i] < lb_[i] || r[i] > ub_[i]) ? 1. : 0.;
}

ActivationWeightedQuadraticBarrier::ActivationWeightedQuadraticBarrier(const VecRef& lb, const VecRef& ub,
                                                                       const VecRef& w)
    : Activation(int(lb.size())), lb_(lb), ub_(ub), weights_(w) {
  check_bounds(lb, ub);
  check_size("weights", w.size(), lb.size());
  if ((w.array() < 0.).any() || !w.allFinite()) throw std::invalid_argument("weights must be finite and ≥ 0");
}
void ActivationWeightedQuadraticBarrier::calc(ActivationData& d, const VecRef& r) const {
  d.a = 0.;
  for (int i = 0; i < nr_; ++i) {
    const double viol = std::min(r[i] - lb_[i], 0.) + std::max(r[i] - ub_[i], 0.);
    d.a += 0.5 * weights_[i] * viol * viol;
  }
}
void ActivationWeightedQuadraticBarrier::calcDiff(ActivationData& d, const VecRef& r) const {
  for (int i = 0; i < nr_; ++i) {
    const double viol = std::min(r[i] - lb_[i], 0.) + std::max(r[i] - ub_[i], 0.);
    d.Ar[i] = weights_[i] * viol;
    d.Arr(i, i) = (r[i] < lb_[i] || r[i] > ub_[i]) ? weights_[i] : 0.;
  }
}

ActivationSmoothAbs::ActivationSmoothAbs(int nr, double eps) : Activation(nr), eps_(eps) {
  if (!(eps > 0.)) throw std::invalid_argument("ActivationSmoothAbs: eps must be > 0");
}
void ActivationSmoothAbs::calc(ActivationData& d, const VecRef& r) const { d.a = std::sqrt(eps_ + r.squaredNorm()); }
void ActivationSmoothAbs::calcDiff(ActivationData& d, const VecRef& r) const {
  // a = s, Ar = r / s, Arr = I / s − r rᵀ / s³
  const double s = std::sqrt(eps_ + r.squaredNorm());
  d.Ar = r / s;
  d.Arr.noalias() = -(r * r.transpose()) / (s * s * s);
  d.Arr.diagonal().array() += 1. / s;
}

// ---------------------------------------------------------------- Residuals
Residual::Residual(std::shared_ptr<State> state, int nr, int nu, bool q_dep, bool v_dep, bool u_dep)
    : state_(std::move(state)), nr_(nr), nu_(nu), q_dependent_(q_dep), v_dependent_(v_dep), u_dependent_(u_dep),
      u_zero_(VectorXd::Zero(nu)) {
  if (!state_) throw std::invalid_argument("residual: state is null");
  if (nu < 0) throw std::invalid_argument("residual: nu must be ≥ 0");
}
std::shared_ptr<ResidualData> Residual::makeData(DataCollector* shared) const {
  return std::make_shared<ResidualData>(nr_, state_->ndx(), nu_, shared);
}

ResidualState::ResidualState(std::shared_ptr<State> state, const VecRef& reference, int nu)
    : Residual(state, state->ndx(), nu, true, true, false), reference_(reference) {
  state_->check_state("reference", reference);
}
void ResidualState::calc(ResidualData& d, const VecRef& x, const VecRef&) const { state_->diff(reference_, x, d.r); }
void ResidualState::calcDiff(ResidualData& d, const VecRef& x, const VecRef&) const {
  if (state_->split_tangent()) {  // the rest of Rx is the constant [0, I] set by createData
    const int nq = state_->ndx() - state_->nv();
    state_->JdiffQ(reference_, x, d.Rx.topLeftCorner(nq, nq), Argument::second);
  } else {
    state_->Jdiff(reference_, x, d.Rx, Argument::second);
  }
}
void ResidualState::set_reference(const VecRef& reference) {
  uses_.check_unused("set the reference of a state residual");
  state_->check_state("reference", reference);
  reference_ = reference;
}

void ResidualControl::set_reference(const VecRef& reference) {
  uses_.check_unused("set the reference of a control residual");
  check_vector("reference", reference, nu_);
  reference_ = reference;
}

std::shared_ptr<ResidualData> ResidualState::makeData(DataCollector* shared) const {
  auto d = Residual::makeData(shared);
  state_->Jdiff(reference_, reference_, d->Rx, Argument::second);  // the constant blocks
  return d;
}
void ResidualState::addDiagonalGaussNewton(const ResidualData& d, double w, const VecRef& Ar, const MatrixXd& Arr,
                                           GaussNewtonTerms out) const {
  const int k = state_->dense_jacobian_block(), n = nr_ - k;
  const auto D = d.Rx.topLeftCorner(k, k);
  auto arrD = out.scratch_x.topLeftCorner(k, k);
  auto& Lx = out.Lx;
  auto& Lxx = out.Lxx;
  const auto arr = Arr.diagonal();
  arrD.noalias() = arr.head(k).asDiagonal() * D;
  Lx.head(k).noalias() += w * D.transpose() * Ar.head(k);
  Lx.tail(n) += w * Ar.tail(n);
  Lxx.topLeftCorner(k, k).noalias() += w * D.transpose() * arrD;
  Lxx.diagonal().tail(n) += w * arr.tail(n);
}

ResidualControl::ResidualControl(std::shared_ptr<State> state, const VecRef& reference)
    : Residual(state, int(reference.size()), int(reference.size()), false, false, true), reference_(reference) {
  check_finite("reference", reference);
}
void ResidualControl::calc(ResidualData& d, const VecRef&, const VecRef& u) const { d.r = u - reference_; }
void ResidualControl::calcDiff(ResidualData&, const VecRef&, const VecRef&) const {}
void ResidualControl::addDiagonalGaussNewton(const ResidualData&, double w, const VecRef& Ar, const MatrixXd& Arr,
                                             GaussNewtonTerms out) const {
  out.Lu += w * Ar;
  out.Luu.diagonal() += w * Arr.diagonal();
}
std::shared_ptr<ResidualData> ResidualControl::makeData(DataCollector* shared) const {
  auto d = Residual::makeData(shared);
  d->Ru.setIdentity();  // constant
  return d;
}

// ---------------------------------------------------------------- CostSum
CostSum::CostSum(std::shared_ptr<State> state, int nu) : state_(std::move(state)), nu_(nu), u_zero_(VectorXd::Zero(nu)) {
  if (!state_) throw std::invalid_argument("CostSum: state is null");
  if (nu < 0) throw std::invalid_argument("CostSum: nu must be ≥ 0");
}

bool CostSum::nonnegative() const {
  for (const auto& t : terms_)
    if (!t.activation->nonnegative()) return false;
  return true;
}

void CostSum::add(const std::string& name, std::shared_ptr<Residual> residual, double weight,
                  std::shared_ptr<Activation> activation, bool active) {
  uses_.check_unused("add a cost");
  if (name.empty()) throw std::invalid_argument("cost name is empty");
  if (has(name)) throw std::invalid_argument("cost '" + name + "' already exists");
  if (!residual) throw std::invalid_argument("cost '" + name + "': residual is null");
  if (!std::isfinite(weight) || weight < 0.) throw std::invalid_argument("cost '" + name + "': weight must be finite and ≥ 0");
  state_->check_compatible("cost '" + name + "': the residual", *residual->state());
  check_size("cost '" + name + "': residual nu", residual->nu(), nu_);
  if (!activation) activation = std::make_shared<ActivationQuadratic>(residual->nr());
  check_size("cost '" + name + "': activation nr", activation->nr(), residual->nr());
  terms_.push_back({name, std::move(residual), std::move(activation), weight, active});
}
std::size_t CostSum::index(const std::string& name) const {
  for (std::size_t i = 0; i < terms_.size(); ++i)
    if (terms_[i].name == name) return i;
  std::string known;
  for (const auto& t : terms_) known += (known.empty() ? "" : ", ") + t.name;
  throw std::invalid_argument("unknown cost '" + name + "' (known: " + known + ")");
}
void CostSum::collect_uses(std::vector<const UseCount*>& out) const {
  out.push_back(&uses_);
  for (const auto& t : terms_) out.push_back(&t.residual->uses());
}
void CostSum::remove(const std::string& name) {
  uses_.check_unused("remove a cost");
  terms_.erase(terms_.begin() + long(index(name)));
}
void CostSum::set_active(const std::string& name, bool active) {
  uses_.check_unused("activate or deactivate a cost");
  terms_[index(name)].active = active;
}
void CostSum::set_weight(const std::string& name, double weight) {
  uses_.check_unused("change a cost weight");
  if (!std::isfinite(weight) || weight < 0.) throw std::invalid_argument("weight must be finite and ≥ 0");
  terms_[index(name)].weight = weight;
}
bool CostSum::has(const std::string& name) const {
  return std::any_of(terms_.begin(), terms_.end(), [&](const CostTerm& t) { return t.name == name; });
}
const CostTerm& CostSum::get(const std::string& name) const { return terms_[index(name)]; }
std::vector<std::string> CostSum::names() const {
  std::vector<std::string> out;
  for (const auto& t : terms_) out.push_back(t.name);
  return out;
}
double CostSum::term_cost(const CostSumData& data, const std::string& name) const { return data.terms.at(index(name)).cost; }

std::shared_ptr<CostSumData> CostSum::createData(DataCollector* shared) const {
  auto d = std::make_shared<CostSumData>();
  Eigen::Index stacked_rows = 0;
  for (const auto& t : terms_) {
    CostTermData td;
    td.residual = t.residual->createData(shared);
    td.activation = t.activation->createData();
    td.ArrRx = MatrixXd::Zero(t.residual->nr(), state_->ndx());
    td.ArrRu = MatrixXd::Zero(t.residual->nr(), nu_);
    if (t.activation->diagonal_hessian() && !t.residual->has_structured_gauss_newton())
      stacked_rows += t.residual->nr();
    d->terms.push_back(std::move(td));
  }
  d->gauss_newton_rows = MatrixXd::Zero(state_->ndx() + nu_, stacked_rows);
  return d;
}

static void check_cost_data(const std::vector<CostTerm>& terms, const CostSumData& d) {
  if (d.terms.size() != terms.size())
    throw std::runtime_error("cost data is stale: terms were added or removed after createData()");
}

void CostSum::calc(CostSumData& d, const VecRef& x, const VecRef& u) const {
  check_cost_data(terms_, d);
  d.cost = 0.;
  for (std::size_t i = 0; i < terms_.size(); ++i) {
    const CostTerm& t = terms_[i];
    CostTermData& td = d.terms[i];
    if (!t.active) {
      td.cost = 0.;
      continue;
    }
    t.residual->calc(*td.residual, x, u);
    t.activation->calc(*td.activation, td.residual->r);
    td.cost = t.weight * td.activation->a;
    d.cost += td.cost;
  }
}

void CostSum::calcDiff(CostSumData& d, const VecRef& x, const VecRef& u, CostDerivatives out) const {
  check_cost_data(terms_, d);
  check_size("cost derivative Lx", out.Lx.size(), state_->ndx());
  check_size("cost derivative Lu", out.Lu.size(), nu_);
  auto& Lx = out.Lx;
  auto& Lu = out.Lu;
  auto& Lxx = out.Lxx;
  auto& Lxu = out.Lxu;
  auto& Luu = out.Luu;
  Lx.setZero();
  Lu.setZero();
  Lxx.setZero();
  Lxu.setZero();
  Luu.setZero();
  const int ndx = state_->ndx();
  MatrixXd& J = d.gauss_newton_rows;
  Eigen::Index stacked = 0;            // columns of J in use
  bool stacked_x = false, stacked_u = false;
  for (std::size_t i = 0; i < terms_.size(); ++i) {
    const CostTerm& t = terms_[i];
    if (!t.active) continue;
    CostTermData& td = d.terms[i];
    ResidualData& rd = *td.residual;
    ActivationData& ad = *td.activation;
    t.residual->calcDiff(rd, x, u);
    t.activation->calcDiff(ad, rd.r);
    const bool diagonal = t.activation->diagonal_hessian();
    const auto arr = ad.Arr.diagonal();
    // an inactive barrier (cone satisfied, joint within limits) has Ar = 0, Arr = 0: nothing to add
    if (diagonal && ad.Ar.isZero(0.) && arr.isZero(0.)) continue;
    const double w = t.weight;
    if (diagonal && t.residual->has_structured_gauss_newton()) {
      t.residual->addDiagonalGaussNewton(rd, w, ad.Ar, ad.Arr, {Lx, Lu, Lxx, Lxu, Luu, td.ArrRx});
      continue;
    }
    const bool x_dep = t.residual->q_dependent() || t.residual->v_dependent();
    const bool u_dep = t.residual->u_dependent() && nu_ > 0;
    if (x_dep) Lx.noalias() += w * rd.Rx.transpose() * ad.Ar;
    if (u_dep) Lu.noalias() += w * rd.Ru.transpose() * ad.Ar;
    const int nr = int(rd.r.size());
    if (diagonal && (arr.array() >= 0.).all() && stacked + nr <= J.cols()) {
      for (int r = 0; r < nr; ++r) {  // the row √(w Arrᵣᵣ) (Rxᵣ, Ruᵣ), for Arrᵣᵣ > 0
        if (arr[r] == 0.) continue;
        const double s = std::sqrt(w * arr[r]);
        auto row = J.col(stacked++);
        if (x_dep) row.head(ndx) = s * rd.Rx.row(r).transpose();
        else row.head(ndx).setZero();
        if (u_dep) row.tail(nu_) = s * rd.Ru.row(r).transpose();
        else row.tail(nu_).setZero();
      }
      stacked_x = stacked_x || x_dep;
      stacked_u = stacked_u || u_dep;
      continue;
    }
    // a dense Arr (or a diagonal one with negative entries): w Rᵀ (Arr R) per term
    if (diagonal) {
      if (x_dep) td.ArrRx.noalias() = arr.asDiagonal() * rd.Rx;
      if (u_dep) td.ArrRu.noalias() = arr.asDiagonal() * rd.Ru;
    } else {
      if (x_dep) td.ArrRx.noalias() = ad.Arr * rd.Rx;
      if (u_dep) td.ArrRu.noalias() = ad.Arr * rd.Ru;
    }
    if (x_dep) Lxx.noalias() += w * rd.Rx.transpose() * td.ArrRx;
    if (u_dep) {
      Luu.noalias() += w * rd.Ru.transpose() * td.ArrRu;
      if (x_dep) Lxu.noalias() += w * rd.Rx.transpose() * td.ArrRu;
    }
  }
  if (stacked == 0) return;
  // the stacked rows' Hessian terms: [Lxx Lxu; · Luu] += Jᵀ J
  const auto Jx = J.topLeftCorner(ndx, stacked);
  const auto Ju = J.block(ndx, 0, nu_, stacked);
  if (stacked_x) Lxx.noalias() += Jx * Jx.transpose();
  if (stacked_u) {
    Luu.noalias() += Ju * Ju.transpose();
    if (stacked_x) Lxu.noalias() += Jx * Ju.transpose();
  }
}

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
void IntegratedActionModel::collect_uses(std::vector<const UseCount*>& out) const {
  ActionModel::collect_uses(out);
  differential_->collect_uses(out);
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

// ---------------------------------------------------------------- Integrators
IntegratedActionModel::IntegratedActionModel(std::shared_ptr<DifferentialActionModel> differential, double dt)
    : ActionModel(differential ? differential->state() : nullptr, differential ? differential->nu() : 0),
      differential_(std::move(differential)), dt_(dt) {
  if (!(dt > 0.) || !std::isfinite(dt)) throw std::invalid_argument("dt must be > 0, got " + std::to_string(dt));
  if (differential_->has_control_bounds()) set_control_bounds(differential_->u_lb(), differential_->u_ub());
}

IntegratedActionDataEuler::IntegratedActionDataEuler(const IntegratedActionModel& m)
    : ActionData(m), differential(m.differential()->createData()), dx(VectorXd::Zero(m.state()->ndx())),
      Jx_q(MatrixXd::Zero(m.state()->ndx() - m.state()->nv(), m.state()->ndx() - m.state()->nv())), Jdx_q(Jx_q) {
  if (m.state()->split_tangent()) return;  // calcDiff needs only the q blocks
  const int ndx = m.state()->ndx();
  Jx = Jdx = dx_dx = MatrixXd::Zero(ndx, ndx);
  dx_du = MatrixXd::Zero(ndx, m.nu());
}

IntegratedActionModelEuler::IntegratedActionModelEuler(std::shared_ptr<DifferentialActionModel> d, double dt)
    : IntegratedActionModel(std::move(d), dt) {}
std::shared_ptr<ActionData> IntegratedActionModelEuler::createData() const {
  return std::make_shared<IntegratedActionDataEuler>(*this);
}

DataCollector* IntegratedActionModelEuler::constraint_shared(ActionData& data) const {
  return differential_->shared_data(*static_cast<IntegratedActionDataEuler&>(data).differential);
}

void IntegratedActionModelEuler::calc(ActionData& data, const VecRef& x, const VecRef& u) const {
  auto& d = static_cast<IntegratedActionDataEuler&>(data);
  const int nv = state_->nv();
  differential_->calc(*d.differential, x, u);
  const auto& a = d.differential->xout;
  // dx = [v dt + a dt²; a dt]
  d.dx.head(nv) = (x.tail(nv) + a * dt_) * dt_;
  d.dx.tail(nv) = a * dt_;
  state_->integrate(x, d.dx, d.xnext);
  d.cost = dt_ * d.differential->cost;
}

void IntegratedActionModelEuler::calcDiff(ActionData& data, const VecRef& x, const VecRef& u) const {
  auto& d = static_cast<IntegratedActionDataEuler&>(data);
  const int nv = state_->nv();
  differential_->calcDiff(*d.differential, x, u);
  const auto& dd = *d.differential;
  if (state_->split_tangent()) {
    state_->JintegrateQ(x, d.dx, d.Jx_q, Argument::first);
    state_->JintegrateQ(x, d.dx, d.Jdx_q, Argument::second);
    // Jx = [[Jx_q, 0], [0, I]], Jdx = [[Jdx_q, 0], [0, I]] with Jdx_q = blockdiag(D, I) (D: k × k):
    //   Fx = [[Jx_q, dt Jdx_q] + dt² Jdx_q ∂a/∂x; [0, I] + dt ∂a/∂x],  Fu = [dt² Jdx_q ∂a/∂u; dt ∂a/∂u]
    const int k = state_->dense_jacobian_block();
    const double dt2 = dt_ * dt_;
    const auto D = d.Jdx_q.topLeftCorner(k, k);
    D_times(D, dt2, dd.Fx.topRows(k), d.Fx.topRows(k));
    d.Fx.middleRows(k, nv - k) = dt2 * dd.Fx.bottomRows(nv - k);
    d.Fx.topLeftCorner(nv, nv) += d.Jx_q;
    d.Fx.topRightCorner(nv, nv) += dt_ * d.Jdx_q;
    d.Fx.bottomRows(nv) = dt_ * dd.Fx;
    d.Fx.bottomRightCorner(nv, nv).diagonal().array() += 1.;
    D_times(D, dt2, dd.Fu.topRows(k), d.Fu.topRows(k));
    d.Fu.middleRows(k, nv - k) = dt2 * dd.Fu.bottomRows(nv - k);
    d.Fu.bottomRows(nv) = dt_ * dd.Fu;
  } else {
    state_->Jintegrate(x, d.dx, d.Jx, Argument::first);
    state_->Jintegrate(x, d.dx, d.Jdx, Argument::second);
    // ∂dx/∂x = [dt [0 I] + dt² ∂a/∂x; dt ∂a/∂x],  ∂dx/∂u = [dt² ∂a/∂u; dt ∂a/∂u]
    d.dx_dx.topRows(nv) = dd.Fx * (dt_ * dt_);
    d.dx_dx.topRightCorner(nv, nv).diagonal().array() += dt_;
    d.dx_dx.bottomRows(nv) = dd.Fx * dt_;
    d.dx_du.topRows(nv) = dd.Fu * (dt_ * dt_);
    d.dx_du.bottomRows(nv) = dd.Fu * dt_;
    d.Fx = d.Jx;
    d.Fx.noalias() += d.Jdx * d.dx_dx;
    d.Fu.noalias() = d.Jdx * d.dx_du;
  }
  d.Lx = dt_ * dd.Lx;
  d.Lu = dt_ * dd.Lu;
  d.Lxx = dt_ * dd.Lxx;
  d.Lxu = dt_ * dd.Lxu;
  d.Luu = dt_ * dd.Luu;
}

void IntegratedActionModelEuler::calc(ActionData& data, const VecRef& x) const {
  auto& d = static_cast<IntegratedActionDataEuler&>(data);
  differential_->calc(*d.differential, x);
  d.xnext = x;
  d.cost = d.differential->cost;
}
void IntegratedActionModelEuler::calcDiff(ActionData& data, const VecRef& x) const {
  auto& d = static_cast<IntegratedActionDataEuler&>(data);
  differential_->calcDiff(*d.differential, x);
  d.Fx.setIdentity();
  d.Lx = d.differential->Lx;
  d.Lxx = d.differential->Lxx;
}

IntegratedActionDataRK4::IntegratedActionDataRK4(const IntegratedActionModel& m) : ActionData(m) {
  const int ndx = m.state()->ndx(), nu = m.nu();
  for (int i = 0; i < 4; ++i) {
    stage[i] = m.differential()->createData();
    y[i] = m.state()->zero();
    k[i] = VectorXd::Zero(ndx);
    dy_dx[i] = MatrixXd::Zero(ndx, ndx);
    dy_du[i] = MatrixXd::Zero(ndx, nu);
    dk_dx[i] = MatrixXd::Zero(ndx, ndx);
    dk_du[i] = MatrixXd::Zero(ndx, nu);
  }
  dx = VectorXd::Zero(ndx);
  hk = VectorXd::Zero(ndx);
  Jx = MatrixXd::Zero(ndx, ndx);
  Jdx = MatrixXd::Zero(ndx, ndx);
  tmp_x = MatrixXd::Zero(ndx, ndx);
  tmp_u = MatrixXd::Zero(ndx, nu);
  LxxYx = MatrixXd::Zero(ndx, ndx);
  LxxYu = MatrixXd::Zero(ndx, nu);
}

IntegratedActionModelRK4::IntegratedActionModelRK4(std::shared_ptr<DifferentialActionModel> d, double dt)
    : IntegratedActionModel(std::move(d), dt) {}
std::shared_ptr<ActionData> IntegratedActionModelRK4::createData() const {
  return std::make_shared<IntegratedActionDataRK4>(*this);
}

namespace {
constexpr double rk4_point[4] = {0., 0.5, 0.5, 1.};      // yᵢ = x ⊕ (cᵢ dt) kᵢ₋₁
constexpr double rk4_weight[4] = {1., 2., 2., 1.};       // x' = x ⊕ dt/6 Σ wᵢ kᵢ
}  // namespace

DataCollector* IntegratedActionModelRK4::constraint_shared(ActionData& data) const {
  return differential_->shared_data(*static_cast<IntegratedActionDataRK4&>(data).stage[0]);
}
void IntegratedActionModelRK4::restoreConstraintWorkspace(ActionData& data, const VecRef& x, const VecRef& u,
                                                          bool diff) const {
  // the constraints hold at the node's (x, u) = stage 1; calc and calcDiff end on stage 4
  auto& d = static_cast<IntegratedActionDataRK4&>(data);
  differential_->calc(*d.stage[0], x, u);
  if (diff) differential_->calcDiff(*d.stage[0], x, u);
}

void IntegratedActionModelRK4::calc(ActionData& data, const VecRef& x, const VecRef& u) const {
  auto& d = static_cast<IntegratedActionDataRK4&>(data);
  const int nv = state_->nv();
  d.cost = 0.;
  d.dx.setZero();
  for (int i = 0; i < 4; ++i) {
    if (i == 0) {
      d.y[0] = x;
    } else {
      d.hk = d.k[i - 1] * (rk4_point[i] * dt_);
      state_->integrate(x, d.hk, d.y[i]);
    }
    differential_->calc(*d.stage[i], d.y[i], u);
    d.k[i].head(nv) = d.y[i].tail(nv);
    d.k[i].tail(nv) = d.stage[i]->xout;
    d.dx += (rk4_weight[i] * dt_ / 6.) * d.k[i];
    d.cost += (rk4_weight[i] * dt_ / 6.) * d.stage[i]->cost;
  }
  state_->integrate(x, d.dx, d.xnext);
}

void IntegratedActionModelRK4::calcDiff(ActionData& data, const VecRef& x, const VecRef& u) const {
  auto& d = static_cast<IntegratedActionDataRK4&>(data);
  const int nv = state_->nv();
  MatrixXd& sum_dk_dx = d.tmp_x;
  MatrixXd& sum_dk_du = d.tmp_u;
  sum_dk_dx.setZero();
  sum_dk_du.setZero();
  d.Lx.setZero();
  d.Lu.setZero();
  d.Lxx.setZero();
  d.Lxu.setZero();
  d.Luu.setZero();
  for (int i = 0; i < 4; ++i) {
    // dyᵢ/dx = Jint_x + Jint_dx (cᵢ dt) dkᵢ₋₁/dx,  dyᵢ/du = Jint_dx (cᵢ dt) dkᵢ₋₁/du
    if (i == 0) {
      d.dy_dx[0].setIdentity();
      d.dy_du[0].setZero();
    } else {
      const double h = rk4_point[i] * dt_;
      d.hk = d.k[i - 1] * h;
      state_->Jintegrate(x, d.hk, d.Jx, Argument::first);
      state_->Jintegrate(x, d.hk, d.Jdx, Argument::second);
      d.dy_dx[i] = d.Jx;
      d.dy_dx[i].noalias() += h * d.Jdx * d.dk_dx[i - 1];
      d.dy_du[i].noalias() = h * d.Jdx * d.dk_du[i - 1];
    }
    DifferentialActionData& s = *d.stage[i];
    differential_->calcDiff(s, d.y[i], u);
    // kᵢ = [vᵢ; aᵢ]: dkᵢ = [[0 I] dyᵢ; Fx dyᵢ + Fu du]
    d.dk_dx[i].topRows(nv) = d.dy_dx[i].bottomRows(nv);
    d.dk_dx[i].bottomRows(nv).noalias() = s.Fx * d.dy_dx[i];
    d.dk_du[i].topRows(nv) = d.dy_du[i].bottomRows(nv);
    d.dk_du[i].bottomRows(nv) = s.Fu;
    d.dk_du[i].bottomRows(nv).noalias() += s.Fx * d.dy_du[i];
    const double w = rk4_weight[i] * dt_ / 6.;
    sum_dk_dx += w * d.dk_dx[i];
    sum_dk_du += w * d.dk_du[i];
    // cost wᵢ ℓ(yᵢ(x, u), u), Gauss–Newton through dyᵢ
    const MatrixXd& Yx = d.dy_dx[i];
    const MatrixXd& Yu = d.dy_du[i];
    d.LxxYx.noalias() = s.Lxx * Yx;
    d.LxxYu = s.Lxu;
    d.LxxYu.noalias() += s.Lxx * Yu;  // ℓxx Yu + ℓxu
    d.Lx.noalias() += w * Yx.transpose() * s.Lx;
    d.Lu += w * s.Lu;
    d.Lu.noalias() += w * Yu.transpose() * s.Lx;
    d.Lxx.noalias() += w * Yx.transpose() * d.LxxYx;
    d.Lxu.noalias() += w * Yx.transpose() * d.LxxYu;
    d.Luu += w * s.Luu;
    d.Luu.noalias() += w * Yu.transpose() * d.LxxYu;
    d.Luu.noalias() += w * s.Lxu.transpose() * Yu;
  }
  state_->Jintegrate(x, d.dx, d.Jx, Argument::first);
  state_->Jintegrate(x, d.dx, d.Jdx, Argument::second);
  d.Fx = d.Jx;
  d.Fx.noalias() += d.Jdx * sum_dk_dx;
  d.Fu.noalias() = d.Jdx * sum_dk_du;
}

void IntegratedActionModelRK4::calc(ActionData& data, const VecRef& x) const {
  auto& d = static_cast<IntegratedActionDataRK4&>(data);
  differential_->calc(*d.stage[0], x);
  d.xnext = x;
  d.cost = d.stage[0]->cost;
}
void IntegratedActionModelRK4::calcDiff(ActionData& data, const VecRef& x) const {
  auto& d = static_cast<IntegratedActionDataRK4&>(data);
  differential_->calcDiff(*d.stage[0], x);
  d.Fx.setIdentity();
  d.Lx = d.stage[0]->Lx;
  d.Lxx = d.stage[0]->Lxx;
}

// ---------------------------------------------------------------- ShootingProblem
ShootingProblem::ShootingProblem(const VecRef& x0, std::vector<std::shared_ptr<ActionModel>> running,
                                 std::shared_ptr<ActionModel> terminal)
    : x0_(x0), running_(std::move(running)), terminal_(std::move(terminal)) {
  if (running_.empty()) throw std::invalid_argument("running_models is empty: a problem needs at least one node");
  if (!terminal_) throw std::invalid_argument("terminal_model is null");
  for (std::size_t i = 0; i < running_.size(); ++i)
    if (!running_[i]) throw std::invalid_argument("running_models[" + std::to_string(i) + "] is null");
  running_[0]->state()->check_state("x0", x0);
  for (std::size_t i = 0; i + 1 < running_.size(); ++i)
    if (!running_[i]->state()->compatible_with(*running_[i + 1]->state()))
      throw std::invalid_argument("running_models[" + std::to_string(i + 1) + "] has a different state than node " +
                                  std::to_string(i) + ": " + running_[i + 1]->state()->describe() + " vs " +
                                  running_[i]->state()->describe());
  if (!terminal_->state()->compatible_with(*running_.back()->state()))
    throw std::invalid_argument("terminal_model has a different state than the running models: " +
                                terminal_->state()->describe() + " vs " + running_.back()->state()->describe());
  for (const auto& m : running_) {
    running_data_.push_back(m->createData());
    m->fitConstraintData(*running_data_.back());
  }
  terminal_data_ = terminal_->createData();
  terminal_->fitConstraintData(*terminal_data_);
  collect_uses();
  std::vector<const void*> buffers{terminal_data_.get()};
  for (const auto& d : running_data_) buffers.push_back(d.get());
  advise_huge_pages(buffers);
}

void advise_huge_pages(const std::vector<const void*>& node_buffers) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  const char* env = std::getenv("LOCOMO_HUGE_PAGES");
  if ((env && std::string(env) == "0") || node_buffers.empty()) return;
  std::uintptr_t low = UINTPTR_MAX, high = 0;
  for (const void* p : node_buffers) {
    low = std::min(low, reinterpret_cast<std::uintptr_t>(p));
    high = std::max(high, reinterpret_cast<std::uintptr_t>(p));
  }
  high += (high - low) / node_buffers.size() + (std::uintptr_t(1) << 20);  // the last node's buffers
  constexpr std::uintptr_t huge = std::uintptr_t(1) << 21;  // 2 MB, aligned ranges only
  const std::uintptr_t brk = reinterpret_cast<std::uintptr_t>(sbrk(0));
  const std::uintptr_t begin = (low + huge - 1) & ~(huge - 1);
  const std::uintptr_t end = std::min(high, brk) & ~(huge - 1);
  if (!(begin < end) || brk < low) return;  // too small, or not in the brk heap
  void* start = reinterpret_cast<void*>(begin);
  if (madvise(start, end - begin, MADV_HUGEPAGE) != 0) return;
  constexpr int collapse = 25;  // MADV_COLLAPSE, missing from older headers
  madvise(start, end - begin, collapse);
#else
  (void)node_buffers;
#endif
}

void ShootingProblem::set_x0(const VecRef& x0) {
  check_idle("set x0");
  running_[0]->state()->check_state("x0", x0);
  x0_ = x0;
}

void ShootingProblem::set_nthreads(int n) {
  check_idle("set nthreads");
  constexpr int max_threads = 256;  // libgomp fails (or the process dies) far below absurd counts
  if (n < 1 || n > max_threads)
    throw std::invalid_argument("nthreads must be in [1, " + std::to_string(max_threads) + "], got " + std::to_string(n));
  nthreads_ = n;
}

ShootingProblem::Lock::Lock(const ShootingProblem& problem, const char* what) : problem_(problem) {
  bool expected = false;
  if (!problem_.busy_.compare_exchange_strong(expected, true, std::memory_order_acq_rel))
    throw std::runtime_error(std::string("can't ") + what + ": the problem is being solved or evaluated (another "
                             "thread); use one problem per solver and thread");
  // the nodes' constraints may have been set or extended since: their data and use counts follow
  try {
    for (std::size_t t = 0; t < problem_.T(); ++t) problem_.running_[t]->fitConstraintData(*problem_.running_data_[t]);
    problem_.terminal_->fitConstraintData(*problem_.terminal_data_);
    problem_.collect_uses();
  } catch (...) {
    problem_.busy_.store(false, std::memory_order_release);
    throw;
  }
  for (const UseCount* u : problem_.uses_) u->acquire();
}

ShootingProblem::Lock::~Lock() {
  for (const UseCount* u : problem_.uses_) u->release();
  problem_.busy_.store(false, std::memory_order_release);
}

void ShootingProblem::collect_uses() const {
  uses_.clear();
  for (const auto& m : running_) m->collect_uses(uses_);
  terminal_->collect_uses(uses_);
  std::sort(uses_.begin(), uses_.end());
  uses_.erase(std::unique(uses_.begin(), uses_.end()), uses_.end());
}

void ShootingProblem::check_idle(const char* what) const {
  if (busy()) throw std::runtime_error(std::string("can't ") + what + " while the problem is being solved or evaluated");
}

std::shared_ptr<ActionData> ShootingProblem::checked_node(const char* what, const std::shared_ptr<ActionModel>& model,
                                                          std::shared_ptr<ActionData> data) const {
  if (!model) throw std::invalid_argument(std::string(what) + ": model is None");
  const State& reference = *running_[0]->state();
  if (!reference.compatible_with(*model->state()))
    throw std::invalid_argument(std::string(what) + ": the model's state is " + model->state()->describe() +
                                ", the problem's " + reference.describe());
  if (data && !model->owns(*data))
    throw std::invalid_argument(std::string(what) + ": data was not created by this model (use model.createData())");
  if (!data) data = model->createData();
  model->fitConstraintData(*data);
  return data;
}

void ShootingProblem::update_model(std::size_t t, std::shared_ptr<ActionModel> model, std::shared_ptr<ActionData> data) {
  check_idle("update a model");
  if (t >= T()) throw std::invalid_argument("t must be < T = " + std::to_string(T()) + ", got " + std::to_string(t));
  if (!data && model == running_[t]) return;  // same model: keep its data
  running_data_[t] = checked_node("update_model", model, std::move(data));
  running_[t] = std::move(model);
  collect_uses();
  ++revision_;
}

void ShootingProblem::update_terminal_model(std::shared_ptr<ActionModel> model, std::shared_ptr<ActionData> data) {
  check_idle("update the terminal model");
  if (!data && model == terminal_) return;
  terminal_data_ = checked_node("update_terminal_model", model, std::move(data));
  terminal_ = std::move(model);
  collect_uses();
  ++revision_;
}

void ShootingProblem::circular_append(std::shared_ptr<ActionModel> model, std::shared_ptr<ActionData> data) {
  check_idle("append a node");
  if (!data && model && model->owns(*running_data_[0])) data = running_data_[0];  // cycling models: reuse
  data = checked_node("circular_append", model, std::move(data));
  std::rotate(running_.begin(), running_.begin() + 1, running_.end());
  std::rotate(running_data_.begin(), running_data_.begin() + 1, running_data_.end());
  running_.back() = std::move(model);
  running_data_.back() = std::move(data);
  collect_uses();
  ++revision_;
}

void ShootingProblem::check_trajectory(const std::vector<VectorXd>& xs, const std::vector<VectorXd>& us) const {
  check_size("xs (number of states)", long(xs.size()), long(T() + 1));
  check_size("us (number of controls)", long(us.size()), long(T()));
  for (std::size_t i = 0; i < T(); ++i) {
    running_[i]->state()->check_state("xs[" + std::to_string(i) + "]", xs[i]);
    check_vector("us[" + std::to_string(i) + "]", us[i], running_[i]->nu());
  }
  terminal_->state()->check_state("xs[" + std::to_string(T()) + "]", xs[T()]);
}

// One thread: a plain loop (an OpenMP region allocates its team even when it runs serially). On
// several, an exception of a node is kept and rethrown after the region (it may not leave it).
#define LOCOMO_FOR_NODES(n, body)                                            \
  if (nthreads_ == 1) {                                                      \
    for (long i = 0; i < (n); ++i) body;                                     \
  } else {                                                                   \
    ThreadExceptions errors;                                                 \
    _Pragma("omp parallel for num_threads(nthreads_) schedule(static)")      \
    for (long i = 0; i < (n); ++i) errors.run([&] { body; });                \
    errors.rethrow();                                                        \
  }

double ShootingProblem::calc(const std::vector<VectorXd>& xs, const std::vector<VectorXd>& us) {
  const long n = long(T());
  // a node's constraints right after its calc, on its thread (they may read its workspace)
  LOCOMO_FOR_NODES(n, {
    running_[i]->calc(*running_data_[i], xs[i], us[i]);
    if (running_[i]->constraints()) running_[i]->calcConstraints(*running_data_[i], xs[i], us[i]);
  });
  terminal_->calc(*terminal_data_, xs.back());
  if (terminal_->constraints()) terminal_->calcConstraints(*terminal_data_, xs.back());
  cost_ = terminal_data_->cost;
  for (long i = 0; i < n; ++i) cost_ += running_data_[i]->cost;
  return cost_;
}

void ShootingProblem::calcDiff(const std::vector<VectorXd>& xs, const std::vector<VectorXd>& us) {
  const long n = long(T());
  LOCOMO_FOR_NODES(n, {
    running_[i]->calcDiff(*running_data_[i], xs[i], us[i]);
    if (running_[i]->constraints()) running_[i]->calcConstraintsDiff(*running_data_[i], xs[i], us[i]);
  });
  terminal_->calcDiff(*terminal_data_, xs.back());
  if (terminal_->constraints()) terminal_->calcConstraintsDiff(*terminal_data_, xs.back());
}

double ShootingProblem::rollout(const std::vector<VectorXd>& us, std::vector<VectorXd>& xs) {
  xs.resize(T() + 1);
  xs[0] = x0_;
  cost_ = 0.;
  for (std::size_t i = 0; i < T(); ++i) {
    running_[i]->calc(*running_data_[i], xs[i], us[i]);
    xs[i + 1] = running_data_[i]->xnext;
    cost_ += running_data_[i]->cost;
  }
  terminal_->calc(*terminal_data_, xs.back());
  return cost_ += terminal_data_->cost;
}

std::vector<VectorXd> ShootingProblem::rollout(const std::vector<VectorXd>& us) {
  check_size("us (number of controls)", long(us.size()), long(T()));
  for (std::size_t i = 0; i < T(); ++i) check_vector("us[" + std::to_string(i) + "]", us[i], running_[i]->nu());
  std::vector<VectorXd> xs;
  rollout(us, xs);
  return xs;
}

std::vector<VectorXd> ShootingProblem::quasiStatic(const std::vector<VectorXd>& xs) {
  check_size("xs (number of states)", long(xs.size()), long(T()));
  std::vector<VectorXd> us(T());
  for (std::size_t i = 0; i < T(); ++i) {
    running_[i]->state()->check_state("xs[" + std::to_string(i) + "]", xs[i]);
    us[i] = VectorXd::Zero(running_[i]->nu());
    running_[i]->quasiStatic(*running_data_[i], us[i], xs[i]);
  }
  return us;
}

// ---------------------------------------------------------------- Unicycle
ActionModelUnicycle::ActionModelUnicycle(double dt, double wx, double wu)
    : ActionModel(std::make_shared<StateVector>(3), 2), dt_(dt), wx_(wx), wu_(wu) {
  if (!(dt > 0.)) throw std::invalid_argument("dt must be > 0, got " + std::to_string(dt));
}
void ActionModelUnicycle::calc(ActionData& d, const VecRef& x, const VecRef& u) const {
  const double c = std::cos(x[2]), s = std::sin(x[2]);
  d.xnext << x[0] + c * u[0] * dt_, x[1] + s * u[0] * dt_, x[2] + u[1] * dt_;
  d.cost = 0.5 * wx_ * wx_ * x.squaredNorm() + 0.5 * wu_ * wu_ * u.squaredNorm();
}
void ActionModelUnicycle::calcDiff(ActionData& d, const VecRef& x, const VecRef& u) const {
  const double c = std::cos(x[2]), s = std::sin(x[2]);
  d.Fx.setIdentity();
  d.Fx(0, 2) = -s * u[0] * dt_;
  d.Fx(1, 2) = c * u[0] * dt_;
  d.Fu.setZero();
  d.Fu(0, 0) = c * dt_;
  d.Fu(1, 0) = s * dt_;
  d.Fu(2, 1) = dt_;
  d.Lx = wx_ * wx_ * x;
  d.Lu = wu_ * wu_ * u;
  d.Lxx.setZero();
  d.Lxx.diagonal().setConstant(wx_ * wx_);
  d.Luu.setZero();
  d.Luu.diagonal().setConstant(wu_ * wu_);
  d.Lxu.setZero();
}
void ActionModelUnicycle::calc(ActionData& d, const VecRef& x) const {
  d.xnext = x;
  d.cost = 0.5 * wx_ * wx_ * x.squaredNorm();
}
void ActionModelUnicycle::calcDiff(ActionData& d, const VecRef& x) const {
  d.Fx.setIdentity();
  d.Lx = wx_ * wx_ * x;
  d.Lxx.setZero();
  d.Lxx.diagonal().setConstant(wx_ * wx_);
}

// ---------------------------------------------------------------- LQR
ActionModelLQR::ActionModelLQR(const MatRef& A, const MatRef& B, const MatRef& Q, const MatRef& R, const MatRef& N,
                               const VecRef& f, const VecRef& q, const VecRef& r)
    : ActionModel(std::make_shared<StateVector>(int(A.rows())), int(B.cols())), A_(A), B_(B), Q_(Q), R_(R), N_(N),
      f_(f), q_(q), r_(r) {
  const long nx = A.rows(), nu = B.cols();
  for (const auto& [name, M] : {std::pair<const char*, const MatRef*>{"A", &A}, {"B", &B}, {"Q", &Q}, {"R", &R}, {"N", &N}})
    check_finite(name, *M);
  check_finite("f", f), check_finite("q", q), check_finite("r", r);
  check_size("A columns", A.cols(), nx);
  check_size("B rows", B.rows(), nx);
  check_size("Q rows", Q.rows(), nx);
  check_size("Q columns", Q.cols(), nx);
  check_size("R rows", R.rows(), nu);
  check_size("R columns", R.cols(), nu);
  check_size("N rows", N.rows(), nx);
  check_size("N columns", N.cols(), nu);
  check_size("f", f.size(), nx);
  check_size("q", q.size(), nx);
  check_size("r", r.size(), nu);
}
std::shared_ptr<ActionModelLQR> ActionModelLQR::random(int nx, int nu, unsigned seed) {
  if (nx <= 0 || nu < 0) throw std::invalid_argument("LQR: nx must be > 0 and nu ≥ 0");
  std::mt19937 gen(seed);
  std::normal_distribution<double> n01(0., 1.);
  auto randn = [&](long r, long c) {
    MatrixXd M(r, c);
    for (long i = 0; i < r; ++i)
      for (long j = 0; j < c; ++j) M(i, j) = n01(gen);
    return M;
  };
  // spectral radius ≈ 0.8 + 0.1 (circular law): stable, so rollouts do not amplify round-off
  MatrixXd A = 0.8 * MatrixXd::Identity(nx, nx) + (0.1 / std::sqrt(double(nx))) * randn(nx, nx);
  MatrixXd B = randn(nx, nu);
  MatrixXd L = randn(nx, nx), Lr = randn(nu, nu);
  MatrixXd Q = L * L.transpose() / nx + MatrixXd::Identity(nx, nx);
  MatrixXd R = Lr * Lr.transpose() / std::max(nu, 1) + MatrixXd::Identity(nu, nu);
  MatrixXd N = 0.1 * randn(nx, nu);
  VectorXd f = 0.1 * randn(nx, 1), q = randn(nx, 1), r = randn(nu, 1);
  return std::make_shared<ActionModelLQR>(A, B, Q, R, N, f, q, r);
}
void ActionModelLQR::calc(ActionData& d, const VecRef& x, const VecRef& u) const {
  d.xnext.noalias() = A_ * x;
  d.xnext.noalias() += B_ * u;
  d.xnext += f_;
  // Lx, Lu serve as scratch (calcDiff overwrites them): no temporaries, no allocation
  d.Lx.noalias() = Q_ * x;
  d.Lu.noalias() = R_ * u;
  d.cost = 0.5 * x.dot(d.Lx) + 0.5 * u.dot(d.Lu) + q_.dot(x) + r_.dot(u);
  d.Lx.noalias() = N_ * u;
  d.cost += x.dot(d.Lx);
}
void ActionModelLQR::calcDiff(ActionData& d, const VecRef& x, const VecRef& u) const {
  d.Fx = A_;
  d.Fu = B_;
  d.Lx = q_;
  d.Lx.noalias() += Q_ * x;
  d.Lx.noalias() += N_ * u;
  d.Lu = r_;
  d.Lu.noalias() += R_ * u;
  d.Lu.noalias() += N_.transpose() * x;
  d.Lxx = Q_;
  d.Luu = R_;
  d.Lxu = N_;
}
void ActionModelLQR::calc(ActionData& d, const VecRef& x) const {
  d.xnext = x;
  d.Lx.noalias() = Q_ * x;  // scratch
  d.cost = 0.5 * x.dot(d.Lx) + q_.dot(x);
}
void ActionModelLQR::calcDiff(ActionData& d, const VecRef& x) const {
  d.Fx.setIdentity();
  d.Lx = q_;
  d.Lx.noalias() += Q_ * x;
  d.Lxx = Q_;
}

// ---------------------------------------------------------------- Cart-pole
DifferentialActionModelCartpole::DifferentialActionModelCartpole(std::shared_ptr<CostSum> costs, double mc, double mp,
                                                                 double l, double g)
    : DifferentialActionModel(std::make_shared<StateVector>(4), 1, std::move(costs)), mc_(mc), mp_(mp), l_(l), g_(g) {
  if (!(mc > 0.) || !(mp > 0.) || !(l > 0.)) throw std::invalid_argument("cart-pole: masses and length must be > 0");
}

std::shared_ptr<DifferentialActionModelCartpole> DifferentialActionModelCartpole::withDefaultCosts(const VecRef& target,
                                                                                                   bool terminal) {
  auto state = std::make_shared<StateVector>(4);
  auto costs = std::make_shared<CostSum>(state, 1);
  VectorXd w(4);
  w << 1., 10., 0.1, 0.1;
  costs->add("state", std::make_shared<ResidualState>(state, target, 1), terminal ? 100. : 1.,
             std::make_shared<ActivationWeightedQuadratic>(w));
  if (!terminal) costs->add("control", std::make_shared<ResidualControl>(state, VectorXd::Zero(1)), 0.1);
  return std::make_shared<DifferentialActionModelCartpole>(costs);
}

void DifferentialActionModelCartpole::calcDynamics(DifferentialActionData& d, const VecRef& x, const VecRef& u) const {
  const double s = std::sin(x[1]), c = std::cos(x[1]), w = x[3], f = u[0];
  const double mu = mc_ + mp_ * s * s;
  d.xout[0] = (f + mp_ * s * (l_ * w * w + g_ * c)) / mu;
  d.xout[1] = -(f * c + mp_ * l_ * w * w * s * c + (mc_ + mp_) * g_ * s) / (l_ * mu);
}

void DifferentialActionModelCartpole::calcDynamicsDiff(DifferentialActionData& d, const VecRef& x, const VecRef& u) const {
  const double s = std::sin(x[1]), c = std::cos(x[1]), w = x[3], f = u[0];
  const double mu = mc_ + mp_ * s * s, dmu = 2. * mp_ * s * c;
  const double n1 = f + mp_ * s * (l_ * w * w + g_ * c);
  const double n2 = -(f * c + mp_ * l_ * w * w * s * c + (mc_ + mp_) * g_ * s);
  const double dn1_dth = mp_ * (l_ * w * w * c + g_ * (c * c - s * s));
  const double dn2_dth = -(-f * s + mp_ * l_ * w * w * (c * c - s * s) + (mc_ + mp_) * g_ * c);
  d.Fx.setZero();
  // quotient rule on n / μ(θ)
  d.Fx(0, 1) = (dn1_dth * mu - n1 * dmu) / (mu * mu);
  d.Fx(0, 3) = 2. * mp_ * s * l_ * w / mu;
  d.Fx(1, 1) = (dn2_dth * mu - n2 * dmu) / (l_ * mu * mu);
  d.Fx(1, 3) = -2. * mp_ * l_ * w * s * c / (l_ * mu);
  d.Fu(0, 0) = 1. / mu;
  d.Fu(1, 0) = -c / (l_ * mu);
}

}  // namespace locomo
