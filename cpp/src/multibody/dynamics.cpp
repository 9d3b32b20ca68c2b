// Free and contact forward dynamics (the KKT system of the contacts: constraint_kkt.hpp).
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
#include "locomo/multibody/dynamics.hpp"

namespace locomo {

namespace {

/// Local joint accelerations (data.a) at (q, v, a) from those at (q, v, 0) (data.a, the drifts) and the
/// world joint Jacobians: the part due to a is Σ_support J_j a_j in the world frame.
void add_joint_accelerations(const pinocchio::Model& model, pinocchio::Data& pin, const VectorXd& a,
                             std::vector<pinocchio::Motion>& dacc) {
  dacc[0].setZero();
  for (pinocchio::JointIndex i = 1; i < pinocchio::JointIndex(model.njoints); ++i) {
    const int iv = model.joints[i].idx_v(), n = model.joints[i].nv();
    dacc[i] = dacc[model.parents[i]];
    dacc[i].toVector().noalias() += pin.J.middleCols(iv, n) * a.segment(iv, n);
    pin.a[i] += pin.oMi[i].actInv(dacc[i]);
  }
}

/// data.a from data.a_gf (accelerations biased by −gravity, as RNEA / ABA leave them) and oMi.
void remove_gravity_bias(const pinocchio::Model& model, pinocchio::Data& pin) {
  for (pinocchio::JointIndex i = 1; i < pinocchio::JointIndex(model.njoints); ++i) {
    pin.a[i] = pin.a_gf[i];
    pin.a[i].linear().noalias() += pin.oMi[i].rotation().transpose() * model.gravity.linear();
  }
}

/// oMf of the set's active frames (all that its constraints and their forces read).
template <class Set>
void update_constraint_frames(const Set& set, const pinocchio::Model& model, pinocchio::Data& pin) {
  for (const auto& e : set.entries())
    if (e.active) pinocchio::updateFramePlacement(model, pin, e.model->frame_id());
}

}  // namespace

// ---------------------------------------------------------------- free forward dynamics
DifferentialActionDataFreeFwdDynamics::DifferentialActionDataFreeFwdDynamics(
    const DifferentialActionModelFreeFwdDynamics& m)
    : DifferentialActionData(m), com(Eigen::Vector3d::Zero()), vcom(com), acom(com),
      Minv(MatrixXd::Zero(m.state()->nv(), m.state()->nv())), tau(VectorXd::Zero(m.state()->nv())),
      dtau_du(m.actuation()->selection()) {
  multibody.tau = &tau;
  multibody.dtau_du = &dtau_du;
}

DifferentialActionModelFreeFwdDynamics::DifferentialActionModelFreeFwdDynamics(std::shared_ptr<StateMultibody> state,
                                                                               std::shared_ptr<Actuation> actuation,
                                                                               std::shared_ptr<CostSum> costs)
    : DifferentialActionModel(state, actuation ? actuation->nu() : 0, std::move(costs)), mstate_(std::move(state)),
      actuation_(std::move(actuation)) {
  if (!actuation_) throw std::invalid_argument("free dynamics: actuation is null");
  mstate_->check_compatible("free dynamics: the actuation", *actuation_->state());
}

std::shared_ptr<DifferentialActionData> DifferentialActionModelFreeFwdDynamics::createData() const {
  auto d = std::make_shared<DifferentialActionDataFreeFwdDynamics>(*this);
  attachCostData(*d);
  return d;
}

DataCollector* DifferentialActionModelFreeFwdDynamics::shared(DifferentialActionData& data) const {
  return &static_cast<DifferentialActionDataFreeFwdDynamics&>(data).multibody;
}

void DifferentialActionModelFreeFwdDynamics::calcDynamics(DifferentialActionData& data, const VecRef& x,
                                                          const VecRef& u) const {
  auto& d = static_cast<DifferentialActionDataFreeFwdDynamics&>(data);
  auto& pin = take_pinocchio(d.workspace, *mstate_);
  d.multibody.pinocchio = &pin;
  const auto& model = mstate_->model();
  const int nq = mstate_->nq(), nv = mstate_->nv();
  const auto q = x.head(nq);
  const auto v = x.tail(nv);
  actuation_->calc(d.tau, u);
  pinocchio::aba(model, pin, q, v, d.tau);
  d.xout = pin.ddq;
  // shared data for the residuals: kinematics at (q, v, a) (ABA leaves liMi, v and a_gf), frames, CoM
  pinocchio::updateGlobalPlacements(model, pin);
  remove_gravity_bias(model, pin);
  pinocchio::updateFramePlacements(model, pin);
  pinocchio::centerOfMass(model, pin, pinocchio::ACCELERATION, false);
  keep_com(pin, d);
}

void DifferentialActionModelFreeFwdDynamics::calcDynamicsDiff(DifferentialActionData& data, const VecRef& x,
                                                              const VecRef&) const {
  auto& d = static_cast<DifferentialActionDataFreeFwdDynamics&>(data);
  auto& pin = take_pinocchio(d.workspace, *mstate_);
  d.multibody.pinocchio = &pin;
  const auto& model = mstate_->model();
  const int nq = mstate_->nq(), nv = mstate_->nv();
  const auto q = x.head(nq);
  const auto v = x.tail(nv);
  // ∂a/∂q, ∂a/∂v and M⁻¹ (Carpentier & Mansard 2018); ∂a/∂u = M⁻¹ S
  pinocchio::computeABADerivatives(model, pin, q, v, d.tau, d.Fx.leftCols(nv), d.Fx.rightCols(nv), d.Minv);
  if (actuation_->selects_last_joints())
    d.Fu = d.Minv.rightCols(nu_);  // S = [0; I]
  else
    d.Fu.noalias() = d.Minv * d.dtau_du;
  // shared data for the residuals (data.hpp): ABA's derivatives leave oMi, the world velocities and
  // accelerations at (q, v, a), the joint Jacobians and the kinematic derivatives; the local velocities
  // and accelerations from them, the CoM and its Jacobian
  for (pinocchio::JointIndex i = 1; i < pinocchio::JointIndex(model.njoints); ++i) {
    pin.v[i] = pin.oMi[i].actInv(pin.ov[i]);
    pin.a[i] = pin.oMi[i].actInv(pin.oa[i]);
  }
  pinocchio::jacobianCenterOfMass(model, pin, false);
}

// ---------------------------------------------------------------- contact forward dynamics
ConstraintKKTData::ConstraintKKTData(int nv, int nc_total, int ncols)
    : Jc(MatrixXd::Zero(nc_total, nv)), W(MatrixXd::Zero(nv, nc_total)), Minv_factor(MatrixXd::Zero(nv, nv)),
      z(VectorXd::Zero(nv)),
      schur(MatrixXd::Zero(nc_total, nc_total)), drift(VectorXd::Zero(nc_total)), lambda(VectorXd::Zero(nc_total)),
      dconstraint_dx(MatrixXd::Zero(nc_total, 2 * nv)), rhs(MatrixXd::Zero(nv, ncols)), Minv(MatrixXd::Zero(nv, nv)),
      Sinv(MatrixXd::Zero(nc_total, nc_total)), schur_factor_inv(MatrixXd::Zero(nc_total, nc_total)),
      SinvJc(MatrixXd::Zero(nc_total, nv)), dlambda(MatrixXd::Zero(nc_total, ncols)),
      dtau_dx(MatrixXd::Zero(nv, 2 * nv)) {}

DifferentialActionDataContactFwdDynamics::DifferentialActionDataContactFwdDynamics(
    const DifferentialActionModelContactFwdDynamics& m)
    : DifferentialActionData(m), com(Eigen::Vector3d::Zero()), vcom(com), acom(com),
      tau(VectorXd::Zero(m.state()->nv())), dtau_du(m.actuation()->selection()),
      kkt(m.state()->nv(), m.contacts()->nc_total(), m.state()->ndx() + m.nu() + m.contacts()->nc_total()),
      joint_dacc(m.multibody_state()->model().njoints, pinocchio::Motion::Zero()) {
  kkt.fext.assign(m.multibody_state()->model().njoints, pinocchio::Force::Zero());
  init_constraint_data(*m.contacts(), m.state()->ndx(), m.nu(), constraint_datas, contacts);
  multibody.tau = &tau;
  multibody.dtau_du = &dtau_du;
  multibody.contacts = &contacts;
}

DifferentialActionModelContactFwdDynamics::DifferentialActionModelContactFwdDynamics(
    std::shared_ptr<StateMultibody> state, std::shared_ptr<Actuation> actuation, std::shared_ptr<ContactSet> contacts,
    std::shared_ptr<CostSum> costs, double damping)
    : DifferentialActionModel(state, actuation ? actuation->nu() : 0, std::move(costs)), mstate_(std::move(state)),
      actuation_(std::move(actuation)), contacts_(std::move(contacts)), damping_(damping) {
  if (!actuation_) throw std::invalid_argument("contact dynamics: actuation is null");
  if (!contacts_) throw std::invalid_argument("contact dynamics: contacts is null (use an empty ContactSet)");
  mstate_->check_compatible("contact dynamics: the actuation", *actuation_->state());
  mstate_->check_compatible("contact dynamics: the contact set", *contacts_->state());
  if (contacts_->nu() >= 0) check_size("contact set nu", contacts_->nu(), nu_);
  for (const auto& e : contacts_->entries())
    if (e.model->nu() >= 0) check_size("contact '" + e.name + "' nu", e.model->nu(), nu_);
  check_nonnegative("damping", damping);
  contacts_->check_distinct_frames(damping);
  contacts_->freeze();
}

std::shared_ptr<DifferentialActionData> DifferentialActionModelContactFwdDynamics::createData() const {
  auto d = std::make_shared<DifferentialActionDataContactFwdDynamics>(*this);
  attachCostData(*d);
  return d;
}

DataCollector* DifferentialActionModelContactFwdDynamics::shared(DifferentialActionData& data) const {
  return &static_cast<DifferentialActionDataContactFwdDynamics&>(data).multibody;
}

void DifferentialActionModelContactFwdDynamics::calcDynamics(DifferentialActionData& data, const VecRef& x,
                                                             const VecRef& u) const {
  auto& d = static_cast<DifferentialActionDataContactFwdDynamics&>(data);
  auto& pin = take_pinocchio(d.workspace, *mstate_);
  d.multibody.pinocchio = &pin;
  auto& k = d.kkt;
  const auto& model = mstate_->model();
  const int nq = mstate_->nq(), nv = mstate_->nv();
  const auto q = x.head(nq);
  const auto v = x.tail(nv);
  actuation_->calc(d.tau, u);

  // b(q, v) (leaves v and the drift accelerations biased by gravity), M(q), oMi and the joint Jacobians
  pinocchio::nonLinearEffects(model, pin, q, v);
  pinocchio::crba(model, pin, q, pinocchio::Convention::WORLD);
  remove_gravity_bias(model, pin);  // data.a: accelerations at a = 0, for the drifts J̇c v
  update_constraint_frames(*contacts_, model, pin);
  int row = 0;
  const auto& entries = contacts_->entries();
  for (std::size_t i = 0; i < entries.size(); ++i) {
    if (!entries[i].active) continue;
    const int dim = entries[i].model->dimension();
    entries[i].model->calc(d.constraint_datas[i], pin, k.Jc.middleRows(row, dim), k.drift.segment(row, dim));
    row += dim;
  }
  k.nc = row;

  // eq. 3.15 through the Schur complement: λ = −(Jc M⁻¹ Jcᵀ + ρ I)⁻¹ (a0 + Jc M⁻¹ (τ − b)),
  // a = M⁻¹(τ − b + Jcᵀ λ). With M⁻¹ = Rᵀ R and W = R Jcᵀ (factorize_kkt): z = R (τ − b),
  // λ = −S⁻¹ (a0 + Wᵀ z), a = Rᵀ (z + W λ): dense products with the factor instead of sparse solves.
  if (!factorize_kkt(model, pin, k, damping_)) {
    set_constraints_nan(k, d.xout);
  } else {
    d.xout = d.tau - pin.nle;
    k.z.noalias() = k.Minv_factor * d.xout;
    if (k.nc > 0) {
      const auto W = k.W.leftCols(k.nc);
      auto lambda = k.lambda.head(k.nc);
      lambda = -k.drift.head(k.nc);
      lambda.noalias() -= W.transpose() * k.z;
      schur_solve_in_place(k, lambda);
      k.z.noalias() += W * lambda;
    }
    d.xout.noalias() = k.Minv_factor.transpose() * k.z;
  }
  scatter_forces(*contacts_, k, d.contacts, false, mstate_->ndx(), nu_);

  // shared data for the residuals: kinematics at (q, v, a), frames, CoM
  add_joint_accelerations(model, pin, d.xout, d.joint_dacc);
  pinocchio::centerOfMass(model, pin, pinocchio::ACCELERATION, false);
  keep_com(pin, d);
  joint_forces(*contacts_, pin, k);  // λ as joint forces, with the frames of this calc
}

void DifferentialActionModelContactFwdDynamics::calcDynamicsDiff(DifferentialActionData& data, const VecRef& x,
                                                                 const VecRef&) const {
  auto& d = static_cast<DifferentialActionDataContactFwdDynamics&>(data);
  auto& pin = take_pinocchio(d.workspace, *mstate_);
  d.multibody.pinocchio = &pin;
  auto& k = d.kkt;
  const auto& model = mstate_->model();
  const int nq = mstate_->nq(), nv = mstate_->nv(), ndx = mstate_->ndx();
  const int nc = k.nc;
  const auto q = x.head(nq);
  const auto v = x.tail(nv);

  // ∂/∂x of RNEA(q, v, a, fext = λ) = M a + b − Jcᵀ λ at fixed a, λ (Carpentier & Mansard 2018); it
  // also leaves the kinematics at (q, v, a) and the joint Jacobians for the residuals, with the frames
  pinocchio::computeRNEADerivatives(model, pin, q, v, d.xout, k.fext, k.dtau_dx.leftCols(nv),
                                    k.dtau_dx.rightCols(nv), pin.M);
  update_constraint_frames(*contacts_, model, pin);
  add_force_derivatives(*contacts_, d.constraint_datas, pin, k);
  int row = 0;
  const auto& entries = contacts_->entries();
  for (std::size_t i = 0; i < entries.size(); ++i) {
    if (!entries[i].active) continue;
    const int dim = entries[i].model->dimension();
    entries[i].model->calcDiff(d.constraint_datas[i], pin, k.dconstraint_dx.middleRows(row, dim));
    row += dim;
  }

  if (!k.solved) {
    d.Fx.setConstant(std::numeric_limits<double>::quiet_NaN());
    d.Fu.setConstant(std::numeric_limits<double>::quiet_NaN());
    k.dlambda.setConstant(std::numeric_limits<double>::quiet_NaN());
  } else {
    // eq. 3.16: [M −Jcᵀ; Jc ρI] [∂a; ∂λ] = [S ∂u − ∂RNEA/∂x; −∂(Jc a + a0)/∂x]
    //   Y = M⁻¹ [−∂RNEA/∂q, −∂RNEA/∂v, S],  ∂λ = −(Jc M⁻¹ Jcᵀ + ρ I)⁻¹ ([∂(Jc a + a0)/∂x, 0] + Jc Y),
    //   ∂a = Y + M⁻¹ Jcᵀ ∂λ
    // All through explicit inverses, which turn the many right-hand sides into plain products:
    // M⁻¹ = Rᵀ R from calc's factor R = D^-1/2 U⁻¹ (same q), S⁻¹ from calc's Cholesky factor of S.
    const int ny = ndx + nu_;
    k.Minv.noalias() = k.Minv_factor.transpose() * k.Minv_factor;
    auto Y = k.rhs.leftCols(ny);
    Y.leftCols(ndx).noalias() = -k.Minv * k.dtau_dx;
    if (actuation_->selects_last_joints())
      Y.rightCols(nu_) = k.Minv.rightCols(nu_);  // S = [0; I]
    else
      Y.rightCols(nu_).noalias() = k.Minv * d.dtau_du;
    if (nc > 0) {
      const auto Jc = k.Jc.topRows(nc);
      auto MinvJt = k.rhs.middleCols(ny, nc);
      MinvJt.noalias() = k.Minv * Jc.transpose();
      auto Sinv = k.contiguous(k.Sinv, nc, nc);  // from calc's factor S = L Lᵀ
      inverse_from_cholesky(k.schur.topLeftCorner(nc, nc), k.contiguous(k.schur_factor_inv, nc, nc), Sinv);
      auto SinvJc = k.contiguous(k.SinvJc, nc, nv);
      SinvJc.noalias() = Sinv * Jc;
      auto dl = k.active_dlambda(ny);
      dl.leftCols(ndx).noalias() = -Sinv * k.dconstraint_dx.topRows(nc);
      dl.rightCols(nu_).setZero();
      dl.noalias() -= SinvJc * Y;
      Y.noalias() += MinvJt * dl;  // [∂a/∂x, ∂a/∂u]
    }
    d.Fx = Y.leftCols(ndx);
    d.Fu = Y.rightCols(nu_);
  }
  scatter_forces(*contacts_, k, d.contacts, true, ndx, nu_);
  pinocchio::jacobianCenterOfMass(model, pin, false);
}

void DifferentialActionModelContactFwdDynamics::calcTerminal(DifferentialActionData& data, const VecRef& x) const {
  auto& d = static_cast<DifferentialActionDataContactFwdDynamics&>(data);
  auto& pin = take_pinocchio(d.workspace, *mstate_);
  d.multibody.pinocchio = &pin;
  const auto& model = mstate_->model();
  d.xout.setZero();
  d.tau.setZero();
  pinocchio::forwardKinematics(model, pin, x.head(mstate_->nq()), x.tail(mstate_->nv()), d.xout);
  pinocchio::updateFramePlacements(model, pin);
  pinocchio::centerOfMass(model, pin, pinocchio::ACCELERATION, false);
  keep_com(pin, d);
  for (auto& c : d.contacts) {
    c.force.setZero();
    c.dforce_dx.setZero();
    c.dforce_du.setZero();
  }
}

void DifferentialActionModelContactFwdDynamics::calcTerminalDiff(DifferentialActionData& data,
                                                                 const VecRef& x) const {
  auto& d = static_cast<DifferentialActionDataContactFwdDynamics&>(data);
  auto& pin = take_pinocchio(d.workspace, *mstate_);
  d.multibody.pinocchio = &pin;
  const auto& model = mstate_->model();
  const auto q = x.head(mstate_->nq());
  pinocchio::computeForwardKinematicsDerivatives(model, pin, q, x.tail(mstate_->nv()), d.xout);
  pinocchio::updateFramePlacements(model, pin);
  pinocchio::jacobianCenterOfMass(model, pin, false);
  d.Fx.setZero();
  d.Fu.setZero();
}

}  // namespace locomo
