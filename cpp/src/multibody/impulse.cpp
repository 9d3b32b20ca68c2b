// Impulse constraints and impulse dynamics (velocity jumps at contact switches).
#include <limits>
#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/cholesky.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames-derivatives.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics-derivatives.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/spatial.hpp>

#include "constraint_kkt.hpp"
#include "locomo/multibody/impulse.hpp"

namespace locomo {

// ---------------------------------------------------------------- impulse constraints
ImpulseModel::ImpulseModel(std::shared_ptr<StateMultibody> state, const std::string& frame, int dimension,
                           pinocchio::ReferenceFrame reference_frame)
    : FrameConstraintModel(std::move(state), frame, dimension, -1, reference_frame, "impulse") {}

void ImpulseModel::calc(FrameConstraintData& d, pinocchio::Data& pin, MatOut Jc) const {
  pinocchio::getFrameJacobian(state_->model(), pin, frame_id_, pinocchio::LOCAL, d.fJf);
  if (reference_frame_ == pinocchio::LOCAL)
    Jc = d.fJf.topRows(dimension_);
  else
    rotate_rows(pin, d.fJf.topRows(dimension_), Jc);
}

void ImpulseModel::calcDiff(FrameConstraintData& d, pinocchio::Data& pin, MatOut dvel_dq) const {
  pinocchio::getFrameVelocityDerivatives(state_->model(), pin, frame_id_, pinocchio::LOCAL, d.v_dq, d.a_da);
  if (reference_frame_ == pinocchio::LOCAL) {
    dvel_dq = d.v_dq.topRows(dimension_);
  } else {
    // h = X (J w): the LOCAL velocity at w rotated, ∂X adds −[R v]× R Jω
    d.c_local = pinocchio::getFrameVelocity(state_->model(), pin, frame_id_, pinocchio::LOCAL).toVector();
    rotate_derivative(d, pin, d.v_dq.topRows(dimension_), dvel_dq);
  }
}

// ---------------------------------------------------------------- impulse dynamics
ActionDataImpulseFwdDynamics::ActionDataImpulseFwdDynamics(const ActionModelImpulseFwdDynamics& m)
    : ActionData(m), com(Eigen::Vector3d::Zero()), vcom(com), acom(com),
      kkt(m.state()->nv(), m.impulses()->nc_total(), m.state()->ndx() + m.impulses()->nc_total()),
      zero_nv(VectorXd::Zero(m.state()->nv())),
      dv(VectorXd::Zero(m.state()->nv())), w(VectorXd::Zero(m.state()->nv())), tau(VectorXd::Zero(m.state()->nv())),
      dtau_du(MatrixXd::Zero(m.state()->nv(), 0)) {
  kkt.fext.assign(m.multibody_state()->model().njoints, pinocchio::Force::Zero());
  init_constraint_data(*m.impulses(), m.state()->ndx(), 0, constraint_datas, contacts);
  multibody.tau = &tau;
  multibody.dtau_du = &dtau_du;
  multibody.contacts = &contacts;
  if (m.costs()) costs = m.costs()->createData(&multibody);
}

ActionModelImpulseFwdDynamics::ActionModelImpulseFwdDynamics(std::shared_ptr<StateMultibody> state,
                                                             std::shared_ptr<ImpulseSet> impulses,
                                                             std::shared_ptr<CostSum> costs, double restitution,
                                                             double damping)
    : ActionModel(state, 0), mstate_(std::move(state)), impulses_(std::move(impulses)), costs_(std::move(costs)),
      restitution_(restitution), damping_(damping), u_none_(VectorXd::Zero(0)) {
  if (!mstate_) throw std::invalid_argument("impulse dynamics: state is null");
  if (!impulses_) throw std::invalid_argument("impulse dynamics: impulses is null (use an empty ImpulseSet)");
  mstate_->check_compatible("impulse dynamics: the impulse set", *impulses_->state());
  if (costs_) {
    mstate_->check_compatible("impulse dynamics: the costs", *costs_->state());
    check_size("costs nu (impulse nodes have no control)", costs_->nu(), 0);
  }
  check_nonnegative("damping", damping);
  impulses_->check_distinct_frames(damping);
  if (!std::isfinite(restitution) || restitution < 0. || restitution > 1.)
    throw std::invalid_argument("restitution must be in [0, 1], got " + std::to_string(restitution));
  model_no_gravity_ = mstate_->model();
  model_no_gravity_.gravity.setZero();
  impulses_->freeze();
}

std::shared_ptr<ActionData> ActionModelImpulseFwdDynamics::createData() const {
  return std::make_shared<ActionDataImpulseFwdDynamics>(*this);
}

DataCollector* ActionModelImpulseFwdDynamics::constraint_shared(ActionData& data) const {
  return &static_cast<ActionDataImpulseFwdDynamics&>(data).multibody;
}

void ActionModelImpulseFwdDynamics::quasiStatic(ActionData&, VecOut, const VecRef& x, int, double) const {
  state_->check_state("x", x);
}

void ActionModelImpulseFwdDynamics::calcImpulse(ActionDataImpulseFwdDynamics& d, const VecRef& x) const {
  auto& pin = take_pinocchio(d.workspace, *mstate_);
  d.multibody.pinocchio = &pin;
  auto& k = d.kkt;
  const auto& model = mstate_->model();
  const int nq = mstate_->nq(), nv = mstate_->nv();
  const auto q = x.head(nq);
  const auto v = x.tail(nv);

  pinocchio::crba(model, pin, q, pinocchio::Convention::WORLD);
  pinocchio::forwardKinematics(model, pin, q, v, d.zero_nv);
  pinocchio::updateFramePlacements(model, pin);
  pinocchio::centerOfMass(model, pin, pinocchio::ACCELERATION, false);
  keep_com(pin, d);
  int row = 0;
  const auto& entries = impulses_->entries();
  for (std::size_t i = 0; i < entries.size(); ++i) {
    if (!entries[i].active) continue;
    const int dim = entries[i].model->dimension();
    entries[i].model->calc(d.constraint_datas[i], pin, k.Jc.middleRows(row, dim));
    row += dim;
  }
  k.nc = row;

  // Λ = −(1 + e)(Jc M⁻¹ Jcᵀ + ρ I)⁻¹ Jc v⁻,  v⁺ = v⁻ + M⁻¹ Jcᵀ Λ
  d.xnext.head(nq) = q;
  auto vnext = d.xnext.tail(nv);
  if (!factorize_kkt(model, pin, k, damping_)) {
    set_constraints_nan(k, vnext);
  } else {
    vnext = v;
    if (k.nc > 0) {
      auto lambda = k.lambda.head(k.nc);
      lambda.noalias() = -(1. + restitution_) * (k.Jc.topRows(k.nc) * v);
      schur_solve_in_place(k, lambda);
      k.z.noalias() = k.W.leftCols(k.nc) * lambda;  // M⁻¹ Jcᵀ Λ = Rᵀ W Λ (factorize_kkt)
      d.dv.noalias() = k.Minv_factor.transpose() * k.z;
      vnext += d.dv;
    }
  }
  scatter_forces(*impulses_, k, d.contacts, false, mstate_->ndx(), 0);
  joint_forces(*impulses_, pin, k);  // Λ as joint forces, with the frames of this calc
}

void ActionModelImpulseFwdDynamics::calcImpulseDiff(ActionDataImpulseFwdDynamics& d, const VecRef& x) const {
  auto& pin = take_pinocchio(d.workspace, *mstate_);
  d.multibody.pinocchio = &pin;
  auto& k = d.kkt;
  const auto& model = mstate_->model();
  const int nq = mstate_->nq(), nv = mstate_->nv();
  const int nc = k.nc;
  const auto q = x.head(nq);
  const auto v = x.tail(nv);
  const auto vnext = d.xnext.tail(nv);
  const double e = restitution_;

  // ∂(Jc(q) w)/∂q with w = v⁺ + e v⁻ (velocity constraint at fixed v⁺, v⁻)
  d.w = vnext + e * v;
  pinocchio::computeForwardKinematicsDerivatives(model, pin, q, d.w, d.zero_nv);
  pinocchio::updateFramePlacements(model, pin);
  int row = 0;
  const auto& entries = impulses_->entries();
  for (std::size_t i = 0; i < entries.size(); ++i) {
    if (!entries[i].active) continue;
    const int dim = entries[i].model->dimension();
    entries[i].model->calcDiff(d.constraint_datas[i], pin, k.dconstraint_dx.block(row, 0, dim, nv));
    row += dim;
  }
  // ∂(M(q) Δv − Jcᵀ Λ)/∂q = ∂RNEA(q, 0, Δv, Λ)/∂q without gravity
  d.dv = vnext - v;
  pinocchio::computeRNEADerivatives(model_no_gravity_, pin, q, d.zero_nv, d.dv, k.fext, k.dtau_dx.leftCols(nv),
                                    k.dtau_dx.rightCols(nv), pin.M);
  add_force_derivatives(*impulses_, d.constraint_datas, pin, k);

  d.Fx.setZero();
  d.Fx.topLeftCorner(nv, nv).setIdentity();
  if (!k.solved) {
    d.Fx.bottomRows(nv).setConstant(std::numeric_limits<double>::quiet_NaN());
    k.dlambda.setConstant(std::numeric_limits<double>::quiet_NaN());
  } else {
    // q: Y = −M⁻¹ ∂RNEA/∂q, ∂Λ = −S⁻¹(∂(Jc w)/∂q + Jc Y), ∂v⁺ = Y + M⁻¹Jcᵀ ∂Λ
    // v⁻: ∂Λ = −(1 + e) S⁻¹ Jc, ∂v⁺ = I + M⁻¹Jcᵀ ∂Λ
    // through calc's factor (same q): M⁻¹ = Rᵀ R, M⁻¹ Jcᵀ = Rᵀ W
    k.Minv.noalias() = k.Minv_factor.transpose() * k.Minv_factor;
    auto Y = k.rhs.leftCols(nv);
    Y.noalias() = -k.Minv * k.dtau_dx.leftCols(nv);
    auto MinvJt = k.rhs.middleCols(nv, nc);
    MinvJt.noalias() = k.Minv_factor.transpose() * k.W.leftCols(nc);
    auto dvnext_dq = d.Fx.bottomLeftCorner(nv, nv);
    auto dvnext_dv = d.Fx.bottomRightCorner(nv, nv);
    dvnext_dq = Y;
    dvnext_dv.setIdentity();
    if (nc > 0) {
      auto dl = k.active_dlambda(2 * nv);
      dl.leftCols(nv) = -k.dconstraint_dx.block(0, 0, nc, nv);
      dl.leftCols(nv).noalias() -= k.Jc.topRows(nc) * Y;
      dl.rightCols(nv) = -(1. + e) * k.Jc.topRows(nc);
      schur_solve_in_place(k, dl);
      dvnext_dq.noalias() += MinvJt * dl.leftCols(nv);
      dvnext_dv.noalias() += MinvJt * dl.rightCols(nv);
    }
  }
  scatter_forces(*impulses_, k, d.contacts, true, mstate_->ndx(), 0);
  // shared data for the residuals: kinematics and their derivatives at the node state (q, v⁻, 0)
  pinocchio::computeForwardKinematicsDerivatives(model, pin, q, v, d.zero_nv);
  pinocchio::jacobianCenterOfMass(model, pin, false);
}

void ActionModelImpulseFwdDynamics::calc(ActionData& data, const VecRef& x, const VecRef&) const {
  calc(data, x);
}

void ActionModelImpulseFwdDynamics::calcDiff(ActionData& data, const VecRef& x, const VecRef&) const {
  calcDiff(data, x);
}

void ActionModelImpulseFwdDynamics::calc(ActionData& data, const VecRef& x) const {
  auto& d = static_cast<ActionDataImpulseFwdDynamics&>(data);
  calcImpulse(d, x);
  d.cost = 0.;
  if (costs_) {
    costs_->calc(*d.costs, x, u_none_);
    d.cost = d.costs->cost;
  }
}

void ActionModelImpulseFwdDynamics::calcDiff(ActionData& data, const VecRef& x) const {
  auto& d = static_cast<ActionDataImpulseFwdDynamics&>(data);
  calcImpulseDiff(d, x);
  if (costs_) {
    costs_->calcDiff(*d.costs, x, u_none_, {d.Lx, d.Lu, d.Lxx, d.Lxu, d.Luu});
  }
}

}  // namespace locomo
