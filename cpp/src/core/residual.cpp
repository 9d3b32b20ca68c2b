// Residuals of the state and of the control.
#include "locomo/core/residual.hpp"

namespace locomo {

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

}  // namespace locomo
